# A hander grasp with the receiving grasps it leaves possible.
# Field names are lower case (rosidl requires it); the thesis' symbols are in the comments.
uint32 rank                         # 1 = best
handoff_msgs/GraspCandidate hander
float64 q_h                         # q_h: hander quality [-]
float64 q_r                         # Q_r: mean quality of the top K_r receivers (eq 3.9) [-]
float64 q_p                         # Q_p = (Q_r + q_h) / 2 (eq 3.10) [-]
handoff_msgs/GraspPair[] receivers  # best first; each with its pair quality q_r,i
handoff_msgs/GraspCandidate[] rejected_receivers  # receiving candidates dropped, each with its code
uint8 receivers_code                # handoff_msgs/RejectionCode: NO_CANDIDATE when the receiver
                                    # search found no collision-free state at all; NONE otherwise
string receivers_reason             # text for people; empty with NONE
