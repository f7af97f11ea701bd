"""What the planners return: grasp candidates, receiver pairs and ranked handoff plans.

Every candidate keeps its cost, its quality terms and, when it was dropped, why:
a `RejectionCode` (no IK solution, penetration, no force closure, collision with
the hander gripper, ...) for programs and a text for people, so a plan can be
inspected after the fact (MoveIt Task Constructor's SolutionInfo, the thesis'
rejection reasons).
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from handoff_core.gws import GwsParams
from handoff_core.transforms import matrix_to_quat


class RejectionCode(enum.IntEnum):
    """Why a candidate was dropped: one code per candidate, the text beside it is for people.

    Mirrored one to one by the constants of handoff_msgs/msg/RejectionCode; code
    decides on these values and never parses a reason text.
    """

    NONE = 0
    # grasp synthesis (hander and receiver planners)
    PENETRATES_OBJECT = 1
    NO_IK = 2
    NO_FORCE_CLOSURE = 3
    COLLISION_WITH_HANDER = 4
    NO_CANDIDATE = 5
    CANNOT_HOLD_WEIGHT = 6
    CANNOT_PLACE = 7
    DROPS_IN_SIMULATION = 8
    TIP_GRIP = 9
    # motion planning
    GOAL_COLLISION = 10
    START_COLLISION = 11
    APPROACH_IK = 12
    APPROACH_COLLISION = 13
    PLANNING_TIMEOUT = 14
    TIMING = 15
    TRAJECTORY_COLLISION = 16
    CARTESIAN_IK = 17
    INVALID_GOAL = 18


@dataclass(frozen=True)
class Contact:
    """A gripper-object contact in the object frame: `p_OC` [m], inward unit normal `n_OC`."""

    p_OC: np.ndarray
    n_OC: np.ndarray
    link: str


@dataclass
class GraspResult:
    """One grasp of one gripper: palm pose `X_OG`, posture, contacts and scores."""

    gripper: str
    X_OG: np.ndarray
    amplitudes: np.ndarray
    finger_joint_names: list[str]
    q_fingers: np.ndarray
    contacts: list[Contact] = field(default_factory=list)
    cost: float = float("nan")
    epsilon: float = 0.0
    volume: float = 0.0
    quality: float = 0.0
    hold_force: float = 0.0
    ik_feasible: bool = False
    arm_joint_names: list[str] = field(default_factory=list)
    q_arm: np.ndarray | None = None
    rejection_code: RejectionCode = RejectionCode.NONE
    rejection_reason: str = ""

    @property
    def rejected(self) -> bool:
        """True when a planner dropped this candidate (`rejection_code` is not NONE)."""
        return self.rejection_code != RejectionCode.NONE

    def reject(self, code: RejectionCode, reason: str) -> None:
        """Mark the candidate as dropped: `code` for programs, `reason` for people."""
        self.rejection_code, self.rejection_reason = RejectionCode(code), reason

    def to_dict(self) -> dict:
        """JSON-ready dictionary (positions in m, quaternion [x, y, z, w], angles in rad)."""
        return {
            "pose": pose_to_dict(self.X_OG),
            "cost": float(self.cost),
            "epsilon": float(self.epsilon),
            "volume": float(self.volume),
            "quality": float(self.quality),
            "hold_force": float(self.hold_force) if np.isfinite(self.hold_force) else None,
            "ik_feasible": bool(self.ik_feasible),
            "joints": [] if self.q_arm is None else [float(v) for v in self.q_arm],
            "eigengrasp_amplitudes": [float(v) for v in self.amplitudes],
            "finger_joints": dict(
                zip(self.finger_joint_names, map(float, self.q_fingers), strict=True)
            ),
            "contacts": [
                {"point": c.p_OC.tolist(), "normal": c.n_OC.tolist(), "link": c.link}
                for c in self.contacts
            ],
            **(
                {
                    "rejection_code": self.rejection_code.name,
                    "rejection_reason": self.rejection_reason,
                }
                if self.rejected
                else {}
            ),
        }


@dataclass
class ReceiverPair:
    """A receiving grasp judged together with the hander grasp (thesis §3.3)."""

    receiver: GraspResult
    hull_intersects: bool
    final_cost: float
    pair_quality: float

    def to_dict(self) -> dict:
        """JSON-ready dictionary of the receiving grasp and its pair terms."""
        return {
            **self.receiver.to_dict(),
            "hull_intersects": bool(self.hull_intersects),
            "final_cost": float(self.final_cost),
            "q_r": float(self.pair_quality),
        }


@dataclass
class ReceiverEvaluation:
    """Receiving grasps for one hander grasp (Algorithm 1 steps 4-5).

    `pairs` best first (at most K_r), `Q_r` of eq 3.9 (a missing pair counts
    -H_q, see `ranking.mean_receiver_quality`), `rejected` the closed candidates
    dropped, each with its code and text, `timing` [s], `gws` the GWS parameters
    of the quality scale, `k` K_r, `stats` counters; `rejection_code`
    NO_CANDIDATE and `reason` when the search found no collision-free state at
    all (NONE and empty otherwise).
    """

    pairs: list[ReceiverPair]
    Q_r: float
    rejected: list[GraspResult]
    timing: dict[str, float]
    gws: GwsParams
    k: int
    stats: dict[str, float] = field(default_factory=dict)
    rejection_code: RejectionCode = RejectionCode.NONE
    reason: str = ""


@dataclass
class RankedGrasp:
    """A hander grasp with its hander quality q_h, Q_r (eq 3.9) and Q_p (eq 3.10).

    `receivers` are its receiver pairs, best first (q_r,i of each is
    `ReceiverPair.pair_quality`); `rejected_receivers` the receiving candidates
    dropped on the way, each with its code; `receivers_code` is NO_CANDIDATE (with
    `receivers_reason`) when the receiver search found no collision-free state at all.
    """

    rank: int
    hander: GraspResult
    q_h: float
    Q_r: float = float("nan")
    Q_p: float = float("nan")
    receivers: list[ReceiverPair] = field(default_factory=list)
    rejected_receivers: list[GraspResult] = field(default_factory=list)
    receivers_code: RejectionCode = RejectionCode.NONE
    receivers_reason: str = ""

    def to_dict(self, with_pairs: bool) -> dict:
        """JSON-ready dictionary; pair terms only when receivers were evaluated."""
        out = {"rank": self.rank, **self.hander.to_dict(), "q_h": float(self.q_h)}
        if with_pairs:
            out["Q_r"] = float(self.Q_r)
            out["Q_p"] = float(self.Q_p)
            out["receivers"] = [r.to_dict() for r in self.receivers]
            out["rejected_receivers"] = [rejection_to_dict(r) for r in self.rejected_receivers]
            if self.receivers_code != RejectionCode.NONE:
                out["receivers_rejection_code"] = self.receivers_code.name
                out["receivers_rejection_reason"] = self.receivers_reason
        return out


@dataclass
class HandoffPlan:
    """The ranked answer to one planning request.

    `shortfall`: why fewer than the K requested grasps were found ("found 2 of 6: ..."),
    empty when K were.
    """

    object_name: str
    grasps: list[RankedGrasp]
    pairs_evaluated: bool
    timing: dict[str, float]
    gws: dict[str, float]
    rejected: list[GraspResult] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)
    shortfall: str = ""

    def to_dict(self) -> dict:
        """The `handoff plan --json` document."""
        return {
            "object": self.object_name,
            "grasps": [g.to_dict(self.pairs_evaluated) for g in self.grasps],
            "gws": dict(self.gws),
            "timing": {k: float(v) for k, v in self.timing.items()},
            "stats": dict(self.stats),
            "rejected": [rejection_to_dict(r) for r in self.rejected],
            "shortfall": self.shortfall,
        }


def rejection_to_dict(grasp: GraspResult) -> dict:
    """{cost, rejection_code (the RejectionCode name), reason} of a dropped candidate."""
    return {
        "cost": float(grasp.cost),
        "rejection_code": grasp.rejection_code.name,
        "reason": grasp.rejection_reason,
    }


def pose_to_dict(X: np.ndarray) -> dict:
    """{position: [x, y, z] m, orientation: [x, y, z, w]} of a 4x4 pose."""
    return {
        "position": [float(v) for v in X[:3, 3]],
        "orientation": [float(v) for v in matrix_to_quat(X[:3, :3])],
    }


def rejection_summary(rejected: Iterable[GraspResult]) -> str:
    """How many candidates each code rejected, most frequent first.

    For example "3 NO_IK, 1 NO_FORCE_CLOSURE"; empty for no candidates.
    """
    counts = Counter(r.rejection_code for r in rejected)
    return ", ".join(f"{n} {code.name}" for code, n in counts.most_common())
