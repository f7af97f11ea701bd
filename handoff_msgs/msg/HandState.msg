# One arm's hand for planning: fingers locked at finger_positions, and optionally the
# request's object held at object_in_palm (X_GO: object frame O in the palm frame G).
string arm
float64[] finger_positions          # [rad], the gripper's joint order
bool holds_object
geometry_msgs/Pose object_in_palm        # X_GO
