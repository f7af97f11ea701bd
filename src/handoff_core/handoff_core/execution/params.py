"""Tunables of an executed handoff (`ExecutionParams`), validated in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from handoff_core.cli_defaults import REPLAN_MODES
from handoff_core.errors import PlanningError
from handoff_core.motion.types import MotionParams
from handoff_core.params import SWEEP_CLEARANCE, SWEEP_SAMPLES, HanderParams, ReceiverParams
from handoff_core.scene import DEFAULT_SCENE
from handoff_core.sim.world import SimParams


@dataclass(frozen=True)
class ExecutionParams:
    """Tunables of an executed handoff (m, s, rad).

    Planning: n_hander, k_hander, n_receiver, k_receiver, seed, workers (Algorithm 1,
    the thesis' 70,000 and 6 by default); rank: the first hander rank tried (then down
    the ranking), or with exact_rank the only one (the evaluation's trial of rank k
    executes the k-th grasp or fails with NO_HANDER_MOTION); lookahead: try first the
    hander grasps one of whose planned receivers could take the object at the handoff
    pose and set it down; replan_receivers: re-run the receiver search (n_receiver
    iterations, the best k_replan grasps) for the hander grasp as it is held, measured
    in the simulator, instead of using the plan's receivers, which were made for the
    planned hander grasp; up to receiver_rounds searches (seeds seed, seed + 1, ...)
    until one gives a grasp the receiver can execute and place. receiver_overrides:
    further ReceiverParams fields of those searches (hull_penalized, avoid_hander,
    weights, ...: how an evaluated method plans its receivers; not the ones set from the
    fields above).

    The re-plan on the held object (thesis §6.3, `receiver_port`): replan_warm seeds the
    first search with the plan's receivers moved by the object's measured displacement
    in the hander's palm, with replan_fraction of n_receiver iterations (later rounds
    search cold, with the whole budget); replan_ik checks the receiver arm's IK at the
    object's pose inside the search (an avoid list, §3.2.2). placement: "fixed" presents
    the object at the scene's handoff pose, "optimize" at the pose where most receiver
    grasps, weighted by q_r, are reachable with clearance from the hander arm
    (`placement`).

    Motion: approach_distance (both arms' pre-grasp back-off along the palm axis),
    lift_height, retreat_distance (the hander's straight retreat, or the receiver's
    withdrawal when the hander has no straight retreat), place_height (pre-place above
    the final pose), release_height / max_release_height (lowest and highest height of
    the object above its final pose when the receiver opens; the lowest at which the
    receiver's hand, opening, clears the table by release_clearance is used, and a grasp
    whose fingers reach further under the object cannot place),
    carry_velocity_scale / carry_acceleration_scale (fractions of the joint limits for
    every motion with the object in a hand: friction alone holds it, so it is moved
    gently), sweep_samples / sweep_padding (finger postures checked along a closing or
    opening sweep, and the distance they keep from the other arm), release_curl [rad]
    (how far the receiver's under-actuated distal joints are taken to close beyond their
    planned posture once the hander lets go, `choice.GraspChecks.curl_conflict`; 0: not
    checked), reaim_tolerance [m] (the receiver stops at its pre-grasp, measures the
    object again and, when its grasp's palm target has moved by more than this, or
    turned by more than reaim_tolerance / 0.05 m rad, in the hander's hand since the
    receiver's motion was planned, approaches the grasp where the object is now;
    `executive.HandoffExecutive._approach_receiver`; 0: always, inf: never, the
    default; 5 mm, the depth the approach check lets a finger sink into the object
    (`MotionParams.finger_tolerance`), is the creep that leaves the checked approach
    behind. In process only: a trajectory from the graph's motion planner carries no
    segments, so it runs whole), receiver_standoff [m] (the receiver's palm stops this
    far short of its planned grasp along its approach axis before it closes, so pads
    planned to rest on the surface do not push the object held in the hander's
    compliant fingers on arrival; 0, the default: at the planned grasp; measured at 5 mm
    on the 108 thesis trials of the evaluation: 38 handoffs against 45,
    HANDER_RETREAT_COLLISION 13 against 7),
    motion (every other motion setting).

    Checks: min_lift_fraction (of lift_height the object must rise), position_tolerance /
    rotation_tolerance (final pose, thesis-independent: 2 cm, 15 deg), drop_distance
    (displacement of the object in the holding hand that counts as lost),
    blocked_tolerance [rad] (final tracking error of a motion that counts as blocked).

    Timing: settle_time (object at rest before planning), hold_time (after each grasp
    and release), place_settle_time (after the place), free_time (an opening hand stops
    once it has not touched the object for this long).

    receiver_avoids_hander: plan the receiver with the hander arm as an obstacle and
    check the pair's sweeps (False only to study blind receivers: the physics alone then
    judges the approach). sim: physics.
    """

    seed: int = 0
    n_hander: int = HanderParams().n_iterations
    k_hander: int = HanderParams().k
    n_receiver: int = ReceiverParams().n_iterations
    k_receiver: int = ReceiverParams().k
    workers: int = 2
    rank: int = 1
    exact_rank: bool = False
    lookahead: bool = True
    replan_receivers: bool = True
    k_replan: int = 24
    receiver_rounds: int = 3
    receiver_overrides: dict = field(default_factory=dict)
    replan_warm: bool = False
    replan_ik: bool = False
    replan_fraction: float = 0.25
    placement: str = "fixed"
    scene: str = DEFAULT_SCENE
    approach_distance: float = 0.08
    lift_height: float = 0.10
    retreat_distance: float = 0.08
    place_height: float = 0.06
    release_height: float = 0.005
    max_release_height: float = 0.01
    release_clearance: float = 0.003
    carry_velocity_scale: float = 0.5
    carry_acceleration_scale: float = 0.25
    sweep_samples: int = SWEEP_SAMPLES
    sweep_padding: float = SWEEP_CLEARANCE
    release_curl: float = 0.5
    reaim_tolerance: float = math.inf
    receiver_standoff: float = 0.0
    min_lift_fraction: float = 0.5
    position_tolerance: float = 0.02
    rotation_tolerance: float = math.radians(15.0)
    drop_distance: float = 0.05
    blocked_tolerance: float = 0.05
    settle_time: float = 0.5
    free_time: float = 0.05
    hold_time: float = 0.5
    place_settle_time: float = 1.0
    receiver_avoids_hander: bool = True
    motion: MotionParams = field(default_factory=MotionParams)
    sim: SimParams = field(default_factory=SimParams)

    def validate(self) -> None:
        """PlanningError naming the first parameter out of range."""
        positive = (
            "approach_distance",
            "lift_height",
            "retreat_distance",
            "place_height",
            "position_tolerance",
            "rotation_tolerance",
            "drop_distance",
            "blocked_tolerance",
        )
        non_negative = (
            "release_height",
            "release_clearance",
            "sweep_padding",
            "release_curl",
            "reaim_tolerance",
            "receiver_standoff",
            "settle_time",
            "free_time",
            "hold_time",
            "place_settle_time",
        )
        fractions = (
            "carry_velocity_scale",
            "carry_acceleration_scale",
            "min_lift_fraction",
            "replan_fraction",
        )
        bad = [n for n in positive if not getattr(self, n) > 0]
        bad += [n for n in non_negative if not getattr(self, n) >= 0]
        bad += [n for n in fractions if not 0 < getattr(self, n) <= 1]
        if self.max_release_height < self.release_height:
            bad.append("max_release_height (below release_height)")
        for name, low in (
            ("rank", 1),
            ("workers", 1),
            ("sweep_samples", 2),
            ("receiver_rounds", 1),
        ):
            if getattr(self, name) < low:
                bad.append(f"{name} (< {low})")
        for name in ("n_hander", "k_hander", "n_receiver", "k_receiver", "k_replan"):
            if getattr(self, name) < 1:
                bad.append(f"{name} (< 1)")
        if not isinstance(self.exact_rank, bool):
            bad.append("exact_rank (not a bool)")
        if self.placement not in ("optimize", "fixed"):
            bad.append(f"placement ({self.placement!r}, not 'optimize' or 'fixed')")
        bad += self._bad_overrides()
        if bad:
            raise PlanningError(f"execution parameters out of range: {', '.join(bad)}")
        self.motion.validate()
        self.sim.validate()

    def _bad_overrides(self) -> list[str]:
        """What is wrong with `receiver_overrides` (empty when nothing)."""
        if not isinstance(self.receiver_overrides, dict):
            return ["receiver_overrides (not a dict)"]
        names = {f.name for f in fields(ReceiverParams)} - RECEIVER_FIELDS_SET
        unknown = sorted(set(self.receiver_overrides) - names)
        if unknown:
            return [f"receiver_overrides (not a settable ReceiverParams field: {unknown})"]
        try:
            ReceiverParams(**self.receiver_overrides).validate()
        except PlanningError as exc:
            return [f"receiver_overrides ({exc})"]
        return []


RECEIVER_FIELDS_SET = frozenset({"n_iterations", "k", "pool", "seed", "target_angle"})
"""ReceiverParams fields the executive sets itself for a receiver search (no overrides)."""


def replan_fields(mode: str) -> dict[str, bool]:
    """The ExecutionParams fields of a re-plan mode: "on" re-plans the receivers on the
    held object warm-started, with their IK in the search (thesis §6.3); "cold" re-plans
    from scratch; "off" executes the plan's receivers."""
    if mode not in REPLAN_MODES:
        raise PlanningError(f"replan must be one of {', '.join(REPLAN_MODES)}, got {mode!r}")
    return {
        "replan_receivers": mode != "off",
        "replan_warm": mode == "on",
        "replan_ik": mode == "on",
    }
