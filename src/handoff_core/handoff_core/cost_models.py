"""The annealers' cost functions: C_h (eq 3.1) and C_r (eq 3.6) of batches of states.

A cost model maps annealing states `s (B, D)` to grasps through a `GraspStateSpace`
(palm pose X_OG, eigengrasp amplitudes, finger joints q), evaluates the heuristic
cost of every state in one batch (`__call__`) and, separately, which states are
collision-free (`feasible`): the annealer applies the expensive collision test
lazily, to accepted proposals only (`annealing.anneal`).

- `HanderCostModel`: C_h; a state is infeasible when a surface sample of the gripper
  is inside the object or below the support table's top.
- `ReceiverCostModel`: C_r = C_h + k_dg c_dg + k_ag c_ag with the pair terms taken
  from the hander grasp (`obstacles.HanderObstacle`); infeasible when a receiver
  sample is inside the object or a sample of either gripper lies within `clearance`
  of the other gripper's primitives. No table: the object is held in the air.

Frames: O object, G palm. Lengths in metres, angles in radians, costs dimensionless.
"""

from __future__ import annotations

import numpy as np

from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import GripperModel
from handoff_core.heuristics import HeuristicWeights, hander_cost, receiver_cost
from handoff_core.objects import ClosestPoints, GraspObject
from handoff_core.obstacles import HanderObstacle
from handoff_core.transforms import rotate_vectors, transform_points


