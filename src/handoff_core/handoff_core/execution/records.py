"""What an executed handoff reports: one record per phase and the result of the trial.

Units: m, rad, s, kg. `to_dict()` gives JSON-ready dictionaries (non-finite numbers as
null, poses as {position [m], orientation [x, y, z, w]}).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from handoff_core.execution.codes import HandoffFailure, Phase
from handoff_core.results import pose_to_dict


def _json_ready(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, np.floating | np.integer):
        return _json_ready(value.item())
    return value


@dataclass
class PhaseRecord:
    """One phase as executed.

    success: the phase reached its goal; message: what happened (why not, on failure);
    wall_time / sim_time [s]: wall-clock time (planning included) and simulated time;
    min_robot_distance [m]: smallest distance between the two arms' collision shapes
    (inf when farther than the monitor's horizon); object_displacement [m] /
    object_rotation [rad]: largest displacement of the object in the holding hand's palm
    frame since the hold began; robot_contact_steps / support_contact_steps: physics
    steps with an arm-arm contact / with the object on the table or the floor while it
    should be in the air; hand_contacts: gripper links touching the object at the end,
    per arm; numbers: phase-specific figures (lift height, planning times, ...).
    """

    phase: Phase
    success: bool = False
    message: str = ""
    wall_time: float = 0.0
    sim_time: float = 0.0
    min_robot_distance: float = math.inf
    object_displacement: float = 0.0
    object_rotation: float = 0.0
    robot_contact_steps: int = 0
    robot_contacts: list[str] = field(default_factory=list)
    support_contact_steps: int = 0
    hand_contacts: dict[str, list[str]] = field(default_factory=dict)
    numbers: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["phase"] = self.phase.value
        return _json_ready(out)


@dataclass
class HandoffResult:
    """The outcome of one executed handoff (see `executive.HandoffExecutive`).

    failure / failed_phase / message: the one failure code, the phase it happened in and
    the text (NONE, None, "" on success); hander_rank: rank (1 = best Q_p) of the hander
    grasp executed (0: none); receiver_index: index (0 = best q_r) of the receiver grasp
    used among the receivers of receiver search `receiver_round` (-1: none);
    X_WO_final: the object's pose at the end; X_WO_target: the final pose it should reach;
    final_position_error [m] / final_rotation_error [rad]: between the two.
    X_WO_handoff: where the hander presented the object (the pose the carry aimed at),
    handoff_pose_score: the placement's score of it (`placement`; 0: the fixed pose);
    object_shift_in_hand [m] / object_turn_in_hand [rad]: how far the object moved in the
    hander's palm from the planned grasp, measured before the receiver's search;
    receiver_sources: per receiver search, "planned" (the plan's receivers), "warm" or
    "cold" (re-planned on the held object), so `receiver_replanned` says whether the
    receiver grasp used was re-planned.
    """

    object: str
    seed: int
    success: bool = False
    failure: HandoffFailure = HandoffFailure.NONE
    failed_phase: Phase | None = None
    message: str = ""
    hander_rank: int = 0
    receiver_index: int = -1
    receiver_round: int = 0
    phases: list[PhaseRecord] = field(default_factory=list)
    X_WO_handoff: np.ndarray | None = None
    handoff_pose_score: float = 0.0
    object_shift_in_hand: float = math.nan
    object_turn_in_hand: float = math.nan
    receiver_sources: list[str] = field(default_factory=list)
    X_WO_final: np.ndarray | None = None
    X_WO_target: np.ndarray | None = None
    final_position_error: float = math.nan
    final_rotation_error: float = math.nan
    object_mass: float = math.nan
    finger_force: float = math.nan
    sim_time: float = 0.0
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def receiver_source(self) -> str:
        """Where the receiver grasp used came from ("planned", "warm", "cold"; "": none)."""
        if self.receiver_index < 0 or self.receiver_round >= len(self.receiver_sources):
            return ""
        return self.receiver_sources[self.receiver_round]

    @property
    def receiver_replanned(self) -> bool:
        """The receiver grasp used was re-planned on the held object."""
        return self.receiver_source in ("warm", "cold")

    def phase(self, phase: Phase) -> PhaseRecord | None:
        """The record of `phase`, or None when it was not reached."""
        return next((r for r in self.phases if r.phase is phase), None)

    def to_dict(self) -> dict:
        """The `handoff execute --json` document."""
        return _json_ready(
            {
                "object": self.object,
                "seed": self.seed,
                "success": self.success,
                "failure": self.failure.name,
                "failure_code": int(self.failure),
                "failed_phase": None if self.failed_phase is None else self.failed_phase.value,
                "message": self.message,
                "hander_rank": self.hander_rank,
                "receiver_index": self.receiver_index,
                "receiver_round": self.receiver_round,
                "receiver_source": self.receiver_source,
                "receiver_replanned": self.receiver_replanned,
                "handoff_pose": None
                if self.X_WO_handoff is None
                else pose_to_dict(self.X_WO_handoff),
                "handoff_pose_score": self.handoff_pose_score,
                "object_shift_in_hand": self.object_shift_in_hand,
                "object_turn_in_hand": self.object_turn_in_hand,
                "phases": [r.to_dict() for r in self.phases],
                "final_pose": None if self.X_WO_final is None else pose_to_dict(self.X_WO_final),
                "target_pose": None if self.X_WO_target is None else pose_to_dict(self.X_WO_target),
                "final_position_error": self.final_position_error,
                "final_rotation_error": self.final_rotation_error,
                "object_mass": self.object_mass,
                "finger_force": self.finger_force,
                "sim_time": self.sim_time,
                "timing": dict(self.timing),
            }
        )
