# One simulated arm as it is now (or, in a request, the joints to plan from).
string arm
float64[] positions                 # arm joints, the arm's joint order [rad]
float64[] finger_positions          # finger joints, the gripper's joint order [rad]
geometry_msgs/Pose palm_pose        # X_WG of the palm in the world frame
string[] object_contacts            # gripper links touching the object
float64 finger_force                # per-finger force limit [N]
