"""The candidate pipeline both planners share: anneal pre-grasps, then close, check and score.

1. `search_pre_grasps` (Algorithm 1 steps 1 and 4): VFSR annealing (eqs 3.11-3.13)
   of a cost model (`cost_models`) over its `GraspStateSpace`, keeping the
   max(pool, K) best distinct pre-grasps in cost order.
2. `close_and_score` (steps 2 and 5, §3.2.3): in cost order, each pre-grasp is
   backed out of the object if it sank in between the annealer's coarse collision
   samples, its fingers are closed to contact and it is checked by the planner's own
   `checks` (the hander: penetration, IK; the receiver: collision with the hander
   gripper); one that passes has its GWS epsilon and volume computed and put on the
   one quality scale (`quality.normalized_quality`) and is tested for force closure.
   The first K that pass are accepted; every other closed candidate is kept,
   rejected, with its `RejectionCode` and a text (MoveIt Task Constructor style
   introspection).
3. `search_until_k` (K honoured): when fewer than K pass, up to `MAX_RESTARTS` more
   annealing runs (other seeds, half the budget each) supply new pre-grasps, those
   within the distinct radius of one already tried skipped, until K pass; a plan
   still short says why (`shortfall`: "found 2 of 6: 38 NO_FORCE_CLOSURE ...").

Frames: O object, G palm, B the arm's base. Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from handoff_core.annealing import AnnealResult, CheckFn, Schedule, anneal, near_states
from handoff_core.closing import FingerCloser
from handoff_core.cost_models import HanderCostModel
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gws import GwsParams, grasp_quality
from handoff_core.objects import GraspObject
from handoff_core.params import SearchParams
from handoff_core.progress import ProgressFn
from handoff_core.quality import normalized_quality
from handoff_core.results import GraspResult, RejectionCode, rejection_summary

MAX_RESTARTS = 2
"""Extra annealing runs `search_until_k` may add when fewer than K candidates pass."""
RESTART_SEED_STRIDE = 1_000_003
"""Restart r anneals with seed + r * RESTART_SEED_STRIDE."""
DISTINCT_RADIUS = 0.1
"""Normalized-state distance within which two pre-grasps are the same (`anneal`'s default)."""


@dataclass(frozen=True)
class Rejection:
    """Why a closed candidate is dropped: a code for programs, a text for people."""

    code: RejectionCode
    text: str


Check = Callable[[int, GraspResult, float], Rejection | None]
"""A planner's test of a closed candidate, before its GWS: (its index in cost order, the
grasp, the closing's deepest penetration into the object [m]) -> a Rejection, or None."""

ArmSolver = Callable[[int, np.ndarray, float], np.ndarray | None]
"""Arm joints [rad] that reach candidate i at its palm pose X_OG (4, 4), after a retreat
of the given distance [m] (inf: no clear pose was found), or None if none do."""


@dataclass
class ScoredGrasps:
    """The outcome of `close_and_score`: accepted grasps in cost order (at most K), the
    rejected ones (each with its code and text), and how many pre-grasps were closed."""

    accepted: list[GraspResult]
    rejected: list[GraspResult]
    n_closed: int


def search_pre_grasps(
    cost: HanderCostModel,
    params: SearchParams,
    progress: ProgressFn | None,
    stage: str,
    check_fn: CheckFn | None = None,
    check_interval: int = 500,
    avoid_radius: float = 0.1,
    initial: np.ndarray | None = None,
    schedule: Schedule | None = None,
) -> AnnealResult:
    """VFSR annealing of `cost` with the budget, chains and seed of `params`.

    Keeps max(pool, K) distinct states; `check_fn` is the avoid-list check
    (§3.2.2, the hander's IK; the receiver's in a re-plan) every `check_interval`
    iterations within `avoid_radius`; progress is reported as `stage`. A warm start
    gives `initial` states (M, D) of the first M chains (at most n_chains; the others
    start at random) and usually a cooler `schedule` (default: `Schedule()`).
    """
    space = cost.space
    return anneal(
        cost,
        space.dimension,
        n_iterations=params.n_iterations,
        seed=params.seed,
        n_chains=params.n_chains,
        schedule=schedule or Schedule(),
        initial=initial,
        check_fn=check_fn,
        check_interval=check_interval,
        avoid_radius=avoid_radius,
        keep=max(params.pool, params.k),
        periodic=space.periodic,
        progress=progress,
        stage=stage,
        feasible_fn=cost.feasible,
    )


@dataclass
class SearchOutcome:
    """What `search_until_k` found: the closed grasps of every run, the annealing runs
    (the first with the requested seed and budget) and, when fewer than K passed, why."""

    scored: ScoredGrasps
    runs: list[AnnealResult]
    shortfall: str = ""

    @property
    def n_evaluations(self) -> int:
        return sum(r.n_evaluations for r in self.runs)

    @property
    def n_checks(self) -> int:
        return sum(r.n_checks for r in self.runs)

    @property
    def n_avoid(self) -> int:
        return sum(r.avoid_list.shape[0] for r in self.runs)


def shortfall(k: int, scored: ScoredGrasps, n_runs: int) -> str:
    """Why fewer than `k` grasps passed ("" if `k` did), for the response and the JSON."""
    found = len(scored.accepted)
    if found >= k:
        return ""
    why = rejection_summary(scored.rejected) or "no other candidate"
    runs = "annealing run" if n_runs == 1 else "annealing runs"
    return (
        f"found {found} of {k}: {why} among the {scored.n_closed} candidates closed "
        f"from {n_runs} {runs}"
    )


def search_until_k(
    params: SearchParams,
    search: Callable[[SearchParams], AnnealResult],
    close: Callable[[AnnealResult, int], ScoredGrasps],
    periodic: np.ndarray | None,
) -> SearchOutcome:
    """Anneal (`search(params)`) and close (`close(result, k_left)`) until K grasps pass.

    The first run is exactly the requested one; while fewer than K have passed, up to
    `MAX_RESTARTS` restarts with seed + r `RESTART_SEED_STRIDE` and half the budget
    each add their pre-grasps, skipping any within `DISTINCT_RADIUS` of a pre-grasp
    already closed, so the K returned are distinct. Stops early when a run finds none.
    """
    k = params.k
    result = search(params)
    runs = [result]
    scored = close(result, k)
    tried = result.states[: scored.n_closed]
    for r in range(1, MAX_RESTARTS + 1):
        if len(scored.accepted) >= k or result.states.shape[0] == 0:
            break
        budget = max(params.n_iterations // 2, params.n_chains, params.k)
        seed = (params.seed + r * RESTART_SEED_STRIDE) % (2**62)
        result = search(replace(params, seed=seed, n_iterations=budget))
        runs.append(result)
        fresh = ~near_states(result.states, tried, DISTINCT_RADIUS, periodic)
        result = _subset(result, fresh)
        more = close(result, k - len(scored.accepted))
        tried = np.concatenate([tried, result.states[: more.n_closed]])
        scored = ScoredGrasps(
            scored.accepted + more.accepted,
            scored.rejected + more.rejected,
            scored.n_closed + more.n_closed,
        )
    return SearchOutcome(scored, runs, shortfall(k, scored, len(runs)))


def _subset(result: AnnealResult, keep: np.ndarray) -> AnnealResult:
    """`result` with only the kept states (and their costs)."""
    return replace(result, states=result.states[keep], costs=result.costs[keep])


@dataclass(frozen=True)
class HeldLoad:
    """What the grasp must hold: `loads (L, 6)` wrenches (`weight_load.weight_loads`, one
    per object orientation it is held in) with at most `grip_force` [N] of total normal
    force, the gripper's rated grip."""

    loads: np.ndarray
    grip_force: float


def score_grasp(
    grasp: GraspResult, gws: GwsParams, torque_scale: float, held: HeldLoad | None = None
) -> None:
    """Set the GWS epsilon, volume (§3.2.3) and quality q of a closed grasp from its contacts,
    and with `held` the total normal force `hold_force` [N] that holds its loads.

    Fewer than two contacts leave epsilon = volume = 0 (and hold_force inf with `held`).
    `torque_scale` [m] is the object's characteristic length.
    """
    contacts = grasp.contacts
    loads = None if held is None else held.loads
    grasp.hold_force = 0.0 if held is None else np.inf
    if len(contacts) >= 2:
        quality = grasp_quality(
            np.array([c.p_OC for c in contacts]),
            np.array([c.n_OC for c in contacts]),
            gws,
            torque_scale,
            loads=loads,
        )
        grasp.epsilon, grasp.volume = quality.epsilon, quality.volume
        grasp.hold_force = quality.hold_force
    grasp.quality = float(normalized_quality(grasp.epsilon, grasp.volume, gws))


def ik_check(_i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
    """NO_IK when no arm configuration reaches the grasp (a `Check`)."""
    return None if grasp.ik_feasible else Rejection(RejectionCode.NO_IK, "no IK solution")


def force_closure(grasp: GraspResult) -> Rejection | None:
    """NO_FORCE_CLOSURE when the scored grasp's epsilon is 0."""
    if grasp.epsilon > 0.0:
        return None
    return Rejection(
        RejectionCode.NO_FORCE_CLOSURE,
        f"no force closure after closing ({len(grasp.contacts)} contacts)",
    )


def holds_load(grasp: GraspResult, held: HeldLoad) -> Rejection | None:
    """CANNOT_HOLD_WEIGHT when the scored grasp needs more than the grip force to hold its
    loads (the object's weight: it would turn or slide out of the fingers as it rises)."""
    if grasp.hold_force <= held.grip_force:
        return None
    return Rejection(
        RejectionCode.CANNOT_HOLD_WEIGHT,
        f"needs {grasp.hold_force:.0f} N of grip to hold the object's weight, the gripper "
        f"gives {held.grip_force:.0f} N",
    )


def close_and_score(
    closer: FingerCloser,
    obj: GraspObject,
    pre_grasps: AnnealResult,
    space: GraspStateSpace,
    k: int,
    gws: GwsParams,
    *,
    body: object | None = None,
    table_O: tuple[np.ndarray, float] | None = None,
    arm: ArmSolver | None = None,
    arm_joint_names: Sequence[str] = (),
    checks: Sequence[Check] = (),
    held: HeldLoad | None = None,
    trial: Callable[[GraspResult], Rejection | None] | None = None,
) -> ScoredGrasps:
    """Close, score and check `pre_grasps` (states of `space` and costs, best first) until `k` pass.

    `closer` closes the fingers of its gripper against `body` (default `obj`;
    the receiver passes `obstacles.ObjectWithObstacle`) and the table top `table_O`
    (n_O, h) in O; retreats are measured against `obj`. `arm` gives each candidate
    its arm joints (None: no arm, every candidate counts as reachable); `checks`
    run in order, then (GWS scored) the force-closure test, with `held` the load
    test (`holds_load`) and last `trial` (the dearest: `sim.grasp_trial`, the grasp in
    physics); the first failing one rejects the candidate (a candidate rejected by a
    check keeps epsilon = 0).
    """
    gripper = closer.gripper
    X_all, a_all = space.to_grasps(pre_grasps.states)
    q_pre = gripper.joint_positions(a_all)
    body = obj if body is None else body
    out = ScoredGrasps([], [], 0)
    for i in range(pre_grasps.states.shape[0]):
        if len(out.accepted) >= k:
            break
        X_OG, moved = closer.retreat(obj, X_all[i], q_pre[i])
        q_arm = None if arm is None else arm(i, X_OG, moved)
        closed = closer.close(body, X_OG[None], q_pre[i : i + 1], table_O)
        out.n_closed += 1
        grasp = GraspResult(
            gripper=gripper.name,
            X_OG=X_OG,
            amplitudes=a_all[i],
            finger_joint_names=list(gripper.joint_names),
            q_fingers=closed.q[0],
            contacts=closed.contacts[0],
            cost=float(pre_grasps.costs[i]),
            arm_joint_names=list(arm_joint_names),
            q_arm=q_arm,
            ik_feasible=arm is None or q_arm is not None,
        )
        depth = float(closed.penetration[0])
        rejection = next((r for check in checks if (r := check(i, grasp, depth))), None)
        if rejection is None:  # only candidates that pass the checks pay for the GWS
            score_grasp(grasp, gws, obj.characteristic_length, held)
            rejection = force_closure(grasp)
            if rejection is None and held is not None:
                rejection = holds_load(grasp, held)
            if rejection is None and trial is not None:
                rejection = trial(grasp)
        if rejection is None:
            out.accepted.append(grasp)
        else:
            grasp.reject(rejection.code, rejection.text)
            out.rejected.append(grasp)
    return out
