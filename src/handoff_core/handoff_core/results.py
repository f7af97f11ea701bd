"""What the planners return: grasp candidates, receiver pairs and ranked handoff plans.

Every candidate keeps its cost, its quality terms and, when it was dropped, the
reason (no IK solution, collision with the table, no force closure, ...), so a
plan can be inspected after the fact.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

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
    # motion planning
    GOAL_COLLISION = 10
    START_COLLISION = 11
    APPROACH_IK = 12
    APPROACH_COLLISION = 13
    PLANNING_TIMEOUT = 14
    TIMING = 15
    TRAJECTORY_COLLISION = 16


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
    ik_feasible: bool = False
    arm_joint_names: list[str] = field(default_factory=list)
    q_arm: np.ndarray | None = None
    rejection_reason: str = ""

    def to_dict(self) -> dict:
        """JSON-ready dictionary (positions in m, quaternion [x, y, z, w], angles in rad)."""
        return {
            "pose": pose_to_dict(self.X_OG),
            "cost": float(self.cost),
            "epsilon": float(self.epsilon),
            "volume": float(self.volume),
            "quality": float(self.quality),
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
            **({"rejection_reason": self.rejection_reason} if self.rejection_reason else {}),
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
class RankedGrasp:
    """A hander grasp with its hander quality q_h, Q_r (eq 3.9) and Q_p (eq 3.10)."""

    rank: int
    hander: GraspResult
    q_h: float
    q_r: float = float("nan")
    q_p: float = float("nan")
    receivers: list[ReceiverPair] = field(default_factory=list)

    def to_dict(self, with_pairs: bool) -> dict:
        """JSON-ready dictionary; pair terms only when receivers were evaluated."""
        out = {"rank": self.rank, **self.hander.to_dict(), "q_h": float(self.q_h)}
        if with_pairs:
            out["Q_r"] = float(self.q_r)
            out["Q_p"] = float(self.q_p)
            out["receivers"] = [r.to_dict() for r in self.receivers]
        return out


@dataclass
class HandoffPlan:
    """The ranked answer to one planning request."""

    object_name: str
    grasps: list[RankedGrasp]
    pairs_evaluated: bool
    timing: dict[str, float]
    gws: dict[str, float]
    rejected: list[GraspResult] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The `handoff plan --json` document."""
        return {
            "object": self.object_name,
            "grasps": [g.to_dict(self.pairs_evaluated) for g in self.grasps],
            "gws": dict(self.gws),
            "timing": {k: float(v) for k, v in self.timing.items()},
            "stats": dict(self.stats),
            "rejected": [
                {"cost": float(r.cost), "reason": r.rejection_reason} for r in self.rejected
            ],
        }


def pose_to_dict(X: np.ndarray) -> dict:
    """{position: [x, y, z] m, orientation: [x, y, z, w]} of a 4x4 pose."""
    return {
        "position": [float(v) for v in X[:3, 3]],
        "orientation": [float(v) for v in matrix_to_quat(X[:3, :3])],
    }
