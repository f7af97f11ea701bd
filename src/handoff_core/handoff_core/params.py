"""Tunables of the two grasp searches (Algorithm 1) and the one validator for all of them.

`RANGES` holds the inclusive range of every numeric tunable, in core names; the
`validate()` of `HanderParams` and `ReceiverParams` checks each field against it and
the nodes declare their ROS parameters with the same ranges (`handoff_ros.parameters`),
so a value the node accepts is one the planner accepts. A refused value raises
`ParameterError`, which names the field (core name) for a node to map onto its own
parameter names.

The thesis' symbols: `n_iterations` is n_h or n_r, `k` is K_h or K_r (Algorithm 1);
`target_angle` is G of eq 3.8; `hull_penalty` H_q and `hull_cost_penalty` H are the
convex-hull penalties of §3.3.2.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import NamedTuple

from handoff_core.errors import PlanningError
from handoff_core.gws import GwsParams
from handoff_core.heuristics import DEFAULT_VERTEX_K, HeuristicWeights
from handoff_core.quality import HULL_PENALTY

BACKENDS = ("compiled", "numpy")
"""Implementations of the annealer's costs (`cost_models.BACKENDS`)."""
RANK_KEYS = ("Q_p", "q_h")
"""Keys Algorithm 1 step 7 can rank the hander grasps by (`HanderParams.rank_by`)."""
OBJECT_DENSITY = 500.0
"""kg/m^3: the objects' density, the planner's and the simulator's
(`sim.bodies.DEFAULT_DENSITY`): packed cardboard or softwood (pine 350-550 kg/m^3)."""
SWEEP_CLEARANCE = 0.005
"""m: the distance a hand's fingers keep from the other hand while the receiver closes and
the hander opens (`ExecutionParams.sweep_padding`; `ReceiverParams.sweep_clearance` makes
the same check in the receiver planner). 5 mm: at 1 cm the executive refused every
receiver of the sphere (0 of 18 handoffs; 3 of 18 at 5 mm and at 3 mm), and the
physics still judges whether the arms touch."""
TIP_FINGERS_ANY = 64
"""`max_tip_fingers` (`HanderParams`, `ReceiverParams`) that allows every finger of any
gripper: the tip-grip check (`tip_grip`) off, the default. Measured on the evaluation's
thesis trials with the hander at 1, the hander phase succeeded in 84 of 108 against 78
(HANDER_GRASP_FAILED 11 -> 6) but the handoff in 42 against 45: the receivers dropped
the grasps that replaced the refused ones (OBJECT_DROPPED 5 -> 13); with the receiver at
1 as well, 16 against 17 of the first 49 trials."""
SWEEP_SAMPLES = 7
"""Finger postures checked along a closing or opening sweep, both ends included."""


class Range(NamedTuple):
    """An inclusive range [low, high] of a tunable, in its unit."""

    low: float
    high: float


SEED_RANGE = Range(0, 2**62)
RANGES: dict[str, Range] = {
    "n_iterations": Range(1, 10_000_000),  # annealing iterations n_h, n_r
    "k": Range(1, 1000),  # grasps kept K_h, K_r
    "n_chains": Range(1, 4096),  # annealing chains evaluated as one batch
    "seed": SEED_RANGE,
    "vertex_k": Range(1, 10_000),  # nearest vertices summed in c_v (eq 3.4)
    "pool": Range(1, 10_000),  # distinct pre-grasps kept for closing
    "gws_mu": Range(1e-3, 10.0),  # Coulomb friction [-]; 0 gives the reference no closure
    "gws_cone_edges": Range(3, 64),  # edges per friction cone
    "ik_check_interval": Range(1, 10_000_000),  # iterations between IK checks (§3.2.2)
    "avoid_radius": Range(0.0, 10.0),  # avoid-list radius, normalized state units
    "ik_restarts": Range(0, 1000),  # random restarts per IK query
    "target_angle": Range(0.0, math.pi),  # G of eq 3.8 [rad]
    "hull_penalty": Range(1.0, 1e6),  # H_q [quality units], above any quality
    "hull_cost_penalty": Range(1e-3, 1e12),  # H [cost units]
    "clearance": Range(0.0, 1.0),  # [m]
    "dense_spacing": Range(1e-4, 0.05),  # [m]
    "penetration_tolerance": Range(0.0, 0.05),  # [m]
    "handoff_retreat": Range(0.0, 0.5),  # [m], the hander's retreat at the handoff pose
    "sweep_clearance": Range(0.0, 0.05),  # [m]
    "min_rim_margin": Range(0.0, 0.01),  # [m], up to the largest disc measured (contact_margin)
    "max_tip_fingers": Range(0, TIP_FINGERS_ANY),  # under-actuated fingers touching by tips alone
}
"""Inclusive range of every numeric tunable (core names)."""


