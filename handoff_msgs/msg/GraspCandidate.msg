# One grasp of one gripper on the object: everything the planner knows about it.
string gripper                      # gripper description name (config/grippers/<name>.yaml)
geometry_msgs/Pose pose             # X_OG: the palm frame G in the object frame O
float64[] eigengrasp_amplitudes     # pre-grasp posture, in [0, 1] each
string[] finger_joint_names
float64[] finger_joint_positions    # after closing to contact [rad]
handoff_msgs/Contact[] contacts     # after closing to contact
float64 cost                        # heuristic cost C_h or C_r (eqs 3.1, 3.6) [-]
float64 epsilon                     # GWS epsilon (Ferrari-Canny L1) [-]
float64 volume                      # GWS volume [-]
float64 quality                     # normalized quality q (see README: quality scale) [-]
bool ik_feasible
string[] arm_joint_names
float64[] arm_joint_positions       # IK solution for the grasp [rad], empty if none
uint8 rejection_code                # handoff_msgs/RejectionCode; NONE when accepted
string rejection_reason             # text for people; empty when accepted
