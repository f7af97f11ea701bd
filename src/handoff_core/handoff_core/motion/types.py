"""Value types of the motion pipeline: parameters, world state, results.

Why a request failed is a `handoff_core.results.RejectionCode` (`MotionResult.code`);
the text beside it (`MotionResult.message`) is for people, code never parses it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from handoff_core.errors import PlanningError
from handoff_core.motion.joint_planner import JointPlannerParams
from handoff_core.motion.trajectory import Trajectory
from handoff_core.results import RejectionCode


@dataclass(frozen=True)
class MotionParams:
    """Tunables of the pipeline (units in brackets; `validate()` checks the ranges)."""

    planner: JointPlannerParams = field(default_factory=JointPlannerParams)
    """OMPL settings."""
    padding: float = 0.01
    """Clearance kept from the table, the object and the other arm in free motion [m]
    (relaxed to 0 when the start or every goal lies closer)."""
    self_padding: float = 0.0
    """The same between the arm's own links [m]."""
    contact_tolerance: float = 0.003
    """Palm penetration of a convex target object accepted in the approach [m]."""
    finger_tolerance: float = 0.005
    """The same for the fingers [m]."""
    approach_step: float = 0.005
    """Largest palm translation between two IK steps of a straight palm motion [m]."""
    approach_rotation_step: float = 0.05
    """Largest palm rotation between two such steps [rad]."""
    approach_max_joint_step: float = 0.1
    """Largest joint change between two such steps [rad] (a larger one is a branch switch)."""
    dense_resolution: float = 0.01
    """Largest joint step between two configurations of the final dense check [rad]."""
    trajectory_dt: float = 0.02
    """Sample period of the timed trajectory [s]."""
    velocity_scale: float = 1.0
    """Fraction of the arm's velocity limits used."""
    acceleration_scale: float = 1.0
    """Fraction of the arm's acceleration limits used."""
    approach_velocity_scale: float = 0.5
    """Further fraction for the approach and every straight palm motion (`plan_cartesian`)."""
    approach_speed: float = 0.0
    """Cap on the approach's mean palm speed [m/s] (0: the joint limits only)."""
    max_goal_candidates: int = 3
    """Accepted IK solutions of the goal handed to OMPL."""
    ik_attempts: int = 8
    """IK calls to find them."""
    ik_restarts: int = 20
    """Random restarts of the first IK call."""
    seed: int = 0
    """Seed of the IK restarts and of OMPL."""

    def validate(self) -> None:
        """PlanningError naming the first parameter out of range."""
        self.planner.validate()
        checks = {
            "padding": self.padding >= 0,
            "self_padding": self.self_padding >= 0,
            "contact_tolerance": self.contact_tolerance >= 0,
            "finger_tolerance": self.finger_tolerance >= 0,
            "approach_step": self.approach_step > 0,
            "approach_rotation_step": self.approach_rotation_step > 0,
            "approach_max_joint_step": self.approach_max_joint_step > 0,
            "dense_resolution": self.dense_resolution > 0,
            "trajectory_dt": self.trajectory_dt > 0,
            "velocity_scale": 0 < self.velocity_scale <= 1,
            "acceleration_scale": 0 < self.acceleration_scale <= 1,
            "approach_velocity_scale": 0 < self.approach_velocity_scale <= 1,
            "approach_speed": self.approach_speed >= 0,
            "max_goal_candidates": self.max_goal_candidates >= 1,
            "ik_attempts": self.ik_attempts >= 1,
            "ik_restarts": self.ik_restarts >= 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise PlanningError(f"motion parameters out of range: {', '.join(bad)}")


@dataclass
class WorldState:
    """What the planner avoids besides the table: every arm's current joint angles [rad],
    its finger joint angles [rad] (gripper joint order; an arm not in `finger_positions`
    has its fingers open) and the object (a mesh in its frame O, at pose X_WO in the
    world), if any. An object held in the planning arm's hand is left out (object_mesh
    None): it moves with the hand and is no obstacle of that arm."""

    arm_positions: dict[str, np.ndarray]
    object_mesh: trimesh.Trimesh | None = None
    X_WO: np.ndarray | None = None
    object_name: str = "object"
    finger_positions: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class MotionResult:
    """Outcome of one request. On success `trajectory` is set and code is NONE.

    code: why it failed; message: the same for people (on success, what was planned);
    q_goal: the final configuration [rad] (None when none was found); stage_seconds: wall
    time per stage [s] ("ik", "planning", "simplify", "timing", "check");
    planning_seconds: the OMPL search alone [s].
    """

    success: bool
    code: RejectionCode
    message: str
    trajectory: Trajectory | None = None
    q_goal: np.ndarray | None = None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    planning_seconds: float = 0.0


@dataclass(frozen=True)
class GraspAttempt:
    """One ranked grasp tried: its rank (1 = best), palm pose X_BG, the result and the
    wall time of the attempt [s]."""

    rank: int
    X_BG: np.ndarray
    result: MotionResult
    seconds: float = 0.0


@dataclass(frozen=True)
class RankedResult:
    """First feasible grasp (index into `attempts`, -1 if none) and every attempt."""

    chosen: int
    attempts: list[GraspAttempt]

    @property
    def result(self) -> MotionResult | None:
        return self.attempts[self.chosen].result if self.chosen >= 0 else None