class ParameterError(PlanningError):
    """A tunable out of its range; `name` is the field (core name) that was refused."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(message)
        self.name = name


def check_range(name: str, value: object) -> None:
    """Refuse `value` for the tunable `name` unless it has the right type and is in `RANGES`.

    Integers (by the range's bounds) must be integers, not bools; floats finite numbers.
    """
    low, high = RANGES[name]
    integer = isinstance(low, int) and isinstance(high, int)
    if integer and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
        raise ParameterError(name, f"{name} must be an integer, got {value!r}")
    if not (isinstance(value, numbers.Real) and not isinstance(value, bool)):
        raise ParameterError(name, f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or not low <= value <= high:
        raise ParameterError(name, f"{name} must be in [{low}, {high}], got {value!r}")


def _check_density(density: object) -> None:
    """ParameterError unless `density` [kg/m^3] is a finite number > 0."""
    ok = isinstance(density, numbers.Real) and math.isfinite(density) and density > 0
    if not ok:
        raise ParameterError(
            "object_density", f"object_density must be > 0 kg/m^3, got {density!r}"
        )


@dataclass(frozen=True)
class SearchParams:
    """What both searches share; `validate()` raises ParameterError when out of range.

    - `n_iterations` (n_h, n_r) and `k` (K_h, K_r) of Algorithm 1; `n_chains`
      annealing chains; `seed` of the annealer (same seed, same result).
    - `weights`: the heuristic weights of eqs 3.1 and 3.6.
    - `vertex_k`: nearest vertices in eq 3.4; `pool`: distinct pre-grasps kept by
      the annealer for closing (the first K that survive are used).
    - `gws_mu`, `gws_cone_edges`: friction coefficient and cone edges of the GWS; the
      hander's and the receiver's must agree for q_h and Q_r to share one scale
      (`algorithm1.evaluate_pairs` passes the hander's on).
    - `backend`: how the annealer's costs are computed, "compiled" (numba kernels,
      `handoff_core.kernels`) or "numpy" (the reference); both give the same plans.
    """

    n_iterations: int = 70_000
    k: int = 6
    n_chains: int = 32
    seed: int = 0
    weights: HeuristicWeights = field(default_factory=HeuristicWeights)
    vertex_k: int = DEFAULT_VERTEX_K
    pool: int = 40
    gws_mu: float = 0.5
    gws_cone_edges: int = 8
    backend: str = "compiled"

    def validate(self) -> None:
        """Refuse parameters that cannot give a plan, naming the field and the reason."""
        for f in fields(self):
            if f.name in RANGES:
                check_range(f.name, getattr(self, f.name))
        if self.backend not in BACKENDS:
            raise ParameterError(
                "backend", f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}"
            )
        if self.k > self.n_iterations:
            raise ParameterError(
                "k", f"k ({self.k}) must not exceed n_iterations ({self.n_iterations})"
            )
        if self.n_chains > self.n_iterations:
            raise ParameterError(
                "n_chains",
                f"n_chains ({self.n_chains}) must not exceed n_iterations ({self.n_iterations})",
            )
        if not isinstance(self.weights, HeuristicWeights):
            raise ParameterError(
                "weights", f"weights must be HeuristicWeights, got {type(self.weights)}"
            )
        HeuristicWeights(**vars(self.weights))  # re-validates weights built elsewhere

    @property
    def gws(self) -> GwsParams:
        """The GWS parameters of the quality scale (`quality.normalized_quality`)."""
        return GwsParams(mu=self.gws_mu, cone_edges=self.gws_cone_edges)


@dataclass(frozen=True)
class HanderParams(SearchParams):
    """Tunables of the hander search (Algorithm 1 steps 1-2), beyond `SearchParams`.

    - `ik_check_interval`: iterations between IK checks of a chain (§3.2.2, 500);
      `avoid_radius`: distance (normalized state units) within which a state of the
      avoid list makes a chain jump; `ik_restarts`: random restarts per IK query.
    - `rank_by`: the key of Algorithm 1 step 7, "Q_p" (eq 3.10, the thesis) or "q_h"
      (the hander's own GWS quality, as Ciocarlie et al.'s planner ranks: the baseline
      and the `no-receiver-ranking` ablation of the evaluation).
    - `handoff_ik`: when the planner knows the handoff pose (`HanderPlanner.X_BO_handoff`,
      the scene's `handoff.X_WO`), a state or grasp also needs an arm IK solution with the
      object presented there (palm at X_BO_handoff X_OG), and one with the palm
      `handoff_retreat` [m] back along its axis (the executive's straight retreat after
      the release, `ExecutionParams.retreat_distance`; 0: not checked), in the avoid-list
      check and in the final filter; False: the IK at the pick alone, as in the thesis
      (§3.2.2).
    - `hold_weight`: a closed grasp must hold the object's weight, at the pick and (when
      the planner knows it) at the handoff pose, with at most the gripper's rated
      `grip_force` of total normal force (`weight_load`; CANNOT_HOLD_WEIGHT otherwise),
      the object filled at `object_density` [kg/m^3] (the simulator's default); False:
      the thesis' GWS re-rank alone.
    - `physics_trial`: a grasp that passes every other check is tried in the simulator
      before it is accepted (`sim.grasp_trial`: the hand alone closes on the object
      resting on a table top and lifts it; DROPS_IN_SIMULATION when the object stays
      behind or falls out), the object filled at `object_density`. Off by default: in
      the evaluation it caught 6 of the 11 hander grasps that did not lift the object,
      but the grasps that replaced them failed later in the handoff as often (21 of the
      same 54 trials succeeded with it and without it), and each trial costs about
      0.3 s of planning (0.28-0.47 s, `make bench BENCH=hander`).
    """

    ik_check_interval: int = 500
    avoid_radius: float = 0.1
    ik_restarts: int = 2
    rank_by: str = "Q_p"
    handoff_ik: bool = True
    handoff_retreat: float = 0.08
    hold_weight: bool = True
    object_density: float = OBJECT_DENSITY
    physics_trial: bool = False
    max_tip_fingers: int = TIP_FINGERS_ANY

    def validate(self) -> None:
        """`SearchParams.validate`, `rank_by` one of `RANK_KEYS`, the switches booleans."""
        super().validate()
        if self.rank_by not in RANK_KEYS:
            raise ParameterError(
                "rank_by", f"rank_by must be one of {', '.join(RANK_KEYS)}, got {self.rank_by!r}"
            )
        for name in ("handoff_ik", "hold_weight", "physics_trial"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(
                    name, f"{name} must be True or False, got {getattr(self, name)!r}"
                )
        _check_density(self.object_density)


@dataclass(frozen=True)
class ReceiverParams(SearchParams):
    """Tunables of the receiver search (Algorithm 1 steps 4-5), beyond `SearchParams`.

    - `target_angle` G of eq 3.8 [rad] in [0, pi] between the approach axes
      (palm +z) of the two grippers; pi: the grippers face each other.
    - `hull_penalty` H_q [quality units, >= 1] subtracted from the pair quality,
      `hull_cost_penalty` H [cost units] added to C_f, when hulls intersect (§3.3.2).
    - `clearance` [m]: during annealing, samples of one gripper closer than this to
      the other gripper's primitives make the state infeasible; it covers the gaps
      between the 2-3 cm surface samples.
    - `dense_spacing` [m] of the samples used to verify closed grasps, and
      `penetration_tolerance` [m] allowed between the two closed grippers.
    - `hull_penalized`: apply H_q and H when the hulls intersect (§3.3.2; False: the
      `no-hull-penalty` ablation, q_r,i = the grasp's own quality, C_f its cost).
    - `avoid_hander`: the hander gripper is an obstacle of the search and of the
      closing (False: the receiver is planned on the object alone, as Ciocarlie et al.'s
      planner would, the baseline of the evaluation; the executive still checks the
      motion and the sweeps against the hander).
    - `min_rim_margin` [m] in [0, 0.01]: a closed grasp whose rim margin
      (`contact_margin.rim_margin`: the radius of the largest disc around each touching
      pad contact that stays on the face it presses on) is below it is rejected before
      its GWS, and the next pre-grasp by cost is closed (0: no grasp is refused). A pad
      on an edge slides off it as the object moves in the hander's compliant fingers
      while the receiver closes.
    - `place_clear`: when the planner knows where the object is set down (the scene's
      `final.X_WO`, `ReceiverPlanner.R_WO_final`), a receiving grasp must leave the
      object placeable: its hand above the table at that orientation or one equivalent
      to it (`place_clearance`), in the annealing (pre-grasp posture) and after
      closing (closed and release postures, CANNOT_PLACE); False: not checked (the
      baseline: Ciocarlie et al.'s planner knows nothing of the place).
    - `sweep_clearance` [m]: with `avoid_hander`, a closed receiving grasp whose fingers,
      closing from its pre-shape, or the hander's, opening from their closed posture to
      the more open of it and their pre-shape, come nearer than this to the other
      gripper is refused, COLLISION_WITH_HANDER (`finger_sweep`; the executive's
      `sweep_padding`, SWEEP_CLEARANCE, which it would refuse at the handoff; 0, the
      default: only penetration counts). Measured in the evaluation at 5 mm in both, the
      success did not change (23 of the same 48 trials) and the sphere's failures moved
      from the receiver's closing to the hander's release, so it is off by default;
      re-measured with the round-object release and the executive's curl check, the
      sphere's 18 thesis trials gave 4 against 8.
    - `hold_weight`: when the planner knows the orientations the object is held in
      (`ReceiverPlanner.R_WOs`: the scene's handoff and final poses), a closed receiving
      grasp must hold the object's weight in each of them with at most the gripper's
      `grip_force` of total normal force (CANNOT_HOLD_WEIGHT; `weight_load`, the object
      filled at `object_density` [kg/m^3]): the receiver carries it alone once the hander
      lets go. False: not checked (the baseline).
    - `max_tip_fingers`: as `HanderParams.max_tip_fingers`, for the receiving grasps
      (TIP_GRIP), the first check of a closed candidate.
    - `physics_trial`: a receiving grasp that passes every other check is tried in the
      simulator before it is accepted (`sim.grasp_trial` with the object pinned at the
      handoff orientation, `ReceiverPlanner.R_WO_handoff`: the receiver's hand alone
      closes on it, the pin is removed and the object must stay in the hand;
      DROPS_IN_SIMULATION otherwise), the object filled at `object_density`. Off by
      default (the evaluation's `receiver-trial` method measures it); without a known
      handoff orientation there is no trial.
    """

    pool: int = 24
    target_angle: float = math.pi
    hull_penalty: float = HULL_PENALTY
    hull_cost_penalty: float = 1.0e3
    clearance: float = 0.005
    dense_spacing: float = 0.004
    penetration_tolerance: float = 0.001
    hull_penalized: bool = True
    avoid_hander: bool = True
    min_rim_margin: float = 0.0
    place_clear: bool = True
    sweep_clearance: float = 0.0
    hold_weight: bool = True
    object_density: float = OBJECT_DENSITY
    max_tip_fingers: int = TIP_FINGERS_ANY
    physics_trial: bool = False

    def validate(self) -> None:
        """`SearchParams.validate`, and the switches booleans."""
        super().validate()
        switches = ("hull_penalized", "avoid_hander", "place_clear", "hold_weight", "physics_trial")
        for name in switches:
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(
                    name, f"{name} must be True or False, got {getattr(self, name)!r}"
                )
        _check_density(self.object_density)
