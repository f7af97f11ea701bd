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

Both have two backends computing the same costs: `"compiled"` (default), the numba
kernels of `kernels` (one pass per batch; a mesh's closest points from its voxel
field `objects.MeshSdf`), and `"numpy"`, the batched numpy reference (exact mesh
queries). tests/core/test_kernels.py checks that they agree.

Frames: O object, G palm. Lengths in metres, angles in radians, costs dimensionless.
"""

from __future__ import annotations

import numpy as np

from handoff_core import annealing_kernels, kernels, pair_kernels
from handoff_core.errors import PlanningError
from handoff_core.grasp_state import N_POSE, GraspStateSpace
from handoff_core.gripper import GripperModel
from handoff_core.heuristics import HeuristicWeights, hander_cost, receiver_cost
from handoff_core.objects import ClosestPoints, GraspObject
from handoff_core.obstacles import HanderObstacle
from handoff_core.params import BACKENDS
from handoff_core.place_clearance import placeable
from handoff_core.transforms import rotate_vectors, transform_points


class HanderCostModel:
    """The batched cost C_h (eq 3.1) of annealing states, and their collision test.

    `vertex_k` nearest vertices enter c_v (eq 3.4), at most the object's vertex count;
    `table_O` is the table top (n_O, h) in O (points with n_O . p < h are inside it)
    or None; `collision_margin` [m] how deep a sample may sink into the object;
    `backend` one of `BACKENDS`.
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
        backend: str = "compiled",
    ) -> None:
        if backend not in BACKENDS:
            raise PlanningError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.backend = backend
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
        if backend == "compiled":
            self._setup_kernels()

    def _setup_kernels(self) -> None:
        """The constant arrays of the compiled kernels, contiguous and of fixed dtypes."""
        g, k, sp = self.gripper, self.gripper._k, self.space
        f8 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        i8 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        self._pose_args = (
            f8(sp.half_extents), sp.characteristic_length, sp.delta_min, sp.delta_max,
            sp.lateral_scale, f8(g.q_open), f8(g.eigengrasps).reshape(-1, len(g.q_open)),
            f8(g.joint_lower), f8(g.joint_upper), i8(k.contact_cols),
            *(f8(a) if a.dtype.kind == "f" else i8(a) for a in kernels.sparse_columns(k.W_contact)),
        )  # fmt: skip
        self._surface_args = (  # kernels.collisions: link poses, then samples by link
            i8(k.mono_cols),
            *(f8(a) if a.dtype.kind == "f" else i8(a) for a in kernels.sparse_columns(k.W_pose)),
            i8(k.surface_starts), f8(k.surface_p_L), f8(k.surface_p_LB), f8(k.surface_radius),
        )  # fmt: skip
        ks = self.obj.kernel_shape
        self._shape_args = (int(ks.kind), f8(ks.prm), f8(ks.table))
        w = self.weights
        self._weights = f8([w.k_d, w.k_a, w.k_c, w.k_o])
        self._pairs = i8(self.gripper.opposition_pairs).reshape(-1, 2)
        self._vertices = f8(self.obj.vertices)
        grid = self.obj.vertex_grid(self.vertex_k) if self.weights.k_c > 0 else None
        if grid is None:
            self._vertex_grid = kernels.NO_VERTEX_GRID
        else:
            self._vertex_grid = (f8(grid.prm), i8(grid.indptr), grid.rows, grid.dist)
        if self.table_O is None:
            self._table_args = (False, np.zeros(3), 0.0)
        else:
            self._table_args = (True, f8(self.table_O[0]), float(self.table_O[1]))
        half = self._half + max(-self.margin, 0.0)
        self._inside_args = (self._radius, f8(self._center), f8(half), float(self.margin))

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
                rows = s if s.flags.c_contiguous and s.flags.writeable else np.array(s, order="C")
                idx = annealing_kernels.find_rows(rows, s_last)
                if idx.size:
                    return last[1][idx], last[2][idx], last[3][idx]
        return self._new_grasps(s)

    def _new_grasps(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.backend == "compiled":
            X_OG, a, q, _ = self._compiled_grasps(s)
            return X_OG, a, q
        X_OG, a = self.space.to_grasps(s)
        q = self.gripper.joint_positions(a)
        if s.ndim == 2:
            self._last = (s.copy(), X_OG, a, q)
        return X_OG, a, q

    def _compiled_grasps(self, s: np.ndarray):
        """X_OG, a, q and the contacts (p_OC, n_OC) of states `s (B, D)` by `kernels`."""
        s = np.ascontiguousarray(self.space._check(s), dtype=np.float64)
        X_OG, q, p_OC, n_OC = kernels.grasp_contacts(s, *self._pose_args)
        a = 0.5 * (s[:, N_POSE:] + 1.0)
        self._last = (s.copy(), X_OG, a, q)
        return X_OG, a, q, (p_OC, n_OC)

    def fused_args(self) -> tuple | None:
        """(pose, cost, collision, pair = None) arguments of the compiled annealing loop
        (`annealing_block.batch_steps`) for this exact model with the compiled backend;
        None for the numpy backend and for other subclasses (their cost or test differ)."""
        if type(self) is not HanderCostModel or self.backend != "compiled":
            return None
        collision = (*self._surface_args, *self._table_args, *self._shape_args,
                     *self._inside_args)  # fmt: skip
        return self._pose_args, self._cost_args(), collision, None

    def _cost_args(self) -> tuple:
        """The arguments of `kernels.hander_costs` after the contacts (eq 3.1's C_h)."""
        return (*self._shape_args, self._vertices, self.vertex_k, self._pairs,
                self._weights, *self._vertex_grid)  # fmt: skip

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
            inside = self.obj.reference_closest_points(flat[rows]).distances < -self.margin
            bad[ok[rows[inside] // ns]] = True

    def collides(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`(B,)` bool: a surface sample is inside the object or below the table top."""
        if self.backend == "compiled":
            X_OG, q = np.ascontiguousarray(X_OG), np.ascontiguousarray(q)
            return kernels.collisions(
                X_OG, q, *self._surface_args, *self._table_args, *self._shape_args,
                *self._inside_args,
            )  # fmt: skip
        p_O = transform_points(X_OG, self.gripper.surface_points(q))  # (B, ns, 3)
        bad = np.zeros(p_O.shape[0], dtype=bool)
        if self.table_O is not None:
            n_O, h = self.table_O
            bad |= np.min(p_O @ n_O, axis=1) < h
        self.mark_inside_object(p_O, bad)
        return bad

    def own_cost(
        self, X_OG: np.ndarray, q: np.ndarray, contacts: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Eq 3.1 C_h `(B,)` of grasps X_OG `(B, 4, 4)`, q `(B, nj)`, and their contacts p_OC.

        `contacts` (p_OC, n_OC) `(B, nc, 3)`: the grasps' contacts if already known.
        """
        p_OC, n_OC = self.contacts_in_object(X_OG, q) if contacts is None else contacts
        if self.backend == "compiled":
            p_OC, n_OC = np.ascontiguousarray(p_OC), np.ascontiguousarray(n_OC)
            c_h, _ = kernels.hander_costs(p_OC, n_OC, *self._cost_args())
            return c_h, p_OC
        closest: ClosestPoints = self.obj.reference_closest_points(p_OC)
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

    def heuristic_cost(
        self, X_OG: np.ndarray, q: np.ndarray, contacts: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """Eq 3.1 C_h `(B,)` of pre-grasps X_OG `(B, 4, 4)`, q `(B, nj)`, collisions ignored."""
        return self.own_cost(X_OG, q, contacts)[0]

    def feasible(self, s: np.ndarray) -> np.ndarray:
        """`(B,)` bool: the gripper at states `s (B, D)` is collision-free."""
        X_OG, _, q = self.grasps(s)
        return ~self.collides(X_OG, q)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """The heuristic cost of states `s (B, D)`; collisions are left to `feasible`."""
        s = np.asarray(s, dtype=float)
        if self.backend == "compiled":
            X_OG, _, q, contacts = self._compiled_grasps(s)
            return self.heuristic_cost(X_OG, q, contacts)
        X_OG, _, q = self._new_grasps(s)
        return self.heuristic_cost(X_OG, q)

    def cost_or_inf(self, s: np.ndarray) -> np.ndarray:
        """The cost of states `s (B, D)`, +inf where not `feasible`; `(B,)`."""
        return np.where(self.feasible(s), self(s), np.inf)


class ReceiverCostModel(HanderCostModel):
    """The batched cost C_r (eq 3.6) of receiver annealing states, and their collision test.

    States map to receiver grasps through `space`; `feasible` rejects states
    where a receiver surface sample is inside the object, or a sample of one
    gripper is within `clearance` [m] of the other (receiver samples vs the
    hander's primitives and the hander's samples vs the receiver's primitives);
    with `avoid_hander` False only the object counts (the pair terms of C_r remain,
    weighted by k_dg, k_ag); with `place_planes` (`place_clearance.place_planes`) a
    state whose samples are below every one of them (a finger under the object where
    it is set down) is infeasible too. `target_angle` is G of eq 3.8 [rad]; `weights` and
    `vertex_k` as for C_h.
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
        backend: str = "compiled",
        avoid_hander: bool = True,
        place_planes: np.ndarray | None = None,
    ) -> None:
        super().__init__(obj, gripper, space, weights, vertex_k, backend=backend)
        self.hander, self.target_angle = hander, float(target_angle)
        self.clearance = float(clearance)
        self.avoid_hander = bool(avoid_hander)
        self.place_planes = place_planes
        if backend == "compiled":
            self._setup_pair_kernels()

    def _setup_pair_kernels(self) -> None:
        """The constant arrays of `pair_kernels.receiver_collisions` (module docstring)."""
        f8 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        i8 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        h, prim = self.hander, self.gripper.primitives

        def is_cyl(primitives) -> np.ndarray:
            mask = np.zeros(len(primitives.shape_link), dtype=np.bool_)
            mask[primitives.cyl_idx] = True
            return mask

        planes = np.zeros((0, 4)) if self.place_planes is None else self.place_planes
        self._pair_collision_args = (
            *self._surface_args, *self._shape_args, *self._inside_args,
            f8(planes).reshape(-1, 4), self.avoid_hander, self.clearance,
            f8(h.center_O), float(h.radius), f8(h.X_OS[0]), f8(h.gripper.primitives.half),
            is_cyl(h.gripper.primitives), f8(h.samples_O).reshape(-1, 3),
            i8(prim.shape_link), f8(prim.X_LS), f8(prim.half), is_cyl(prim),
        )  # fmt: skip
        w = self.weights
        self._pair_cost_args = (
            f8(h.p_OC),
            f8(h.g_O),
            self.target_angle,
            float(w.k_dg),
            float(w.k_ag),
        )

    def fused_args(self) -> tuple | None:
        """(pose, cost, collision, pair) arguments of the compiled annealing loop
        (`annealing_block.batch_steps`) for this exact model with the compiled backend:
        eq 3.6's pair terms and `pair_kernels.receiver_collisions`; None otherwise."""
        if type(self) is not ReceiverCostModel or self.backend != "compiled":
            return None
        return self._pose_args, self._cost_args(), self._pair_collision_args, self._pair_cost_args

    def collides(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`(B,)` bool: receiver inside the object, or the grippers within `clearance`.

        The tests run cheapest first, each only on the configurations that
        passed the previous ones (compiled: `pair_kernels.receiver_collisions`).
        """
        if self.backend == "compiled":
            X_OG, q = np.ascontiguousarray(X_OG), np.ascontiguousarray(q)
            return pair_kernels.receiver_collisions(X_OG, q, *self._pair_collision_args)
        p_O = transform_points(X_OG, self.gripper.surface_points(q))  # (B, ns, 3)
        bad = np.zeros(p_O.shape[0], dtype=bool)
        self.mark_inside_object(p_O, bad)
        if self.place_planes is not None:
            ok = np.flatnonzero(~bad)
            if ok.size:
                bad[ok] = ~placeable(p_O[ok], self.place_planes)
        if not self.avoid_hander:  # the object alone (`ReceiverParams.avoid_hander`)
            return bad
        ns = p_O.shape[1]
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

    def heuristic_cost(
        self, X_OG: np.ndarray, q: np.ndarray, contacts: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """Eq 3.6 C_r `(B,)` of pre-grasps X_OG `(B, 4, 4)`, q `(B, nj)`, collisions ignored."""
        c_h, p_OC = self.own_cost(X_OG, q, contacts)
        hander = self.hander
        if self.backend == "compiled":
            w = self.weights
            return kernels.receiver_costs(
                c_h, np.ascontiguousarray(hander.p_OC, dtype=np.float64),
                np.ascontiguousarray(p_OC), np.ascontiguousarray(hander.g_O, dtype=np.float64),
                np.ascontiguousarray(X_OG), self.target_angle, float(w.k_dg), float(w.k_ag),
            )  # fmt: skip
        g_O = X_OG[:, :3, 2]
        return receiver_cost(
            c_h, hander.p_OC, p_OC, hander.g_O, g_O, self.target_angle, self.weights
        )
