"""Algorithm 1, steps 1-2: synthesize hander grasps and re-rank them by the GWS (thesis §3.2).

1. VFSR annealing (eqs 3.11-3.13) over the approach-space pose and eigengrasp
   amplitudes of the hander gripper minimizes the heuristic cost C_h (eq 3.1,
   `cost_models.HanderCostModel`); states whose gripper penetrates the object or
   the support table are infeasible; every `ik_check_interval` iterations a
   chain's state is checked for IK-feasibility and infeasible states go to the
   avoid list (§3.2.2). The thesis checks the IK at the pick only (X_BO, the object
   on the table); with `HanderParams.handoff_ik` and a handoff pose X_BO_handoff (the
   scene's `handoff.X_WO` in the arm's base frame) a state must also have an IK
   solution with the object presented there, the palm at X_BO_handoff X_OG, and one
   with the palm `handoff_retreat` back along its axis (`presents`: the kinematic part
   of the executive's `choice.GraspChecks.presentable`, which also checks collisions).
   It is solved only for states whose pick IK succeeded, once per state (cached).
2. The best K_h distinct pre-grasps have their fingers closed to contact (§3.2.3),
   are scored by GWS epsilon and volume, and are re-ranked by their sum, each
   normalized by the reference grasp of `quality.py` (q_h = (epsilon / epsilon_ref
   + volume / volume_ref) / 2), the scale Q_p (eq 3.10) also uses
   (`grasp_search.close_and_score`). A candidate that penetrates the object
   (PENETRATES_OBJECT), has no IK solution (NO_IK), at the pick or, with
   `handoff_ik`, at the handoff pose for its closed palm pose X_OG (NO_IK, "at the
   handoff pose"; counted in `stats["handoff_ik_rejected"]`), or no force closure
   (NO_FORCE_CLOSURE), or (`HanderParams.hold_weight`) needs more than the gripper's
   grip force to hold the object's weight at the pick or the handoff pose
   (CANNOT_HOLD_WEIGHT, `weight_load`: the lift the thesis left to its raters) is
   rejected with that code and the next pre-grasp by cost takes its place. When fewer
   than K_h pass, restarts of the annealing supply more distinct pre-grasps
   (`grasp_search.search_until_k`); a plan still short of K_h says why in
   `HandoffPlan.shortfall`.
"""

from __future__ import annotations

import time

import numpy as np

from handoff_core.annealing import AnnealResult
from handoff_core.antipodal_seeds import initial_states
from handoff_core.arm import ArmModel, load_arm
from handoff_core.closing import ClosingParams, FingerCloser
from handoff_core.cost_models import HanderCostModel
from handoff_core.errors import PlanningError
from handoff_core.grasp_search import (
    HeldLoad,
    Rejection,
    ScoredGrasps,
    close_and_score,
    ik_check,
    search_pre_grasps,
    search_until_k,
)
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.objects import GraspObject
from handoff_core.params import HanderParams
from handoff_core.progress import ProgressFn
from handoff_core.results import GraspResult, HandoffPlan, RankedGrasp, RejectionCode
from handoff_core.scene import Scene, Table
from handoff_core.tip_grip import TipGripCheck
from handoff_core.transforms import invert_pose
from handoff_core.weight_load import object_weight, weight_loads

HANDOFF_IK_STREAM = 1
"""Random stream of the handoff IK (numpy seed (seed, 1)): the pick IK keeps its own."""
HANDOFF_IK_REASON = "no IK solution at the handoff pose or for the retreat from it"
"""The rejection text of a grasp the arm cannot present (code NO_IK)."""