class HanderCostModel:
    """The batched cost C_h (eq 3.1) of annealing states, and their collision test.

    `vertex_k` nearest vertices enter c_v (eq 3.4), at most the object's vertex count;
    `table_O` is the table top (n_O, h) in O (points with n_O . p < h are inside it)
    or None; `collision_margin` [m] how deep a sample may sink into the object.
    """

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperModel,
        space: GraspStateSpace,
        weights: HeuristicWeights,
        vertex_k: int,
        table_O: tuple[np.ndarray, float] | None = None,
        collision_margin: float = 0.0,
    ) -> None:
        self.obj, self.gripper, self.space = obj, gripper, space
        self.weights, self.table_O = weights, table_O
        self.vertex_k = min(vertex_k, len(obj.vertices))
        self.margin = collision_margin
        self._radius = obj.characteristic_length + 1e-3
        self._center = np.asarray(getattr(obj, "aabb_center", np.zeros(3)), dtype=float)
        self._half = np.asarray(obj.half_extents, dtype=float) + 1e-6
        # The last batch mapped by `_new_grasps`: `feasible` is called on rows of the batch
        # the cost was just evaluated on, so their grasps are looked up, not recomputed.
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def grasps(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States `(B, D)` -> (X_OG `(B, 4, 4)`, amplitudes `(B, ne)`, q `(B, nj)`).

        Rows equal to rows of the previous call's states reuse that call's grasps.
        """
        s = np.asarray(s, dtype=float)
        last = self._last
        if last is not None and s.ndim == 2 and s.shape[1] == last[0].shape[1]:
            s_last = last[0]
            m = s.shape[0]
            if 0 < m <= s_last.shape[0]:
                # candidate rows by the first coordinate, then every row compared exactly
                eq = s[:, 0, None] == s_last[:, 0]
                idx = eq.argmax(axis=1)
                if eq[np.arange(m), idx].all() and np.array_equal(s_last[idx], s):
                    return last[1][idx], last[2][idx], last[3][idx]
        return self._new_grasps(s)

    def _new_grasps(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        X_OG, a = self.space.to_grasps(s)
        q = self.gripper.joint_positions(a)
        if s.ndim == 2:
            self._last = (s.copy(), X_OG, a, q)
        return X_OG, a, q

    def contacts_in_object(self, X_OG: np.ndarray, q: np.ndarray):
        """Virtual contacts `p_OC`, `n_OC` `(B, nc, 3)` in O."""
        p_GC, n_GC = self.gripper.virtual_contacts(q)
        return transform_points(X_OG, p_GC), rotate_vectors(X_OG, n_GC)

    def mark_inside_object(self, p_O: np.ndarray, bad: np.ndarray) -> None:
        """Set `bad[b]` where a sample of `p_O (B, ns, 3)` is inside the object (not yet bad).

        Only points within the bounding sphere and the bounding box (grown by a
        negative margin) of configurations not yet rejected can be inside the object.
        """
        B, ns = p_O.shape[:2]
        ok = np.flatnonzero(~bad)
        if ok.size == 0:
            return
        flat = (p_O if ok.size == B else p_O[ok]).reshape(-1, 3)
        rows = np.flatnonzero(np.einsum("ij,ij->i", flat, flat) < self._radius**2)
        if rows.size:
            d = flat[rows] - self._center
            np.abs(d, out=d)
            half = self._half + max(-self.margin, 0.0)
            rows = rows[(d[:, 0] < half[0]) & (d[:, 1] < half[1]) & (d[:, 2] < half[2])]
        if rows.size:
            inside = self.obj.closest_points(flat[rows]).distances < -self.margin
            bad[ok[rows[inside] // ns]] = True

    def collides(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`(B,)` bool: a surface sample is inside the object or below the table top."""
        p_O = transform_points(X_OG, self.gripper.surface_points(q))  # (B, ns, 3)
        bad = np.zeros(p_O.shape[0], dtype=bool)
        if self.table_O is not None:
            n_O, h = self.table_O
            bad |= np.min(p_O @ n_O, axis=1) < h
        self.mark_inside_object(p_O, bad)
        return bad

    def own_cost(self, X_OG: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq 3.1 C_h `(B,)` of grasps X_OG `(B, 4, 4)`, q `(B, nj)`, and their contacts p_OC."""
        p_OC, n_OC = self.contacts_in_object(X_OG, q)
        closest: ClosestPoints = self.obj.closest_points(p_OC)
        d_sorted = (
            self.obj.nearest_vertex_distances(p_OC, self.vertex_k) if self.weights.k_c > 0 else None
        )
        c_h = hander_cost(
            np.abs(closest.distances),
            n_OC,
            closest.normals,
            d_sorted,
            self.gripper.opposition_pairs,
            self.weights,
        )
        return c_h, p_OC

    def heuristic_cost(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Eq 3.1 C_h `(B,)` of pre-grasps X_OG `(B, 4, 4)`, q `(B, nj)`, collisions ignored."""
        return self.own_cost(X_OG, q)[0]

    def feasible(self, s: np.ndarray) -> np.ndarray:
        """`(B,)` bool: the gripper at states `s (B, D)` is collision-free."""
        X_OG, _, q = self.grasps(s)
        return ~self.collides(X_OG, q)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """The heuristic cost of states `s (B, D)`; collisions are left to `feasible`."""
        X_OG, _, q = self._new_grasps(np.asarray(s, dtype=float))
        return self.heuristic_cost(X_OG, q)

    def cost_or_inf(self, s: np.ndarray) -> np.ndarray:
        """The cost of states `s (B, D)`, +inf where not `feasible`; `(B,)`."""
        return np.where(self.feasible(s), self(s), np.inf)


class ReceiverCostModel(HanderCostModel):
    """The batched cost C_r (eq 3.6) of receiver annealing states, and their collision test.

    States map to receiver grasps through `space`; `feasible` rejects states
    where a receiver surface sample is inside the object, or a sample of one
    gripper is within `clearance` [m] of the other (receiver samples vs the
    hander's primitives and the hander's samples vs the receiver's primitives).
    `target_angle` is G of eq 3.8 [rad]; `weights` and `vertex_k` as for C_h.
    """

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperModel,
        space: GraspStateSpace,
        hander: HanderObstacle,
        *,
        weights: HeuristicWeights,
        vertex_k: int,
        target_angle: float,
        clearance: float,
    ) -> None:
        super().__init__(obj, gripper, space, weights, vertex_k)
        self.hander, self.target_angle = hander, float(target_angle)
        self.clearance = float(clearance)
        self.n_feasible = 0  # feasible states evaluated so far

    def collides(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`(B,)` bool: receiver inside the object, or the grippers within `clearance`.

        The tests run cheapest first, each only on the configurations that
        passed the previous ones.
        """
        p_O = transform_points(X_OG, self.gripper.surface_points(q))  # (B, ns, 3)
        B, ns = p_O.shape[:2]
        bad = np.zeros(B, dtype=bool)
        self.mark_inside_object(p_O, bad)
        # receiver samples near the hander gripper
        ok = np.flatnonzero(~bad)
        if ok.size:
            near = self.hander.near_indices(p_O[ok].reshape(-1, 3), self.clearance)
            bad[ok[near // ns]] = True
        # hander samples near the receiver gripper
        ok = np.flatnonzero(~bad)
        if ok.size:
            X_OS = self.gripper.placed_shape_poses(X_OG[ok], q[ok])
            bad[ok] = self.gripper.primitives.any_near(X_OS, self.hander.samples_O, self.clearance)
        return bad

    def heuristic_cost(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Eq 3.6 C_r `(B,)` of pre-grasps X_OG `(B, 4, 4)`, q `(B, nj)`, collisions ignored."""
        c_h, p_OC = self.own_cost(X_OG, q)
        hander = self.hander
        g_O = X_OG[:, :3, 2]
        return receiver_cost(
            c_h, hander.p_OC, p_OC, hander.g_O, g_O, self.target_angle, self.weights
        )

    def feasible(self, s: np.ndarray) -> np.ndarray:
        """`(B,)` bool: the receiver at states `s (B, D)` is clear of the object and the hander."""
        ok = super().feasible(s)
        self.n_feasible += int(np.count_nonzero(ok))
        return ok
