"""Arm motion planning (thesis Ch. 4.2): the one motion stack of every arm motion.

Modules: `collision` (coal scene of an arm among obstacles), `goals` (IK goal
candidates), `joint_planner` (OMPL), `approach` (pre-grasp pose and straight Cartesian
palm paths), `timing` (TOPP-RA), `trajectory` (the one `Trajectory` type: its cubic
interpolation, executed by the simulator and checked densely, and `concatenate`),
`limits` (`JointLimits` and the limit check), `types` (parameters, world state,
results), `pipeline` (`MotionPlanner`: plan_to_joints, plan_to_pose, plan_cartesian,
plan_ranked_grasps). Failures carry a `handoff_core.results.RejectionCode`.
"""

from handoff_core.motion import types
from handoff_core.motion.collision import CheckMode, CollisionChecker, Obstacle
from handoff_core.motion.joint_planner import JointPlannerParams
from handoff_core.motion.limits import JointLimits
from handoff_core.motion.pipeline import ArmEntry, MotionPlanner
from handoff_core.motion.trajectory import Trajectory, concatenate

GraspAttempt = types.GraspAttempt
MotionParams = types.MotionParams
MotionResult = types.MotionResult
RankedResult = types.RankedResult
WorldState = types.WorldState

__all__ = [
    "ArmEntry",
    "CheckMode",
    "CollisionChecker",
    "GraspAttempt",
    "JointLimits",
    "JointPlannerParams",
    "MotionParams",
    "MotionPlanner",
    "MotionResult",
    "Obstacle",
    "RankedResult",
    "Trajectory",
    "WorldState",
    "concatenate",
]
