# One ranked grasp that arm_motion_planner tried to reach, and the outcome.
uint32 rank                     # hander rank of the grasp (1 = best)
geometry_msgs/Pose palm_pose    # X_BG in the arm's base frame
bool success
uint8 rejection_code            # handoff_msgs/RejectionCode; NONE on success
string rejection_reason         # text for people
float64 planning_seconds        # wall time of this attempt [s] (IK, OMPL, timing, checks)
