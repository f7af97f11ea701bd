# Why a planner dropped a candidate: one code per candidate, mirrored one to one from
# handoff_core.results.RejectionCode (a test keeps the two equal). Fields of other
# messages that carry a code are `uint8 rejection_code` with these values; the text
# beside them is for people, code never parses it.
uint8 NONE=0                    # accepted
# grasp synthesis (hander and receiver planners)
uint8 PENETRATES_OBJECT=1       # the closed gripper penetrates the object
uint8 NO_IK=2                   # no arm configuration reaches the palm pose
uint8 NO_FORCE_CLOSURE=3        # GWS epsilon <= 0 after closing
uint8 COLLISION_WITH_HANDER=4   # receiving gripper collides with the hander gripper
uint8 NO_CANDIDATE=5            # the search found no collision-free state at all
uint8 CANNOT_HOLD_WEIGHT=6      # the grip force cannot hold the object's weight (lift)
uint8 CANNOT_PLACE=7            # the receiving hand is under the object where it is set down
uint8 DROPS_IN_SIMULATION=8     # the hand alone, closed on the object in PyBullet, drops it
uint8 TIP_GRIP=9                # under-actuated fingers touching with their tips alone (tip_grip)
# motion planning (arm_motion_planner)
uint8 GOAL_COLLISION=10         # every IK solution of the goal collides
uint8 START_COLLISION=11        # the start configuration collides
uint8 APPROACH_IK=12            # the straight approach has no continuous IK
uint8 APPROACH_COLLISION=13     # the straight approach collides
uint8 PLANNING_TIMEOUT=14       # OMPL found no path in its time
uint8 TIMING=15                 # time parameterization failed
uint8 TRAJECTORY_COLLISION=16   # the dense check of the timed trajectory failed
uint8 CARTESIAN_IK=17           # a straight palm motion (lift, retreat) has no continuous IK
uint8 INVALID_GOAL=18           # the goal itself is unusable (not a rigid pose, bad joints)

uint8 value