class HanderPlanner:
    """Plans hander grasps for one arm + gripper; build once, call `plan` per request.

    `X_BO_handoff` (4, 4): the object's pose in the arm's base frame where it is
    presented to the receiver (None: unknown, the IK is checked at the pick only).
    """

    def __init__(
        self,
        gripper: GripperModel,
        arm: ArmModel | None,
        table: Table | None,
        X_WB: np.ndarray,
        closing: ClosingParams | None = None,
        X_BO_handoff: np.ndarray | None = None,
    ) -> None:
        self.gripper, self.arm, self.table, self.X_WB = gripper, arm, table, X_WB
        self.closer = FingerCloser(gripper, closing)
        self.X_BO_handoff = X_BO_handoff

    @classmethod
    def from_scene(cls, scene: Scene, arm_name: str = "hander") -> HanderPlanner:
        """The planner of a scene arm: its gripper, its URDF, the table, its base pose and
        the scene's handoff pose X_BO_handoff = X_WB^-1 X_WO_handoff."""
        placement = scene.arm(arm_name)
        gripper = load_gripper(placement.gripper)
        arm = load_arm(placement.urdf, tip_frame=gripper.palm_link)
        X_BO_handoff = invert_pose(placement.X_WB) @ scene.X_WO_handoff
        return cls(gripper, arm, scene.table, placement.X_WB, X_BO_handoff=X_BO_handoff)

    def checks_handoff_ik(self, params: HanderParams) -> bool:
        """Whether `plan` requires the IK at the handoff pose: `params.handoff_ik`, an arm
        and a known handoff pose."""
        return params.handoff_ik and self.arm is not None and self.X_BO_handoff is not None

    def presents(
        self,
        X_OG: np.ndarray,
        params: HanderParams,
        q_seed: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray | None:
        """Arm joints [rad] presenting the object with the palm at X_OG (4, 4, in O), or None.

        The palm goal is X_BG = X_BO_handoff X_OG; the joints must also reach the palm
        `params.handoff_retreat` [m] back along its axis, X_BG with p - d z_G (the
        executive's straight retreat), that IK seeded with the first. Each solve starts
        from `q_seed` and then `params.ik_restarts` random configurations.
        """
        X_BG = self.X_BO_handoff @ X_OG
        at = self.arm.ik(X_BG, q_seed, restarts=params.ik_restarts, rng=rng)
        if not at.success or params.handoff_retreat == 0.0:
            return at.q if at.success else None
        X_BP = X_BG.copy()
        X_BP[:3, 3] -= params.handoff_retreat * X_BG[:3, 2]
        back = self.arm.ik(X_BP, at.q, restarts=params.ik_restarts, rng=rng)
        return at.q if back.success else None

    def held_load(
        self, obj: GraspObject, X_BO: np.ndarray, params: HanderParams
    ) -> HeldLoad | None:
        """The object's weight at the pick (`X_BO`) and at the handoff pose, with the
        gripper's grip force (`HanderParams.hold_weight`; None when off)."""
        if not params.hold_weight:
            return None
        poses = [X_BO] + ([] if self.X_BO_handoff is None else [self.X_BO_handoff])
        R_WOs = np.array([(self.X_WB @ X)[:3, :3] for X in poses])
        weight = object_weight(obj, params.object_density)
        loads = weight_loads(weight, R_WOs, obj.characteristic_length)
        return HeldLoad(loads, float(self.gripper.grip_force))

    def table_in_object(self, X_BO: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The table top plane (n_O, h) in the object frame."""
        if self.table is None:
            return None
        return self.table.top_plane_in(self.X_WB @ X_BO)

    def plan(
        self,
        obj: GraspObject,
        X_BO: np.ndarray,
        params: HanderParams,
        progress: ProgressFn | None = None,
    ) -> HandoffPlan:
        """Algorithm 1 steps 1-2 for `obj` at `X_BO` (object pose in the arm's base frame).

        With `checks_handoff_ik(params)` every returned grasp also has an arm IK solution
        at the handoff pose (module docstring).
        """
        params.validate()
        timing: dict[str, float] = {}
        t_start = time.perf_counter()
        if self.arm is not None and not self.arm.reachable(X_BO[:3, 3]):
            raise PlanningError(
                f"object {obj.name} at {np.round(X_BO[:3, 3], 3).tolist()} m in the arm base "
                "frame is out of the arm's reach: no IK-feasible grasp can exist"
            )
        table_O = self.table_in_object(X_BO)
        held = self.held_load(obj, X_BO, params)
        space = GraspStateSpace.for_grasp(obj, self.gripper)
        cost = HanderCostModel(
            obj, self.gripper, space, params.weights, params.vertex_k, table_O,
            backend=params.backend,
        )  # fmt: skip
        ik_cache: dict[bytes, np.ndarray | None] = {}
        palm_cache: dict[bytes, np.ndarray] = {}  # X_OG of the states checked
        rng = np.random.default_rng(params.seed)

        def palm_pose(s: np.ndarray, key: bytes) -> np.ndarray:
            if key not in palm_cache:
                palm_cache[key] = space.palm_pose(s)
            return palm_cache[key]

        def ik_solution(s: np.ndarray) -> np.ndarray | None:
            key = np.asarray(s, dtype=float).tobytes()
            if key not in ik_cache:
                X_OG = palm_pose(s, key)
                result = self.arm.ik(X_BO @ X_OG, restarts=params.ik_restarts, rng=rng)
                ik_cache[key] = result.q if result.success else None
            return ik_cache[key]

        handoff_ik = self.checks_handoff_ik(params)
        handoff_cache: dict[bytes, np.ndarray | None] = {}
        handoff_rng = np.random.default_rng((params.seed, HANDOFF_IK_STREAM))
        n_handoff = {"solves": 0, "rejected": 0}

        def handoff_solution(s: np.ndarray) -> np.ndarray | None:
            """`presents` for a state whose pick IK succeeded (seeded there)."""
            key = np.asarray(s, dtype=float).tobytes()
            if key not in handoff_cache:
                n_handoff["solves"] += 1
                q_pick = ik_solution(s)
                handoff_cache[key] = self.presents(palm_pose(s, key), params, q_pick, handoff_rng)
            return handoff_cache[key]

        def feasible(s: np.ndarray) -> bool:
            """The avoid-list check (§3.2.2): pick IK, then (if on) the handoff IK."""
            if ik_solution(s) is None:
                return False
            return not handoff_ik or handoff_solution(s) is not None

        timing["annealing"] = timing["closing_and_gws"] = 0.0
        tally: dict[str, float] = {}
        trial = self._physics_trial(obj, X_BO, params, tally)
        tip_check = TipGripCheck(self.gripper, params.max_tip_fingers)

        def search(run_params: HanderParams) -> AnnealResult:
            t = time.perf_counter()
            restart = run_params.seed != params.seed
            initial = initial_states(cost, run_params.n_chains, run_params.seed, restart)
            result = search_pre_grasps(
                cost,
                run_params,
                progress,
                "annealing restart" if restart else "annealing",
                check_fn=None if self.arm is None else feasible,
                check_interval=params.ik_check_interval,
                avoid_radius=params.avoid_radius,
                initial=initial,
            )
            timing["annealing"] += time.perf_counter() - t
            return result

        n_closed = 0  # candidates closed by earlier runs: seeds of the retreat IK

        def close(result: AnnealResult, k: int) -> ScoredGrasps:
            nonlocal n_closed
            offset = n_closed
            retreats: dict[int, float] = {}

            def arm_joints(i: int, X_OG: np.ndarray, moved: float) -> np.ndarray | None:
                """IK of candidate i: the annealer's solution, re-solved from it after a retreat."""
                retreats[i] = moved
                if moved == 0.0:
                    return ik_solution(result.states[i])
                if not np.isfinite(moved):
                    return None
                ik = self.arm.ik(
                    X_BO @ X_OG,
                    ik_solution(result.states[i]),
                    restarts=params.ik_restarts,
                    rng=np.random.default_rng(params.seed + offset + i),
                )
                return ik.q if ik.success else None

            def presentable(i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
                """NO_IK when the arm cannot present the object with the closed palm pose
                X_OG (`presents`): the annealer's state's, re-solved from it after a retreat."""
                q = handoff_solution(result.states[i])
                if retreats.get(i, 0.0) != 0.0:
                    n_handoff["solves"] += 1
                    q = self.presents(
                        grasp.X_OG,
                        params,
                        grasp.q_arm if q is None else q,
                        np.random.default_rng((params.seed + offset + i, HANDOFF_IK_STREAM)),
                    )
                if q is not None:
                    return None
                n_handoff["rejected"] += 1
                return Rejection(RejectionCode.NO_IK, HANDOFF_IK_REASON)

            tips = [tip_check] if tip_check.active else []
            checks = [self._penetration_check, *tips, ik_check]
            checks += [presentable] if handoff_ik else []
            t = time.perf_counter()
            scored = close_and_score(
                self.closer,
                obj,
                result,
                space,
                k,
                params.gws,
                table_O=table_O,
                arm=None if self.arm is None else arm_joints,
                arm_joint_names=[] if self.arm is None else list(self.arm.joint_names),
                checks=checks,
                held=held,
                trial=trial,
            )
            n_closed += scored.n_closed
            timing["closing_and_gws"] += time.perf_counter() - t
            return scored

        first: list[AnnealResult] = []

        def search_checked(run_params: HanderParams) -> AnnealResult:
            result = search(run_params)
            if not first:
                first.append(result)
                if result.states.shape[0] == 0:
                    where = " and at the handoff pose" if handoff_ik else ""
                    raise PlanningError(
                        f"no collision-free grasp of {obj.name} with an IK solution at the "
                        f"pick{where} found in {params.n_iterations} iterations (object or "
                        "handoff pose out of reach, or blocked?)"
                    )
            return result

        outcome = search_until_k(params, search_checked, close, space.periodic)
        scored = outcome.scored
        accepted = sorted(scored.accepted, key=lambda g: g.quality, reverse=True)
        timing["physics_trial"] = tally.get("physics_trial", 0.0)
        timing["total"] = time.perf_counter() - t_start
        return HandoffPlan(
            object_name=obj.name,
            grasps=[
                RankedGrasp(rank=i + 1, hander=g, q_h=g.quality) for i, g in enumerate(accepted)
            ],
            pairs_evaluated=False,
            timing=timing,
            gws={
                "mu": params.gws_mu,
                "cone_edges": params.gws_cone_edges,
                "torque_scale": obj.characteristic_length,
            },
            rejected=scored.rejected,
            stats={
                "iterations": int(outcome.n_evaluations),
                "ik_checks": int(outcome.n_checks),
                "avoid_list": int(outcome.n_avoid),
                "best_cost": float(first[0].costs[0]),
                "annealing_runs": len(outcome.runs),
                "handoff_ik": int(handoff_ik),
                "handoff_ik_solves": n_handoff["solves"],
                "handoff_ik_rejected": n_handoff["rejected"],
                "physics_trials": int(tally.get("physics_trials", 0)),
                "physics_dropped": int(tally.get("physics_dropped", 0)),
                "tip_grip_rejected": tip_check.rejected,
            },
            shortfall=outcome.shortfall,
        )

    def _physics_trial(self, obj: GraspObject, X_BO: np.ndarray, params: HanderParams, tally: dict):
        """The `close_and_score` trial of `params.physics_trial` (None when off): the hand
        alone closes on the object resting on the table top at X_WO = X_WB X_BO
        (`sim.grasp_trial`; each trial builds and frees its own simulator)."""
        if not params.physics_trial:
            return None
        from handoff_core.sim.grasp_trial import trial_check

        X_WO = self.X_WB @ X_BO
        return trial_check(self.gripper, obj, params.object_density, X_WO, "table", tally)

    def _penetration_check(self, _i: int, _grasp: GraspResult, depth: float) -> Rejection | None:
        """PENETRATES_OBJECT when the closed gripper is deeper in the object than tolerated."""
        if depth <= self.closer.params.tolerance:
            return None
        text = f"gripper penetrates the object by {1e3 * depth:.1f} mm"
        return Rejection(RejectionCode.PENETRATES_OBJECT, text)
