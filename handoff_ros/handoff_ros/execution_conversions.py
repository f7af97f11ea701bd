"""Converters of the executed handoff: a ranked plan back from its message, and the
core `HandoffResult` to the /execute_handoff action's result and feedback."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped

from handoff_core.errors import HandoffError
from handoff_core.execution.codes import HandoffFailure
from handoff_core.execution.records import HandoffResult, PhaseRecord
from handoff_core.results import HandoffPlan, RankedGrasp
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import HandoffPhase, RankedGrasps
from handoff_msgs.msg import RankedGrasp as RankedGraspMsg
from handoff_ros.conversions import (
    grasp_from_msg,
    matrix_to_pose,
    pair_from_msg,
    rejection_code_from_msg,
)


def ranked_grasp_from_msg(msg: RankedGraspMsg, what: str = "grasp") -> RankedGrasp:
    """The core ranked grasp of a handoff_msgs/RankedGrasp (q_r, q_p are Q_r, Q_p)."""
    return RankedGrasp(
        rank=int(msg.rank),
        hander=grasp_from_msg(msg.hander, f"{what}.hander"),
        q_h=float(msg.q_h),
        Q_r=float(msg.q_r),
        Q_p=float(msg.q_p),
        receivers=[pair_from_msg(p) for p in msg.receivers],
        rejected_receivers=[
            grasp_from_msg(r, f"{what}.rejected_receivers") for r in msg.rejected_receivers
        ],
        receivers_code=rejection_code_from_msg(msg.receivers_code, f"{what}.receivers_code"),
        receivers_reason=msg.receivers_reason,
    )


def plan_from_msg(msg: RankedGrasps, object_name: str) -> HandoffPlan:
    """The core plan of a /plan_handoff answer (grasps best first, in the object frame).

    Raises HandoffError when it holds no grasp or a malformed one.
    """
    if not msg.grasps:
        raise HandoffError("the plan holds no hander grasp")
    grasps = [ranked_grasp_from_msg(g, f"grasps[{i}]") for i, g in enumerate(msg.grasps)]
    return HandoffPlan(
        object_name=object_name,
        grasps=grasps,
        pairs_evaluated=bool(msg.pairs_evaluated),
        timing=dict(zip(msg.stage_names, msg.stage_seconds, strict=False)),
        gws={},
        rejected=[grasp_from_msg(r, "rejected") for r in msg.rejected],
    )


def _finite(value: float, default: float = math.nan) -> float:
    value = float(value)
    return value if math.isfinite(value) else default


def phase_to_msg(record: PhaseRecord) -> HandoffPhase:
    """handoff_msgs/HandoffPhase of one phase record (inf distances stay inf)."""
    names = sorted(record.numbers)
    return HandoffPhase(
        phase=record.phase.value,
        success=bool(record.success),
        message=record.message,
        wall_time=float(record.wall_time),
        sim_time=float(record.sim_time),
        min_robot_distance=float(record.min_robot_distance),
        object_displacement=float(record.object_displacement),
        object_rotation=float(record.object_rotation),
        robot_contact_steps=int(record.robot_contact_steps),
        robot_contacts=list(record.robot_contacts),
        support_contact_steps=int(record.support_contact_steps),
        number_names=names,
        number_values=[float(record.numbers[n]) for n in names],
    )


def _pose_stamped(X: np.ndarray | None, stamp: Time) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = "world"
    if X is not None:
        msg.pose = matrix_to_pose(X)
    return msg


def result_to_msg(result: HandoffResult, stamp: Time) -> ExecuteHandoff.Result:
    """The action result of an executed handoff (poses in the world frame)."""
    msg = ExecuteHandoff.Result()
    msg.success = bool(result.success)
    msg.failure.code = int(result.failure)
    msg.failed_phase = "" if result.failed_phase is None else result.failed_phase.value
    msg.message = result.message
    msg.phases = [phase_to_msg(r) for r in result.phases]
    msg.hander_rank = int(result.hander_rank)
    msg.receiver_index = int(result.receiver_index)
    msg.receiver_round = int(result.receiver_round)
    msg.final_object_pose = _pose_stamped(result.X_WO_final, stamp)
    msg.target_object_pose = _pose_stamped(result.X_WO_target, stamp)
    msg.final_position_error = _finite(result.final_position_error)
    msg.final_rotation_error = _finite(result.final_rotation_error)
    msg.handoff_object_pose = _pose_stamped(result.X_WO_handoff, stamp)
    msg.handoff_pose_score = _finite(result.handoff_pose_score, 0.0)
    msg.object_shift_in_hand = _finite(result.object_shift_in_hand)
    msg.object_turn_in_hand = _finite(result.object_turn_in_hand)
    msg.receiver_replanned = bool(result.receiver_replanned)
    msg.planning_seconds = float(result.timing.get("plan", 0.0))
    msg.total_seconds = float(result.timing.get("total", 0.0))
    return msg


def failure_result(
    message: str, stamp: Time, phase: str = "", phases: Sequence[PhaseRecord] = ()
) -> ExecuteHandoff.Result:
    """The result of a goal that ended outside physics: refused as bad input (`phase`
    ''), or stopped by a cancel or an error of the graph (a service that is missing or
    died, a planning failure) in `phase` ('setup' before the first phase), with the
    `phases` recorded until then. No failure code: nothing physical failed."""
    msg = ExecuteHandoff.Result()
    msg.success = False
    msg.failure.code = int(HandoffFailure.NONE)
    msg.failed_phase = phase
    msg.phases = [phase_to_msg(r) for r in phases]
    msg.message = message
    msg.receiver_index = -1
    msg.receiver_round = -1
    msg.final_object_pose = _pose_stamped(None, stamp)
    msg.target_object_pose = _pose_stamped(None, stamp)
    msg.handoff_object_pose = _pose_stamped(None, stamp)
    msg.final_position_error = math.nan
    msg.final_rotation_error = math.nan
    return msg
