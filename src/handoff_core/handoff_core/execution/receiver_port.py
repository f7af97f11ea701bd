"""The third thing the handoff executive drives: the receiver's grasp planner (thesis §6.3).

After the hander's grasp the object sits in the palm where it slid to. The executive
asks a `ReceiverPort` for receiving grasps planned on the object as it is held:
Algorithm 1 steps 4-5 (`ReceiverPlanner.evaluate`) for the hander grasp as measured
(palm pose X_OG and finger joints), optionally warm-started with the receivers planned
before execution moved by the measured displacement (`warm_seeds`), and with the
receiver arm's IK at the object's pose inside the search (`ReceiverRequest.X_WO`).

`LocalReceivers` runs the planner in this process; the ROS 2 twin in the
`handoff_executive` package calls `/evaluate_receiver_grasps` with the held grasp in the
request, so receivers on other hosts work the same. A port never raises for a planning
failure or a lost service: the reply then has no pairs and says why (`reason`).

Frames: W world, O object, G palm (Gh hander, Gr receiver), B the receiver arm's base.
Lengths in metres, angles in radians, times in seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from handoff_core.arm import ArmModel
from handoff_core.errors import HandoffError
from handoff_core.gripper import GripperModel
from handoff_core.objects import GraspObject
from handoff_core.params import ReceiverParams
from handoff_core.receiver_planner import ReceiverIK, ReceiverPlanner, moved_receivers
from handoff_core.results import GraspResult, ReceiverPair
from handoff_core.transforms import invert_pose


@dataclass(frozen=True)
class ReceiverRequest:
    """One receiver search on the held object.

    `held`: the hander grasp as held (X_OG of the palm in O and the closed finger joints,
    both measured; `gripper` names the hander's gripper); `params`: the search;
    `warm_start`: receiver grasps (X_OG, amplitudes) seeding the annealing (empty: cold);
    `X_WO` (4, 4): the object's pose in the world, the receiver arm's IK is then checked
    inside the search (None: no IK).
    """

    obj: GraspObject
    held: GraspResult
    params: ReceiverParams
    warm_start: tuple[GraspResult, ...] = ()
    X_WO: np.ndarray | None = None


@dataclass
class ReceiverReply:
    """The receivers found, best first (q_r), or none and why (`reason`); `seconds` of
    wall time; `stats` the search's counters (iterations, warm seeds, IK checks, ...)."""

    pairs: list[ReceiverPair]
    reason: str = ""
    seconds: float = 0.0
    stats: dict[str, float] = field(default_factory=dict)


class ReceiverPort(Protocol):
    """Plans receiving grasps for a held object (module docstring)."""

    def evaluate(self, request: ReceiverRequest) -> ReceiverReply:
        """The receivers, or an empty reply with the reason (never raises)."""


class LocalReceivers:
    """ReceiverPort on a `ReceiverPlanner` in this process.

    `hander_gripper`: the hander's gripper model (the held grasp's obstacle); `arm`: the
    receiver arm (tip at its palm) and `X_WB` (4, 4) its base pose, for the IK check.
    """

    def __init__(
        self,
        planner: ReceiverPlanner,
        hander_gripper: GripperModel,
        arm: ArmModel,
        X_WB: np.ndarray,
    ) -> None:
        self.planner = planner
        self.hander_gripper = hander_gripper
        self.arm = arm
        self.X_WB = np.asarray(X_WB, dtype=float)

    def evaluate(self, request: ReceiverRequest) -> ReceiverReply:
        t = time.perf_counter()
        ik = None
        if request.X_WO is not None:
            ik = ReceiverIK(self.arm, invert_pose(self.X_WB) @ np.asarray(request.X_WO))
        try:
            evaluation = self.planner.evaluate(
                request.obj,
                request.held,
                self.hander_gripper,
                request.params,
                warm_start=request.warm_start,
                ik=ik,
            )
        except HandoffError as exc:
            return ReceiverReply([], f"receiver search refused: {exc}", time.perf_counter() - t)
        return ReceiverReply(
            list(evaluation.pairs),
            evaluation.reason,
            time.perf_counter() - t,
            dict(evaluation.stats),
        )


def displacement_in_palm(X_GO_planned: np.ndarray, X_GO_held: np.ndarray) -> tuple[float, float]:
    """How far the object moved in the palm from its planned pose: (shift [m] of the object
    origin in G, turn [rad] of its frame), from X_GO planned and as held (4, 4)."""
    shift = float(np.linalg.norm(X_GO_held[:3, 3] - X_GO_planned[:3, 3]))
    R = X_GO_planned[:3, :3].T @ X_GO_held[:3, :3]
    turn = math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return shift, turn


def warm_seeds(
    receivers: Sequence[ReceiverPair], X_OGh_planned: np.ndarray, X_OGh_held: np.ndarray
) -> tuple[GraspResult, ...]:
    """The warm start of a re-plan: the planned receivers moved with the hander's palm by
    the measured displacement (`moved_receivers`: their pose relative to the hander is
    kept), then the same receivers as planned on the object (their contacts on the
    object are kept); the search keeps whichever the held object now favours."""
    planned = [pair.receiver for pair in receivers]
    return (*moved_receivers(planned, X_OGh_planned, X_OGh_held), *planned)
