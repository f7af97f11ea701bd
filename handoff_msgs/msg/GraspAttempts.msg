# Every ranked grasp arm_motion_planner tried for one /handoff/ranked_grasps message,
# in order, with the code of each failure (published on <arm>/grasp_attempts).
std_msgs/Header header
string request_id                  # of the RankedGrasps message the attempts answer
string arm
int32 chosen                       # index into attempts of the executed one, -1 if none
handoff_msgs/GraspAttempt[] attempts
