"""Algorithm 1 steps 4-5: receiving grasps for one hander grasp.

For one hander grasp (its palm pose X_OGh and closed finger joints, §3.3):

1. VFSR annealing (eqs 3.11-3.13) of the receiving gripper over the same
   approach-space states as the hander (`GraspStateSpace`) minimizes
   C_r = C_h + k_dg c_dg + k_ag c_ag (eqs 3.6-3.8, `cost_models.ReceiverCostModel`).
   The hander gripper, closed on the object, is an obstacle (`obstacles`): a state
   is infeasible when a surface sample of the receiver is inside the object, or
   when a sample of either gripper lies within `clearance` of the other gripper's
   primitives. There is no table (the object is held in the air) and, in the
   plan, no IK check (§3.2.2: IK only for the hander). A search that finds no
   feasible state gives an evaluation without pairs, code NO_CANDIDATE.
2. The best distinct pre-grasps, in cost order, have their fingers closed
   (§3.2.3) against the object and the hander gripper together (contacts are
   taken on the object only), are scored by the GWS and checked with dense samples
   against the hander gripper (COLLISION_WITH_HANDER), their fingers' closing from the
   pre-shape and the hander's opening to let go for `ReceiverParams.sweep_clearance`
   from the other gripper (`finger_sweep`, COLLISION_WITH_HANDER), then, with
   `ReceiverParams.min_rim_margin` > 0, for pads clear of the object's edges
   (`RimMarginCheck`: a grasp whose rim margin, `contact_margin.rim_margin`, is below
   it is rejected, NO_FORCE_CLOSURE with the margin in its text, and counted in the
   stats as `rim_margin_rejected`), then for force closure (NO_FORCE_CLOSURE) and, with
   `ReceiverParams.hold_weight`, for holding the object's weight at the handoff and
   final orientations (CANNOT_HOLD_WEIGHT), until K_r are accepted
   (`grasp_search.close_and_score`) or the pool of pre-grasps is used up.
3. Each accepted receiving grasp gets the convex-hull test of §3.3.2 and its
   pair quality q_r,i (`quality.receiver_pair_quality`); pairs are ranked by
   it and Q_r is the mean of the top K_r (eq 3.9, `ranking`).

The re-plan on the held object (thesis §6.3, `evaluate` with `warm_start` and `ik`):
after the hander's grasp the object sits in the palm where it slid to, not where it
was planned. Steps 1-3 run again for the hander grasp as measured, with two additions:

- warm start: the receivers planned before execution, moved by the measured
  displacement of the object in the hander's palm (`moved_receivers`), are the
  starting states of the chains (cycled over all of them), and the search is cooler
  (`WARM_SCHEDULE`: chains refine around their start instead of spanning the box), so
  it reaches a cold run's best cost in fewer iterations (tests/core/test_replan.py,
  benchmarks/replan.py);
- receiver IK (`ReceiverIK`): with the object at its handoff pose X_BO in the
  receiver arm's base frame, every `check_interval` iterations a chain's state is
  checked for a receiver IK solution, infeasible states go to an avoid list and the
  chain jumps (the hander's §3.2.2, `annealing.anneal`); the kept states are checked
  at the end, and each closed candidate carries its arm joints (NO_IK otherwise).

Frames: O object, G a palm frame (Gh hander, Gr receiver), L a link, S a
collision primitive, B the receiver arm's base. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from handoff_core.annealing import AnnealResult, Schedule
from handoff_core.antipodal_seeds import initial_states
from handoff_core.arm import ArmModel
from handoff_core.closing import ClosingParams, dense_link_samples
from handoff_core.contact_margin import rim_margin
from handoff_core.cost_models import ReceiverCostModel
from handoff_core.errors import PlanningError
from handoff_core.finger_sweep import sweep_gap, sweep_postures
from handoff_core.grasp_search import (
    HeldLoad,
    Rejection,
    ScoredGrasps,
    close_and_score,
    ik_check,
    search_pre_grasps,
)
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.hull import hulls_intersect
from handoff_core.objects import GraspObject
from handoff_core.obstacles import HanderObstacle, ObjectWithObstacle, ReceiverCloser
from handoff_core.params import SWEEP_SAMPLES, ReceiverParams
from handoff_core.place_clearance import place_planes, placeable_postures
from handoff_core.progress import ProgressFn
from handoff_core.quality import receiver_pair_quality
from handoff_core.ranking import mean_receiver_quality, rank_pairs
from handoff_core.results import (
    GraspResult,
    ReceiverEvaluation,
    ReceiverPair,
    RejectionCode,
)
from handoff_core.scene import Scene
from handoff_core.tip_grip import TipGripCheck
from handoff_core.transforms import invert_pose, make_pose, transform_points
from handoff_core.weight_load import object_weight, weight_loads

WARM_SCHEDULE = Schedule(t0_generate=0.1)
"""Temperatures of a warm-started search: generation steps start at a tenth of the box
(median 1 cm of standoff, 18 deg of roll), so seeded chains refine their start."""


@dataclass
class RimMarginCheck:
    """A `grasp_search.Check` refusing closed grasps whose pads sit near an edge.

    A grasp whose rim margin (`contact_margin.rim_margin` of `gripper` on `obj`'s mesh:
    the radius [m] of the largest disc around each touching pad contact that stays on its
    face, 0 when a pad is on an edge or none touches) is below `min_margin` [m] is
    rejected with NO_FORCE_CLOSURE (its closure does not survive the object's
    displacement in the hander's hand while the receiver closes) and a text giving the
    margin; `rejected` counts them. From the gripper description alone (its virtual
    contacts), for any gripper.
    """

    obj: GraspObject
    gripper: GripperModel
    min_margin: float
    rejected: int = 0

    def __call__(self, _i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
        margin = rim_margin(self.obj.mesh, self.gripper, grasp.X_OG, grasp.q_fingers)
        if margin >= self.min_margin:
            return None
        self.rejected += 1
        return Rejection(
            RejectionCode.NO_FORCE_CLOSURE,
            f"pads near an edge of {self.obj.name}: rim margin {1e3 * margin:.0f} mm below "
            f"min_rim_margin {1e3 * self.min_margin:.1f} mm (a pad slides off its face as the "
            "object moves in the hander's hand)",
        )


@dataclass(frozen=True)
class ReceiverIK:
    """The receiver arm's IK inside the search (§3.2.2, as for the hander).

    `arm`: the receiver arm (tip at its palm); `X_BO` (4, 4): the object's pose in the
    arm's base frame at the handoff; `check_interval`: iterations between two checks of
    a chain; `avoid_radius`: normalized-state radius of the avoid list; `restarts`:
    random restarts per IK query.
    """

    arm: ArmModel
    X_BO: np.ndarray
    check_interval: int = 500
    avoid_radius: float = 0.1
    restarts: int = 2
    cache: dict = field(default_factory=dict, compare=False, repr=False)

    def solve(self, X_OG: np.ndarray, seed: int) -> np.ndarray | None:
        """Arm joints [rad] placing the palm at X_BO X_OG, or None (memoized by pose)."""
        key = np.round(np.asarray(X_OG, dtype=float), 9).tobytes()
        if key not in self.cache:
            rng = np.random.default_rng(seed)
            result = self.arm.ik(self.X_BO @ X_OG, restarts=self.restarts, rng=rng)
            self.cache[key] = result.q if result.success else None
        return self.cache[key]


def moved_receivers(
    receivers: Sequence[GraspResult], X_OGh_planned: np.ndarray, X_OGh_held: np.ndarray
) -> list[GraspResult]:
    """Receiver grasps planned for the hander at X_OGh_planned, moved with the hander's palm
    to where it holds the object, X_OGh_held (4, 4): X_OGr' = X_OGh_held X_OGh_planned^-1
    X_OGr. The object's displacement in the palm, X_GO_held = X_GO_planned D, moves every
    receiver by D^-1 = X_OGh_held X_GhO_planned in O, so each keeps its pose relative to
    the hander gripper (its clearance c_dg and angle c_ag of eqs 3.7-3.8); copies, with
    cost and scores as planned.
    """
    D_inv = np.asarray(X_OGh_held, dtype=float) @ invert_pose(np.asarray(X_OGh_planned))
    out = []
    for g in receivers:
        moved = GraspResult(
            gripper=g.gripper,
            X_OG=D_inv @ g.X_OG,
            amplitudes=np.array(g.amplitudes, dtype=float),
            finger_joint_names=list(g.finger_joint_names),
            q_fingers=np.array(g.q_fingers, dtype=float),
            cost=g.cost,
            epsilon=g.epsilon,
            volume=g.volume,
            quality=g.quality,
        )
        out.append(moved)
    return out


def check_hander_grasp(grasp: GraspResult, gripper: GripperModel) -> tuple[np.ndarray, np.ndarray]:
    """The hander grasp's X_OG (4, 4) and closed q (nj,), or PlanningError saying what is wrong."""
    try:
        X = np.asarray(grasp.X_OG, dtype=float)
        q = np.asarray(grasp.q_fingers, dtype=float).reshape(-1)
    except (TypeError, ValueError, AttributeError) as exc:
        raise PlanningError(f"hander grasp has no usable pose / finger joints: {exc}") from exc
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise PlanningError("hander grasp pose X_OG must be a finite 4x4 matrix (NaN or inf found)")
    R = X[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise PlanningError("hander grasp pose X_OG has a rotation part that is not a rotation")
    if np.abs(X[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
        raise PlanningError("hander grasp pose X_OG must have the last row [0, 0, 0, 1]")
    if q.shape != (gripper.n_joints,) or not np.all(np.isfinite(q)):
        raise PlanningError(
            f"hander grasp needs {gripper.n_joints} finite finger joint positions for "
            f"{gripper.name}, got {q.shape[0]}"
        )
    return X, q


def hander_release(grasp: GraspResult, gripper: GripperModel, q_closed: np.ndarray) -> np.ndarray:
    """The posture (nj,) the hander opens to at the handoff, as the executive opens it: the
    more open of its closed joints q_closed and its grasp's pre-shape (eigengrasp
    amplitudes); q_closed when the grasp has no usable amplitudes (no opening sweep)."""
    try:
        a = np.asarray(grasp.amplitudes, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return q_closed
    if a.shape != (gripper.eigengrasps.shape[0],) or not np.all(np.isfinite(a)):
        return q_closed
    return gripper.more_open(q_closed, gripper.joint_positions(a))


class ReceiverPlanner:
    """Receiving grasps for one gripper; build once, call `evaluate` per hander grasp."""

    def __init__(
        self,
        gripper: GripperModel,
        closing: ClosingParams | None = None,
        R_WO_final: np.ndarray | None = None,
        R_WO_handoff: np.ndarray | None = None,
    ) -> None:
        self.gripper = gripper
        self.closer = ReceiverCloser(gripper, closing)
        self.R_WO_final = None if R_WO_final is None else np.asarray(R_WO_final)[:3, :3]
        self.R_WO_handoff = None if R_WO_handoff is None else np.asarray(R_WO_handoff)[:3, :3]
        self._dense_cache: dict[float, list[np.ndarray]] = {}

    @classmethod
    def from_scene(cls, scene: Scene, arm_name: str = "receiver") -> ReceiverPlanner:
        """The planner for the gripper of a scene arm (no arm model: no IK for the
        receiver), with the orientations the scene hands the object over at
        (`handoff.X_WO`) and sets it down at (`final.X_WO`)."""
        return cls(
            load_gripper(scene.arm(arm_name).gripper),
            R_WO_final=scene.X_WO_final,
            R_WO_handoff=scene.X_WO_handoff,
        )

    @property
    def R_WOs(self) -> list[np.ndarray]:
        """The orientations (3, 3) the receiver holds the object in, where known: at the
        handoff and where it sets the object down."""
        return [R for R in (self.R_WO_handoff, self.R_WO_final) if R is not None]

    def held_load(self, obj: GraspObject, params: ReceiverParams) -> HeldLoad | None:
        """The object's weight in `R_WOs` with the gripper's grip force
        (`ReceiverParams.hold_weight`; None when off or no orientation is known)."""
        if not params.hold_weight or not self.R_WOs:
            return None
        weight = object_weight(obj, params.object_density)
        loads = weight_loads(weight, np.array(self.R_WOs), obj.characteristic_length)
        return HeldLoad(loads, float(self.gripper.grip_force))

    def place_planes(self, obj: GraspObject, params: ReceiverParams) -> np.ndarray | None:
        """The table planes of `obj` at its final orientations (`place_clearance`), or None
        when the place is not checked (`params.place_clear`) or not known."""
        if not params.place_clear or self.R_WO_final is None:
            return None
        return place_planes(obj, self.R_WO_final)

    def _dense(self, gripper: GripperModel, spacing: float) -> list[np.ndarray]:
        if gripper is self.gripper:
            if spacing not in self._dense_cache:
                self._dense_cache[spacing] = dense_link_samples(gripper, spacing)
            return self._dense_cache[spacing]
        return dense_link_samples(gripper, spacing)

    def dense_samples_O(
        self, gripper: GripperModel, X_OG: np.ndarray, q: np.ndarray, spacing: float
    ) -> np.ndarray:
        """Dense surface samples `(M, 3)` of `gripper` at (X_OG, q) in O, `spacing` [m] apart."""
        X_GL = gripper.link_poses(q)
        parts = [
            transform_points(X_OG @ X_GL[i], p_L)
            for i, p_L in enumerate(self._dense(gripper, spacing))
        ]
        return np.concatenate([p for p in parts if p.size])

    def grippers_penetration(
        self,
        hander: HanderObstacle,
        X_OGr: np.ndarray,
        q_receiver: np.ndarray,
        spacing: float,
        hander_dense_O: np.ndarray | None = None,
    ) -> float:
        """Deepest penetration [m] (>= 0) between the two grippers, from dense samples both ways.

        The receiver's palm at `X_OGr` with finger joints `q_receiver` [rad]; samples
        `spacing` [m] apart (`hander_dense_O`: the hander's, if already computed).
        """
        p_r = self.dense_samples_O(self.gripper, X_OGr, q_receiver, spacing)
        deepest = 0.0
        near = hander.near_points(p_r, 0.0)
        if near.any():
            deepest = max(deepest, float(-hander.signed_distance(p_r[near]).min()))
        p_h = (
            hander_dense_O
            if hander_dense_O is not None
            else self.dense_samples_O(hander.gripper, hander.X_OG, hander.q, spacing)
        )
        X_OS = self.gripper.placed_shape_poses(X_OGr[None], q_receiver[None])
        near = self.gripper.primitives.near(X_OS, p_h, 0.0)[0]
        if near.any():
            p_G = transform_points(np.linalg.inv(X_OGr), p_h[near])
            deepest = max(deepest, float(-self.gripper.signed_distance(q_receiver, p_G).min()))
        return deepest

    def search(
        self,
        obj: GraspObject,
        hander: HanderObstacle,
        params: ReceiverParams,
        progress: ProgressFn | None = None,
        warm_start: Sequence[GraspResult] = (),
        ik: ReceiverIK | None = None,
    ) -> tuple[GraspStateSpace, AnnealResult]:
        """Step 4 alone: the annealing of C_r around the held object (module docstring).

        `warm_start`: receiver grasps (X_OG, amplitudes) the chains start from (the
        first n_chains, cycled over all chains: each refines one), searched with
        `WARM_SCHEDULE`; `ik`: the receiver arm's IK check with its avoid list. Returns
        the state space and the annealing's result.
        """
        space = GraspStateSpace.for_grasp(obj, self.gripper)
        cost = ReceiverCostModel(
            obj,
            self.gripper,
            space,
            hander,
            weights=params.weights,
            vertex_k=params.vertex_k,
            target_angle=params.target_angle,
            clearance=params.clearance,
            backend=params.backend,
            avoid_hander=params.avoid_hander,
            place_planes=self.place_planes(obj, params),
        )
        initial = None if warm_start else initial_states(cost, params.n_chains, params.seed)
        if warm_start:
            seeds = list(warm_start)[: params.n_chains]
            X = np.array([np.asarray(g.X_OG, dtype=float) for g in seeds])
            a = np.array([np.asarray(g.amplitudes, dtype=float) for g in seeds])
            initial = space.from_grasps(X, a)
            initial = np.resize(initial, (params.n_chains, initial.shape[1]))  # cycled
        check_fn = None
        if ik is not None:

            def check_fn(state: np.ndarray) -> bool:
                return ik.solve(space.palm_pose(state), params.seed) is not None

        result = search_pre_grasps(
            cost,
            params,
            progress,
            "receiver re-plan" if warm_start else "receiver annealing",
            check_fn=check_fn,
            check_interval=500 if ik is None else ik.check_interval,
            avoid_radius=0.1 if ik is None else ik.avoid_radius,
            initial=initial,
            schedule=WARM_SCHEDULE if warm_start else None,
        )
        return space, result

    def evaluate(
        self,
        obj: GraspObject,
        hander_grasp: GraspResult,
        hander_gripper: GripperModel,
        params: ReceiverParams,
        progress: ProgressFn | None = None,
        warm_start: Sequence[GraspResult] = (),
        ik: ReceiverIK | None = None,
    ) -> ReceiverEvaluation:
        """Algorithm 1 steps 4-5 for one hander grasp: K_r receiving grasps, ranked, and Q_r.

        `hander_grasp` gives the hander's palm pose X_OG and closed finger
        joints q_fingers on `obj`, for `hander_gripper`. Raises PlanningError
        for bad parameters or a malformed hander grasp; a hander grasp that
        leaves no feasible receiving grasp gives an evaluation without pairs,
        Q_r = -H_q, code NO_CANDIDATE and the `reason`, so it ranks last instead
        of failing a plan. The re-plan on the held object (module docstring):
        `warm_start` seeds the search with receiver grasps (e.g. `moved_receivers`),
        `ik` keeps only receivers the receiver arm reaches (each with its q_arm).
        """
        params.validate()
        X_OGh, q_hander = check_hander_grasp(hander_grasp, hander_gripper)
        timing: dict[str, float] = {}
        t_start = time.perf_counter()
        hander = HanderObstacle(
            hander_gripper, X_OGh, q_hander, hander_release(hander_grasp, hander_gripper, q_hander)
        )
        space, result = self.search(obj, hander, params, progress, warm_start, ik)
        timing["annealing"] = time.perf_counter() - t_start
        if result.states.shape[0] == 0:
            timing["total"] = time.perf_counter() - t_start
            return ReceiverEvaluation(
                pairs=[],
                Q_r=mean_receiver_quality([], params.k, params.hull_penalty),
                rejected=[],
                timing=timing,
                gws=params.gws,
                k=params.k,
                stats={"iterations": params.n_iterations, "candidates_closed": 0},
                rejection_code=RejectionCode.NO_CANDIDATE,
                reason=(
                    f"no collision-free receiving grasp of {obj.name} found in "
                    f"{params.n_iterations} iterations: the hander grasp leaves no room"
                    + ("" if ik is None else " within the receiver arm's reach")
                ),
            )
        t_close = time.perf_counter()
        rim = RimMarginCheck(obj, self.gripper, params.min_rim_margin)
        tips = TipGripCheck(self.gripper, params.max_tip_fingers)
        tally: dict[str, float] = {}
        scored = self.close_and_score(
            obj,
            hander,
            space,
            result,
            params,
            ik,
            rim,
            tips,
            trial=self.physics_trial(obj, params, tally),
        )
        timing["closing_and_gws"] = time.perf_counter() - t_close
        if "physics_trial" in tally:
            timing["physics_trial"] = tally["physics_trial"]

        t_hull = time.perf_counter()
        pairs = rank_pairs(
            [self._pair(grasp, hander, params) for grasp in scored.accepted],
        )
        timing["hull"] = time.perf_counter() - t_hull
        Q_r = mean_receiver_quality([p.pair_quality for p in pairs], params.k, params.hull_penalty)
        timing["total"] = time.perf_counter() - t_start
        return ReceiverEvaluation(
            pairs=pairs,
            Q_r=Q_r,
            rejected=scored.rejected,
            timing=timing,
            gws=params.gws,
            k=params.k,
            stats={
                "iterations": int(result.n_evaluations),
                "best_cost": float(result.costs[0]),
                "candidates_closed": scored.n_closed,
                "hull_intersections": sum(p.hull_intersects for p in pairs),
                "warm_seeds": min(len(warm_start), params.n_chains),
                "ik_checks": int(result.n_checks),
                "avoid_list": int(result.avoid_list.shape[0]),
                "rim_margin_rejected": rim.rejected,
                "tip_grip_rejected": tips.rejected,
                "physics_trials": int(tally.get("physics_trials", 0)),
                "physics_dropped": int(tally.get("physics_dropped", 0)),
            },
        )

    def _pair(
        self, grasp: GraspResult, hander: HanderObstacle, params: ReceiverParams
    ) -> ReceiverPair:
        """§3.3.2 for an accepted receiving grasp: hull test, C_f and q_r,i."""
        intersects = hulls_intersect(
            (self.gripper, grasp.X_OG, grasp.q_fingers), (hander.gripper, hander.X_OG, hander.q)
        )
        penalized = intersects and params.hull_penalized
        return ReceiverPair(
            receiver=grasp,
            hull_intersects=intersects,
            final_cost=grasp.cost + (params.hull_cost_penalty if penalized else 0.0),
            pair_quality=receiver_pair_quality(grasp.quality, penalized, params.hull_penalty),
        )

    def close_and_score(
        self,
        obj: GraspObject,
        hander: HanderObstacle,
        space: GraspStateSpace,
        pre_grasps,
        params: ReceiverParams,
        ik: ReceiverIK | None = None,
        rim: RimMarginCheck | None = None,
        tips: TipGripCheck | None = None,
        trial: Callable[[GraspResult], Rejection | None] | None = None,
    ) -> ScoredGrasps:
        """Close, score and check pre-grasps (states of `space`, costs) until K_r are accepted.

        Like the hander's, a pre-grasp that sinks into the object between the
        annealer's coarse samples is first backed out along its approach axis
        (object only); the dense check against the hander gripper comes after
        closing, so it covers the retreat too. `ik`: each candidate gets the receiver
        arm's joints at its (backed-out) palm pose (the annealer's solution when it did not
        move, memoized); one without any is rejected, NO_IK. `rim`: the rim-margin check,
        last before the GWS (default: from `params.min_rim_margin`; none when it is 0).
        `tips`: the tip-grip check (`tip_grip`), first (default: from
        `params.max_tip_fingers`; none when it allows every finger). `trial`: the last
        check of a candidate that passed all others (`physics_trial`; None: none).
        """
        if rim is None:
            rim = RimMarginCheck(obj, self.gripper, params.min_rim_margin)
        rim_checks = [rim] if rim.min_margin > 0.0 else []
        if tips is None:
            tips = TipGripCheck(self.gripper, params.max_tip_fingers)
        tip_checks = [tips] if tips.active else []
        reach: dict = {}
        ik_checks: list = []
        if ik is not None:

            def arm_joints(i: int, X_OG: np.ndarray, moved: float) -> np.ndarray | None:
                return ik.solve(X_OG, params.seed + i) if np.isfinite(moved) else None

            reach = {"arm": arm_joints, "arm_joint_names": list(ik.arm.joint_names)}
            ik_checks = [ik_check]
        hander_dense = self.dense_samples_O(
            hander.gripper, hander.X_OG, hander.q, params.dense_spacing
        )

        def clear_of_hander(_i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
            depth = self.grippers_penetration(
                hander, grasp.X_OG, grasp.q_fingers, params.dense_spacing, hander_dense
            )
            if depth <= params.penetration_tolerance:
                return None
            return Rejection(
                RejectionCode.COLLISION_WITH_HANDER,
                f"collision with the hander gripper ({1e3 * depth:.1f} mm deep)",
            )

        planes = self.place_planes(obj, params)
        place_checks = []
        if planes is not None:
            a_all = space.to_grasps(pre_grasps.states)[1]

            def can_place(i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
                """CANNOT_PLACE: the closed hand, or the hand opened to release the object,
                below the table at every final orientation (`place_clearance`)."""
                q_closed = grasp.q_fingers
                q_release = self.gripper.more_open(q_closed, self.gripper.joint_positions(a_all[i]))
                p_Os = [
                    transform_points(grasp.X_OG, self.gripper.surface_points(q))
                    for q in (q_closed, q_release)
                ]
                if placeable_postures(p_Os, planes):
                    return None
                return Rejection(
                    RejectionCode.CANNOT_PLACE,
                    "the hand is under the object at every final orientation: it cannot set "
                    "the object down",
                )

            place_checks = [can_place]
        held = self.held_load(obj, params)
        if not params.avoid_hander:  # planned on the object alone (the baseline)
            return close_and_score(
                self.closer,
                obj,
                pre_grasps,
                space,
                params.k,
                params.gws,
                checks=[*tip_checks, *ik_checks, *place_checks, *rim_checks],
                held=held,
                trial=trial,
                **reach,
            )
        sweep_checks = [self._sweep_check(hander, params)] if params.sweep_clearance > 0 else []
        return close_and_score(
            self.closer,
            obj,
            pre_grasps,
            space,
            params.k,
            params.gws,
            body=ObjectWithObstacle(obj, hander),
            checks=[
                *tip_checks,
                *ik_checks,
                *place_checks,
                clear_of_hander,
                *sweep_checks,
                *rim_checks,
            ],
            held=held,
            trial=trial,
            **reach,
        )

    def physics_trial(
        self, obj: GraspObject, params: ReceiverParams, tally: dict[str, float]
    ) -> Callable[[GraspResult], Rejection | None] | None:
        """The `close_and_score` trial of `params.physics_trial` (None when off or when the
        handoff orientation is not known): the receiver's hand alone closes on the object
        pinned at `R_WO_handoff`, then the pin is removed (`sim.grasp_trial`, support
        "pinned"; each trial builds and frees its own simulator). `tally` counts them."""
        if not params.physics_trial or self.R_WO_handoff is None:
            return None
        from handoff_core.sim.grasp_trial import trial_check

        X_WO = make_pose(self.R_WO_handoff, np.zeros(3))  # only gravity's direction in O counts
        return trial_check(self.gripper, obj, params.object_density, X_WO, "pinned", tally)

    def _sweep_check(self, hander: HanderObstacle, params: ReceiverParams):
        """A `grasp_search.Check`: COLLISION_WITH_HANDER when the receiver's fingers closing
        from the grasp's pre-shape, or the hander's opening to `hander.q_release` against
        the closed receiver, come within `params.sweep_clearance` of the other gripper
        (`finger_sweep`; `ReceiverParams`)."""
        c, spacing = params.sweep_clearance, params.dense_spacing
        own = self._dense(self.gripper, spacing)
        opens = not np.allclose(hander.q_release, hander.q)
        hander_samples = dense_link_samples(hander.gripper, spacing) if opens else []
        opening = sweep_postures(hander.q, hander.q_release, SWEEP_SAMPLES) if opens else []

        def sweeps_clear(_i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
            q_pre = self.gripper.joint_positions(grasp.amplitudes)
            closing = sweep_postures(q_pre, grasp.q_fingers, SWEEP_SAMPLES)
            gap = sweep_gap(self.gripper, grasp.X_OG, own, closing, hander, c)
            what = "its fingers closing from the pre-shape pass"
            if gap >= c and opens:
                held = HanderObstacle(self.gripper, grasp.X_OG, grasp.q_fingers)
                gap = sweep_gap(hander.gripper, hander.X_OG, hander_samples, opening, held, c)
                what = "the hander's fingers opening to let go pass"
            if gap >= c:
                return None
            return Rejection(
                RejectionCode.COLLISION_WITH_HANDER,
                f"{what} {1e3 * gap:.1f} mm from the other gripper, within sweep_clearance "
                f"{1e3 * c:.0f} mm",
            )

        return sweeps_clear
