"""Algorithm 1 steps 4-5: receiving grasps for one hander grasp.

For one hander grasp (its palm pose X_OGh and closed finger joints, §3.3):

1. VFSR annealing (eqs 3.11-3.13) of the receiving gripper over the same
   approach-space states as the hander (`GraspStateSpace`) minimizes
   C_r = C_h + k_dg c_dg + k_ag c_ag (eqs 3.6-3.8, `cost_models.ReceiverCostModel`).
   The hander gripper, closed on the object, is an obstacle (`obstacles`): a state
   is infeasible when a surface sample of the receiver is inside the object, or
   when a sample of either gripper lies within `clearance` of the other gripper's
   primitives. There is no table (the object is held in the air) and no IK check
   (§3.2.2: IK only for the hander). A search that finds no feasible state gives
   an evaluation without pairs, code NO_CANDIDATE.
2. The best distinct pre-grasps, in cost order, have their fingers closed
   (§3.2.3) against the object and the hander gripper together (contacts are
   taken on the object only), are scored by the GWS and checked with dense samples
   against the hander gripper (COLLISION_WITH_HANDER), then for force closure
   (NO_FORCE_CLOSURE), until K_r are accepted (`grasp_search.close_and_score`).
3. Each accepted receiving grasp gets the convex-hull test of §3.3.2 and its
   pair quality q_r,i (`quality.receiver_pair_quality`); pairs are ranked by
   it and Q_r is the mean of the top K_r (eq 3.9, `ranking`).

Frames: O object, G a palm frame (Gh hander, Gr receiver), L a link, S a
collision primitive. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import time

import numpy as np

from handoff_core.closing import ClosingParams, dense_link_samples
from handoff_core.cost_models import ReceiverCostModel
from handoff_core.errors import PlanningError
from handoff_core.grasp_search import Rejection, ScoredGrasps, close_and_score, search_pre_grasps
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.hull import hulls_intersect
from handoff_core.objects import GraspObject
from handoff_core.obstacles import HanderObstacle, ObjectWithObstacle, ReceiverCloser
from handoff_core.params import ReceiverParams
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
from handoff_core.transforms import transform_points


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


class ReceiverPlanner:
    """Receiving grasps for one gripper; build once, call `evaluate` per hander grasp."""

    def __init__(self, gripper: GripperModel, closing: ClosingParams | None = None) -> None:
        self.gripper = gripper
        self.closer = ReceiverCloser(gripper, closing)
        self._dense_cache: dict[float, list[np.ndarray]] = {}

    @classmethod
    def from_scene(cls, scene: Scene, arm_name: str = "receiver") -> ReceiverPlanner:
        """The planner for the gripper of a scene arm (no arm model: no IK for the receiver)."""
        return cls(load_gripper(scene.arm(arm_name).gripper))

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

    def evaluate(
        self,
        obj: GraspObject,
        hander_grasp: GraspResult,
        hander_gripper: GripperModel,
        params: ReceiverParams,
        progress: ProgressFn | None = None,
    ) -> ReceiverEvaluation:
        """Algorithm 1 steps 4-5 for one hander grasp: K_r receiving grasps, ranked, and Q_r.

        `hander_grasp` gives the hander's palm pose X_OG and closed finger
        joints q_fingers on `obj`, for `hander_gripper`. Raises PlanningError
        for bad parameters or a malformed hander grasp; a hander grasp that
        leaves no feasible receiving grasp gives an evaluation without pairs,
        Q_r = -H_q, code NO_CANDIDATE and the `reason`, so it ranks last instead
        of failing a plan.
        """
        params.validate()
        X_OGh, q_hander = check_hander_grasp(hander_grasp, hander_gripper)
        timing: dict[str, float] = {}
        t_start = time.perf_counter()
        hander = HanderObstacle(hander_gripper, X_OGh, q_hander)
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
        )
        result = search_pre_grasps(cost, params, progress, "receiver annealing")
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
                ),
            )
        t_close = time.perf_counter()
        scored = self.close_and_score(obj, hander, space, result, params)
        timing["closing_and_gws"] = time.perf_counter() - t_close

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
            },
        )

    def _pair(
        self, grasp: GraspResult, hander: HanderObstacle, params: ReceiverParams
    ) -> ReceiverPair:
        """§3.3.2 for an accepted receiving grasp: hull test, C_f and q_r,i."""
        intersects = hulls_intersect(
            (self.gripper, grasp.X_OG, grasp.q_fingers), (hander.gripper, hander.X_OG, hander.q)
        )
        return ReceiverPair(
            receiver=grasp,
            hull_intersects=intersects,
            final_cost=grasp.cost + (params.hull_cost_penalty if intersects else 0.0),
            pair_quality=receiver_pair_quality(grasp.quality, intersects, params.hull_penalty),
        )

    def close_and_score(
        self,
        obj: GraspObject,
        hander: HanderObstacle,
        space: GraspStateSpace,
        pre_grasps,
        params: ReceiverParams,
    ) -> ScoredGrasps:
        """Close, score and check pre-grasps (states of `space`, costs) until K_r are accepted.

        Like the hander's, a pre-grasp that sinks into the object between the
        annealer's coarse samples is first backed out along its approach axis
        (object only); the dense check against the hander gripper comes after
        closing, so it covers the retreat too.
        """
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

        return close_and_score(
            self.closer,
            obj,
            pre_grasps,
            space,
            params.k,
            params.gws,
            body=ObjectWithObstacle(obj, hander),
            checks=[clear_of_hander],
        )
