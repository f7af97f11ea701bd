# The answer to one /plan_handoff request, as published on /handoff/ranked_grasps.
std_msgs/Header header
string request_id
handoff_msgs/ObjectDescription object
string hander_arm                   # arm that executes the hander grasp (e.g. "hander")
handoff_msgs/RankedGrasp[] grasps   # best first
bool pairs_evaluated                # receivers were evaluated (Algorithm 1 steps 3-7)
string[] stage_names
float64[] stage_seconds             # wall time per stage [s]
handoff_msgs/GraspCandidate[] rejected  # hander candidates dropped, each with its code
