"""Objects to grasp: the Table 5.1 primitives, mesh files, and batched closest-point queries.

The heuristics of §3.2.1 need, for every virtual contact, the nearest object surface
point, its outward normal (eqs 3.2, 3.3, 3.5) and the distances to the nearest mesh
vertices (eq 3.4). These are evaluated on ~10^3 points per annealing step, so the
queries are vectorised:

- the Table 5.1 primitives are answered analytically and exactly for their meshes
  (box; cylinder as the regular n-gon prism that its mesh is); the sphere is answered
  for the true sphere (its 642-vertex icosphere mesh lies within 0.17 mm of it; a
  coarse mesh keeps the vertex heuristic c_v, collision geometry and markers cheap);
- any other closed triangle mesh is answered exactly by a compiled scan of its faces
  that skips every face whose bounding ball is farther than the best so far
  (`_MeshField`, `kernels.mesh_distances`); signs come from angle-weighted
  pseudo-normals (Bærentzen and Aanæs 2005). The annealer asks a mesh's voxel field
  instead (`MeshSdf`, `GraspObject.fast_closest_points`), within a voxel of the exact
  answer at the cost of a primitive's query.

Any mesh is accepted that can be grasped (issue 11): one that is not watertight is
repaired first (`mesh_repair`: holes filled, else its convex hull or a voxel remesh) and
the repair is named in `GraspObject.repair`; one whose size suggests the wrong unit
(largest extent over `UNIT_WARN_EXTENTS[1]` or under `UNIT_WARN_EXTENTS[0]`) is kept as
given with a warning naming the mesh scale (`GraspObject.warnings`). Refused: an empty
mesh, one over the face limit, a degenerate one (no volume), and (`check_reach`) one
wider than every gripper's reach.

All lengths are metres, all points are expressed in the object frame O.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from handoff_core import kernels
from handoff_core.cli_defaults import KNOWN_OBJECT_IDS
from handoff_core.errors import ObjectError
from handoff_core.mesh_repair import Repair, check_solid, fix_normals, repair_mesh, volume

MESH_SUFFIXES = (".stl", ".obj", ".ply")
FACET_TOL = 1e-4
"""Largest distance between a cylinder's round side and its mesh [m]."""
BRUTE_FORCE_VERTICES = 16
"""Meshes with at most this many vertices skip the k-d tree in `nearest_vertex_distances`."""
VERTEX_GRID_CELLS = 32
"""Cells of `VertexGrid` along the longest side of its box."""
VERTEX_GRID_PAD = 0.05
"""How far [m] `VertexGrid` reaches beyond the bounding box on every side."""
SDF_CELLS = 48
"""Voxels of `MeshSdf` along the longest side of a mesh's bounding box."""
SDF_CELL_RANGE = (5e-4, 5e-3)
"""Smallest and largest voxel edge of `MeshSdf` [m]."""
SDF_PAD_CELLS = 4
"""Voxels of `MeshSdf` beyond the bounding box on every side."""
FIELD_SLACK = 1e-9
"""[m] added to the voxel field's error bound (`GraspObject.closest_points_near`)."""
UNIT_WARN_EXTENTS = (0.005, 2.0)
"""A mesh whose largest extent [m] lies outside this range is probably in another unit."""
DEFAULT_MAX_FACES = 200_000
"""Default face limit of a mesh object (`load_object`, `object_from_mesh`, `mesh_policy`)."""

# Table 5.1 in metres: boxes as extents along (x, y, z) = (length, width, height).
_BOXES = {
    "small_box": (0.099, 0.071, 0.057),
    "large_box": (0.225, 0.097, 0.050),
    "cube": (0.073, 0.073, 0.073),
}
_CYLINDERS = {"small_cylinder": (0.043, 0.065), "large_cylinder": (0.0225, 0.250)}  # (R, h)
_SPHERES = {"sphere": 0.038}
# Outside, the true sphere's and the mesh's closest points part by up to
# R * (angle between adjacent vertex normals) / 2: level 5 keeps that under 0.5 mm.
_SPHERE_SUBDIVISIONS = 3


@dataclass(frozen=True)
class ClosestPoints:
    """Nearest surface points of a batch of query points Q, all in O.

    points: `(..., 3)` p_OP, the closest point P on the surface [m].
    normals: `(..., 3)` outward unit normal at P: the gradient of the signed distance
        (q - p)/d away from the surface, the (pseudo-)normal of P's face, edge or vertex
        for points on it.
    distances: `(...,)` signed distance |PQ| [m], negative inside the object.
    """

    points: np.ndarray
    normals: np.ndarray
    distances: np.ndarray


@dataclass(frozen=True)
class KernelShape:
    """The arrays of an object's compiled closest-point query (`kernels.closest`).

    kind: `kernels.SHAPE_*`; prm `(m,)` its parameters; table `(r, c)` its table (the
    prism's edge normals, the voxel field's nodes; empty otherwise).
    """

    kind: int
    prm: np.ndarray
    table: np.ndarray


class GraspObject:
    """A closed, outward-oriented triangle mesh in its frame O with fast proximity queries.

    Build it with `load_object` or `object_from_mesh`. Attributes:
    name; mesh (`trimesh.Trimesh` in O); vertices `(V, 3)` [m]; characteristic_length,
    the largest vertex distance from O's origin [m] (the GWS torque scale);
    half_extents `(3,)` and aabb_center `(3,)` of the axis-aligned bounding box [m];
    repair, the `mesh_repair.Repair` that closed the given mesh (None: it was closed);
    warnings, texts for people (a suspicious size).
    """

    def __init__(
        self,
        name: str,
        mesh: trimesh.Trimesh,
        _shape: _Shape | None = None,
        *,
        repair: Repair | None = None,
        warnings: tuple[str, ...] = (),
    ):
        self.name = name
        self.mesh = mesh
        self.repair = repair
        self.warnings = tuple(warnings)
        self.vertices = np.asarray(mesh.vertices, dtype=float)
        lo, hi = mesh.bounds
        self.half_extents = 0.5 * (hi - lo)
        self.aabb_center = 0.5 * (hi + lo)
        self.characteristic_length = float(np.linalg.norm(self.vertices, axis=1).max())
        self._shape = _shape if _shape is not None else _MeshField(mesh)
        self._vertex_tree = cKDTree(self.vertices)
        self._kernel_shape: KernelShape | None = None
        self._vertex_grids: dict[int, VertexGrid] = {}
        self._min_width: float | None = None
        self._near_args: tuple | None = None

    @property
    def notes(self) -> list[str]:
        """The repair and the warnings as sentences for a response message (may be empty)."""
        repaired = [f"mesh repaired: {self.repair}"] if self.repair is not None else []
        return repaired + [f"warning: {w}; planned as given" for w in self.warnings]

    def notes_dict(self) -> dict:
        """The repair and warnings for JSON: {"repair": {"method", "detail"} | None,
        "warnings": [...]}."""
        repair = None
        if self.repair is not None:
            repair = {"method": self.repair.method, "detail": self.repair.detail}
        return {"repair": repair, "warnings": list(self.warnings)}

    @property
    def min_width(self) -> float:
        """The object's smallest width [m]: the least extent of its vertices along the
        normals of their convex hull's facets (exact for boxes and prisms, an upper bound
        within a few percent for other shapes)."""
        if self._min_width is None:
            hull = trimesh.convex.convex_hull(self.vertices)
            n = np.asarray(hull.face_normals, dtype=float)
            along = self.vertices @ n.T
            self._min_width = float((along.max(axis=0) - along.min(axis=0)).min())
        return self._min_width

    def vertex_grid(self, k: int) -> VertexGrid | None:
        """The `VertexGrid` for c_v with k nearest vertices (None for meshes of at most
        `BRUTE_FORCE_VERTICES` vertices, which the kernel scans whole); built on first use."""
        if len(self.vertices) <= BRUTE_FORCE_VERTICES:
            return None
        if k not in self._vertex_grids:
            lo, hi = self.mesh.bounds
            self._vertex_grids[k] = VertexGrid(self.vertices, lo, hi, k)
        return self._vertex_grids[k]

    @property
    def kernel_shape(self) -> KernelShape:
        """The compiled query's arrays: exact for the primitives, a `MeshSdf` for meshes.

        Built on first use (a mesh's voxel field takes a fraction of a second).
        """
        if self._kernel_shape is None:
            self._kernel_shape = self._shape.kernel_shape()
        return self._kernel_shape

    def near_query_args(self) -> tuple:
        """The object's arguments of `closing_kernels.blocked_links`, which answer the sign
        of `closest_points_near(p, 0)`: (kind, prm, table, the mesh's face tables, the
        voxel field's error bound [m], the mesh's bounding box lo, hi); a primitive's
        last four are unused placeholders of the same types. Built on first use."""
        if self._near_args is None:
            ks = self.kernel_shape
            f8 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
            if isinstance(self._shape, _MeshField):
                lo, hi = self.mesh.bounds
                tail = (self._shape.tables(), math.sqrt(3.0) * ks.prm[3] + FIELD_SLACK, lo, hi)
            else:
                tail = (_NO_MESH_TABLES, 0.0, np.zeros(3), np.zeros(3))
            mesh, bound, lo, hi = tail
            self._near_args = (
                int(ks.kind), f8(ks.prm), f8(ks.table), tuple(f8(t) for t in mesh),
                float(bound), f8(lo), f8(hi),
            )  # fmt: skip
        return self._near_args

    def fast_closest_points(self, p_OQ: np.ndarray) -> ClosestPoints:
        """`closest_points` by the compiled query of `kernel_shape`: the same for the
        primitives; for a mesh, its voxel field's (within about a voxel of the exact
        answer). For the annealer; closing and the GWS use the exact `closest_points`.
        """
        q = _as_points(p_OQ, "p_OQ")
        batch = q.shape[:-1]
        ks = self.kernel_shape
        p, n, d = kernels.closest_points(ks.kind, ks.prm, ks.table, q.reshape(-1, 3).copy())
        return ClosestPoints(p.reshape(*batch, 3), n.reshape(*batch, 3), d.reshape(batch))

    def __repr__(self) -> str:
        n_v, n_f = len(self.vertices), len(self.mesh.faces)
        return f"GraspObject({self.name!r}, {n_v} vertices, {n_f} faces)"

    def closest_points(self, p_OQ: np.ndarray) -> ClosestPoints:
        """Closest surface points, outward normals and signed distances of `p_OQ (..., 3)` [m].

        Gives d_i of eq 3.2 and n̂_s of eqs 3.3 and 3.5. A primitive is answered by its
        compiled query (`kernels.closest_points`, the same arithmetic as the numpy one
        in `reference_closest_points`, bit for bit: tests/core/test_kernels.py), a mesh
        by its exact face scan.
        """
        return self._closest(p_OQ, compiled=isinstance(self._shape, _PRIMITIVE_SHAPES))

    def closest_points_near(self, p_OQ: np.ndarray, within: float) -> ClosestPoints:
        """`closest_points`, exact wherever the signed distance is at most `within` [m].

        Elsewhere the distance is a lower bound of the exact one above `within`, and the
        point and normal approximate: what a caller needs that only asks whether points
        touch or enter the object (the closing). A primitive is answered exactly
        everywhere; a mesh asks its voxel field first (`fast_closest_points`), and the
        exact face scan only for the points the field cannot place beyond `within`:
        the signed distance is 1-Lipschitz, so the trilinear field is within a voxel
        diagonal of it inside the grid, and a point outside the mesh's bounding box is at
        least its distance to that box away.
        """
        if isinstance(self._shape, _PRIMITIVE_SHAPES):
            return self.closest_points(p_OQ)
        return self._batched(p_OQ, lambda flat: self._mesh_near(flat, within))

    def _mesh_near(self, flat: np.ndarray, within: float) -> tuple[np.ndarray, ...]:
        """`closest_points_near` of a mesh for points `flat (M, 3)`: (points, normals, d)."""
        ks = self.kernel_shape
        p, n, d = kernels.closest_points(ks.kind, ks.prm, ks.table, flat)
        cell, origin = ks.prm[3], ks.prm[:3]
        top = origin + cell * (ks.prm[4:7] - 1)
        in_grid = np.all((flat >= origin) & (flat <= top), axis=1)
        lower = np.where(in_grid, d - math.sqrt(3.0) * cell - FIELD_SLACK, -np.inf)
        lo, hi = self.mesh.bounds
        box = np.linalg.norm(np.maximum(np.maximum(lo - flat, flat - hi), 0.0), axis=1)
        lower = np.where(box > 0.0, np.maximum(lower, box), lower)
        near = np.flatnonzero(lower <= within)
        d = np.maximum(lower, within + FIELD_SLACK)  # far: a lower bound above `within`
        if near.size:
            p[near], n[near], d[near] = self._shape.query(flat[near])
        return p, n, d

    def reference_closest_points(self, p_OQ: np.ndarray) -> ClosestPoints:
        """`closest_points` by the numpy implementation of every shape (the reference)."""
        return self._closest(p_OQ, compiled=False)

    def _closest(self, p_OQ: np.ndarray, compiled: bool) -> ClosestPoints:
        if not compiled:
            return self._batched(p_OQ, self._shape.query)
        ks = self.kernel_shape
        return self._batched(
            p_OQ, lambda flat: kernels.closest_points(ks.kind, ks.prm, ks.table, flat)
        )

    @staticmethod
    def _batched(p_OQ: np.ndarray, answer) -> ClosestPoints:
        """`answer(flat (M, 3))` -> (points, normals, distances) of `p_OQ (..., 3)` as
        points of one C-contiguous array, reshaped back to the batch (empty: zeros)."""
        q = _as_points(p_OQ, "p_OQ")
        batch = q.shape[:-1]
        flat = np.ascontiguousarray(q.reshape(-1, 3))
        if flat.shape[0] == 0:
            return ClosestPoints(np.zeros((*batch, 3)), np.zeros((*batch, 3)), np.zeros(batch))
        p, n, d = answer(flat)
        return ClosestPoints(p.reshape(*batch, 3), n.reshape(*batch, 3), d.reshape(batch))

    def nearest_vertex_distances(self, p_OQ: np.ndarray, k: int) -> np.ndarray:
        """Distances [m] from `p_OQ (..., 3)` to the k nearest mesh vertices, `(..., k)` ascending.

        These are the sorted d_ij of eq 3.4, truncated to the k nearest vertices. Meshes
        of at most `BRUTE_FORCE_VERTICES` vertices (the boxes) are answered by brute force,
        the squared distances summed per axis as the k-d tree sums them, so both paths
        give the same bits.
        """
        q = _as_points(p_OQ, "p_OQ")
        V = self.vertices
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= len(V):
            raise ValueError(f"k must be an integer in [1, {len(V)}] for {self.name}, got {k!r}")
        if len(V) <= BRUTE_FORCE_VERTICES:
            diff = q[..., None, :] - V  # (..., V, 3)
            d2 = diff[..., 0] * diff[..., 0]
            d2 += diff[..., 1] * diff[..., 1]
            d2 += diff[..., 2] * diff[..., 2]
            if k < len(V):
                d2 = np.partition(d2, k - 1, axis=-1)[..., :k]
            d2.sort(axis=-1)
            return np.sqrt(d2)
        d, _ = self._vertex_tree.query(q.reshape(-1, 3), k=int(k))
        return np.asarray(d, dtype=float).reshape(*q.shape[:-1], int(k))


def load_object(
    spec: str | os.PathLike, scale: float = 1.0, *, max_faces: int = DEFAULT_MAX_FACES
) -> GraspObject:
    """A Table 5.1 object by id, or an STL/OBJ/PLY mesh file (repaired if not watertight).

    Known objects are centred at O with z up: boxes have length, width, height along
    x, y, z; cylinders have their axis along z. A mesh file keeps
    its own frame as O; `scale` converts its units to metres (0.001 for millimetres).
    Raises ObjectError for an unknown id, a missing, unreadable, empty, non-finite or
    degenerate mesh, or one of more than `max_faces` faces (see `object_from_mesh`).
    """
    if isinstance(spec, str) and spec in KNOWN_OBJECT_IDS:
        if scale != 1.0:
            raise ObjectError(f"known object {spec!r} is already in metres; scale must be 1")
        return _known_object(spec)
    path = Path(spec)
    text = str(spec)
    if path.suffix.lower() not in MESH_SUFFIXES:
        if os.sep not in text and "/" not in text and not path.suffix:
            raise ObjectError(
                f"unknown object id {text!r}: known ids are {', '.join(KNOWN_OBJECT_IDS)}; "
                f"or give a mesh file path ending in {', '.join(MESH_SUFFIXES)}"
            )
        raise ObjectError(
            f"unsupported object mesh format {path.suffix or '(none)'!r} for {text}: "
            f"use one of {', '.join(MESH_SUFFIXES)} or a known id ({', '.join(KNOWN_OBJECT_IDS)})"
        )
    if not path.is_file():
        raise ObjectError(f"object mesh file not found: {path}")
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectError(f"scale must be a positive finite number, got {scale!r}")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise ObjectError(f"cannot read object mesh {path}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise ObjectError(
            f"object mesh {path} holds no triangle mesh (read {type(loaded).__name__})"
        )
    return object_from_mesh(
        np.asarray(loaded.vertices, dtype=float) * scale,
        loaded.faces,
        path.stem,
        source=str(path),
        max_faces=max_faces,
    )


def object_from_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    name: str,
    *,
    source: str | None = None,
    max_faces: int = DEFAULT_MAX_FACES,
) -> GraspObject:
    """A GraspObject from an inline mesh: `vertices (V, 3)` [m] in O, `faces (F, 3)` indices.

    The frame of the given vertices is O. Duplicate vertices are merged, degenerate
    faces dropped and the winding made outward; a mesh that is then not watertight is
    repaired (`mesh_repair.repair_mesh`, named in `GraspObject.repair`), and a size
    outside `UNIT_WARN_EXTENTS` is kept with a warning. Raises ObjectError for an empty,
    non-finite or badly indexed mesh, one of more than `max_faces` faces, and one with
    no volume (flat, all faces degenerate).
    """
    where = source or f"'{name}'"
    if not isinstance(name, str) or not name:
        raise ObjectError("object name must be a non-empty string")
    try:
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise ObjectError(
            f"object mesh {where}: vertices/faces are not numeric arrays ({exc})"
        ) from exc
    if v.size == 0 or f.size == 0:
        raise ObjectError(
            f"object mesh {where} is empty ({v.size // 3} vertices, {f.size // 3} faces)"
        )
    if v.ndim != 2 or v.shape[1] != 3:
        raise ObjectError(f"object mesh {where}: vertices must be (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ObjectError(
            f"object mesh {where}: faces must be (F, 3) integers, got {f.shape} {f.dtype}"
        )
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v).all(axis=1)).sum())
        raise ObjectError(
            f"object mesh {where} has {bad} vertices with NaN or infinite coordinates"
        )
    if f.min() < 0 or f.max() >= len(v):
        raise ObjectError(f"object mesh {where}: face indices must lie in [0, {len(v) - 1}]")
    if len(f) > max_faces:
        raise ObjectError(
            f"object mesh {where} has {len(f)} faces, more than the limit max_mesh_faces = "
            f"{max_faces}"
        )
    mesh = trimesh.Trimesh(v, f, process=True, validate=True)
    if len(mesh.faces) == 0:
        raise ObjectError(f"object mesh {where} is empty: all its faces are degenerate")
    repair = None
    if mesh.is_watertight:
        fix_normals(mesh)
    if not (mesh.is_watertight and mesh.is_winding_consistent and volume(mesh) > 0):
        try:
            mesh, repair = repair_mesh(mesh)
        except ObjectError as exc:
            raise ObjectError(
                f"object mesh {where} cannot be repaired to a closed solid: {exc}"
            ) from None
    check_solid(mesh, where)
    return GraspObject(name, mesh, repair=repair, warnings=_unit_warnings(mesh, where))


def _unit_warnings(mesh: trimesh.Trimesh, where: str) -> tuple[str, ...]:
    """A warning when the mesh's largest extent is outside `UNIT_WARN_EXTENTS`."""
    size = float(np.max(mesh.extents))
    lo, hi = UNIT_WARN_EXTENTS
    if lo <= size <= hi:
        return ()
    advice = (
        "if it is in millimetres, set --mesh-scale 0.001"
        if size > hi
        else "if its unit is not the metre, set --mesh-scale"
    )
    return (
        f"object mesh {where} is {size:.4g} m across, outside {lo:g}-{hi:g} m: {advice} "
        "(metres per mesh unit; mesh_scale in a request)",
    )


def check_reach(obj: GraspObject, reaches: dict[str, float]) -> None:
    """ObjectError when the object is wider than every gripper can open: its smallest
    width (`GraspObject.min_width`) exceeds each gripper's reach [m] in `reaches`
    (gripper name -> `GripperModel.reach`). Nothing is checked for an empty mapping."""
    if not reaches:
        return
    width = obj.min_width
    if width <= max(reaches.values()):
        return
    grippers = ", ".join(f"{name} {1000 * r:.0f} mm" for name, r in reaches.items())
    hint = "".join(f"; {w}" for w in obj.warnings)
    raise ObjectError(
        f"object {obj.name} is {1000 * width:.0f} mm across at its narrowest, wider than "
        f"any gripper opens ({grippers}): it cannot be grasped{hint}"
    )


def _as_points(p: np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(p, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 3:
        raise ValueError(f"{what} must have shape (..., 3), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{what} contains NaN or infinite coordinates")
    return q


def _known_object(name: str) -> GraspObject:
    if name in _BOXES:
        extents = np.array(_BOXES[name])
        return GraspObject(name, trimesh.creation.box(extents=extents), _Box(0.5 * extents))
    if name in _CYLINDERS:
        radius, height = _CYLINDERS[name]
        n = 4 * math.ceil(math.pi / math.acos(1.0 - FACET_TOL / radius) / 4)
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=n)
        return GraspObject(name, mesh, _Prism(radius, n, 0.5 * height))
    radius = _SPHERES[name]
    mesh = trimesh.creation.icosphere(subdivisions=_SPHERE_SUBDIVISIONS, radius=radius)
    return GraspObject(name, mesh, _Sphere(radius, mesh))


class _Shape:
    """Closest-point backend: `query(q (M, 3)) -> (points, normals, signed distances)`."""

    def query(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def kernel_shape(self) -> KernelShape:
        """The arrays of the compiled query (`kernels.closest`) of this shape."""
        raise NotImplementedError


_EYE3 = np.eye(3, dtype=bool)


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms of `v (M, 3)`, as np.linalg.norm(v, axis=1) computes them."""
    return np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])


def _outward(diff: np.ndarray, d: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """(q - p)/d where |d| > 0, else the surface normal `fallback`."""
    away = np.abs(d) > 1e-12
    safe = np.where(away, d, 1.0)[:, None]
    return np.where(away[:, None], diff / safe, fallback)


class _Box(_Shape):
    """Axis-aligned box |x_i| <= h_i: a product of intervals, so clamping is the projection."""

    def __init__(self, half: np.ndarray):
        self.half = np.asarray(half, dtype=float)
        self._lo = -self.half

    def kernel_shape(self) -> KernelShape:
        return KernelShape(kernels.SHAPE_BOX, self.half.copy(), np.zeros((0, 2)))

    def query(self, q):
        excess = np.abs(q)
        excess -= self.half  # > 0 on an axis where q is outside the slab
        axis = np.argmax(excess, axis=1)  # inside: the nearest face
        ex, ey, ez = excess[:, 0], excess[:, 1], excess[:, 2]
        top = np.maximum(np.maximum(ex, ey), ez)  # excess[rows, axis]
        outside = top > 0
        on_axis = _EYE3[axis]
        face_n = np.where(on_axis, np.copysign(1.0, q), 0.0)
        p = np.minimum(np.maximum(q, self._lo), self.half)  # np.clip, without its overhead
        p = np.where(on_axis & ~outside[:, None], np.copysign(self.half, q), p)
        diff = q - p
        d = np.where(outside, _norm(diff), top)
        return p, _outward(diff, d, face_n), d


class _Prism(_Shape):
    """Regular n-gon prism (trimesh's cylinder mesh): vertex k at angle 2πk/n, |z| <= h.

    The closest polygon edge of a point in the angular sector [2πk/n, 2π(k+1)/n) is
    edge k, inside and outside; the prism is a product set, so outside points project
    onto the polygon and the z interval independently.
    """

    def __init__(self, radius: float, n: int, half_height: float):
        self.n = n
        self.apothem = radius * math.cos(math.pi / n)
        self.half_edge = radius * math.sin(math.pi / n)
        self.half_height = half_height
        phi = (np.arange(n) + 0.5) * (2 * math.pi / n)
        self.edge_n = np.stack([np.cos(phi), np.sin(phi)], axis=1)  # (n, 2) edge normals

    def kernel_shape(self) -> KernelShape:
        prm = np.array([self.n, self.apothem, self.half_edge, self.half_height], dtype=float)
        return KernelShape(kernels.SHAPE_PRISM, prm, np.ascontiguousarray(self.edge_n))

    def query(self, q):
        x, y, z = q[:, 0], q[:, 1], q[:, 2]
        k = np.floor(np.arctan2(y, x) * (self.n / (2 * math.pi))).astype(np.int64) % self.n
        e = self.edge_n[k]
        nx, ny = e[:, 0], e[:, 1]
        u = x * nx + y * ny
        w = y * nx - x * ny
        wc = np.clip(w, -self.half_edge, self.half_edge)
        in_xy = u <= self.apothem
        in_z = np.abs(z) <= self.half_height
        sz = np.copysign(1.0, z)
        # outside: product projection
        px = np.where(in_xy, x, self.apothem * nx - wc * ny)
        py = np.where(in_xy, y, self.apothem * ny + wc * nx)
        pz = np.clip(z, -self.half_height, self.half_height)
        # inside: nearer of the side face and the cap
        side_depth = self.apothem - u
        cap_depth = self.half_height - np.abs(z)
        to_side = side_depth <= cap_depth
        inside = in_xy & in_z
        px = np.where(inside & to_side, self.apothem * nx - w * ny, px)
        py = np.where(inside & to_side, self.apothem * ny + w * nx, py)
        pz = np.where(inside & ~to_side, sz * self.half_height, pz)
        p = np.empty_like(q)
        p[:, 0], p[:, 1], p[:, 2] = px, py, pz
        diff = q - p
        d = np.where(inside, -np.minimum(side_depth, cap_depth), _norm(diff))
        face_n = np.zeros_like(q)
        face_n[:, 0] = np.where(to_side, nx, 0.0)
        face_n[:, 1] = np.where(to_side, ny, 0.0)
        face_n[:, 2] = np.where(to_side, 0.0, sz)
        return p, _outward(diff, d, face_n), d


class _Sphere(_Shape):
    """Sphere |x| <= R, answered for the true sphere.

    Its icosphere mesh (for c_v's vertex set, simulation and markers) is inscribed
    and lies within 0.17 mm of it; the analytic answer is used everywhere, which keeps
    the queries cheap in the annealer's inner loop.
    """

    def __init__(self, radius: float, mesh: trimesh.Trimesh):
        self.radius = radius
        self.mesh = mesh

    def kernel_shape(self) -> KernelShape:
        return KernelShape(kernels.SHAPE_SPHERE, np.array([self.radius]), np.zeros((0, 2)))

    def query(self, q):
        r = _norm(q)
        n = np.where((r > 0)[:, None], q / np.where(r > 0, r, 1.0)[:, None], [0.0, 0.0, 1.0])
        return self.radius * n, n, r - self.radius


_PRIMITIVE_SHAPES = (_Box, _Prism, _Sphere)
"""The shapes answered analytically (`GraspObject.closest_points`: compiled)."""
_NO_MESH_TABLES = (
    *(np.zeros((0, 3)) for _ in range(3)), np.zeros((0, 7, 3)), np.zeros((0, 3)), np.zeros(0),
    np.zeros((0, 3)), np.zeros(0),
)  # fmt: skip
"""`_MeshField.tables`' types, empty: a primitive's placeholder in `near_query_args`."""


class VertexGrid:
    """For the compiled c_v (eq 3.4): per grid cell, the vertices that can be among the k
    nearest of a point in it (`kernels.vertex_candidates`), so a contact scans tens of
    vertices instead of all of them; exact. The grid covers the bounding box grown by
    `VERTEX_GRID_PAD`; outside it the kernel scans every vertex.

    prm `(7,)` = origin [m], cell [m], cells along x, y, z; indptr, rows: the candidates,
    nearest to the cell's centre first (all of them, or the k nearest in a crowded cell,
    `kernels.SORTED_CANDIDATES`); dist: their distances from it [m].
    """

    def __init__(self, vertices: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int):
        lo = np.asarray(lo, dtype=float) - VERTEX_GRID_PAD
        hi = np.asarray(hi, dtype=float) + VERTEX_GRID_PAD
        cell = float(np.max(hi - lo) / VERTEX_GRID_CELLS)
        shape = np.maximum(np.ceil((hi - lo) / cell).astype(int), 1)
        axes = [lo[i] + cell * (np.arange(shape[i]) + 0.5) for i in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        slack = cell * math.sqrt(3)  # twice the half diagonal
        v = np.ascontiguousarray(vertices, dtype=float)
        self.k = int(k)
        self.prm = np.array([*lo, cell, *shape], dtype=float)
        self.indptr, self.rows, self.dist = kernels.vertex_candidates(centres, v, self.k, slack)


class MeshSdf:
    """A narrow-band voxel signed distance field of a closed mesh, with its gradients.

    Nodes of a regular grid with edge `cell` [m] cover the mesh's bounding box grown by
    `SDF_PAD_CELLS` voxels; each holds the exact signed distance and outward normal
    (the distance gradient) of the mesh (`kernels.mesh_distances`, the exact query of
    `_MeshField`). `kernels.closest` interpolates both
    trilinearly, so a query costs the same on any mesh as on a primitive; the distance
    is 1-Lipschitz, so the interpolated one is within a voxel diagonal of the exact one
    (and exact where the field is linear, over flat faces). Far outside the grid the
    query is clamped to it and the distance to it added.
    """

    def __init__(
        self, exact: _MeshField, lo: np.ndarray, hi: np.ndarray, cell: float | None = None
    ):
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if cell is None:
            cell = float(np.clip(np.max(hi - lo) / SDF_CELLS, *SDF_CELL_RANGE))
        self.cell = float(cell)
        self.origin = lo - SDF_PAD_CELLS * self.cell
        self.shape = tuple(
            int(n) for n in np.ceil((hi - lo) / self.cell).astype(int) + 2 * SDF_PAD_CELLS + 1
        )
        axes = [self.origin[i] + self.cell * np.arange(self.shape[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.field = kernels.mesh_distances(nodes, *exact.tables())

    def kernel_shape(self) -> KernelShape:
        prm = np.array([*self.origin, self.cell, *self.shape], dtype=float)
        return KernelShape(kernels.SHAPE_GRID, prm, self.field)


def _morton_order(p: np.ndarray) -> np.ndarray:
    """Indices sorting points `p (N, 3)` along a Z-order curve (10 bits per axis)."""
    lo, hi = p.min(axis=0), p.max(axis=0)
    cell = np.clip(((p - lo) / np.maximum(hi - lo, 1e-12) * 1023).astype(np.int64), 0, 1023)
    code = np.zeros(len(p), dtype=np.int64)
    for bit in range(10):
        for axis in range(3):
            code |= ((cell[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable")


class _MeshField(_Shape):
    """Exact closest points of a closed triangle mesh (`kernels.mesh_distances`).

    The faces are sorted along a Z-order curve into blocks of `kernels.MESH_BLOCK`; a
    block, then a face, is skipped when its bounding ball lies farther than the best
    face so far, and the previous query's best face seeds the bound, so a batch of
    nearby points costs microseconds each, growing with F / MESH_BLOCK. Signs and
    on-surface normals come from the angle-weighted pseudo-normals of the nearest
    feature (face, edge or vertex).
    """

    def __init__(self, mesh: trimesh.Trimesh):
        tri = np.asarray(mesh.triangles, dtype=float)
        order = _morton_order(tri.mean(axis=1))  # neighbouring faces in the same block
        tri = tri[order]
        self._a = np.ascontiguousarray(tri[:, 0])
        self._ab = np.ascontiguousarray(tri[:, 1] - tri[:, 0])
        self._ac = np.ascontiguousarray(tri[:, 2] - tri[:, 0])
        self._centroid = tri.mean(axis=1)
        self._rho = np.linalg.norm(tri - self._centroid[:, None], axis=2).max(axis=1)
        fn = np.asarray(mesh.face_normals, dtype=float)[order]
        fue = mesh.faces_unique_edges[order]  # edges (v0 v1), (v1 v2), (v2 v0) of each face
        en = np.zeros((len(mesh.edges_unique), 3))
        np.add.at(en, fue.ravel(), np.repeat(fn, 3, axis=0))
        vn = np.zeros((len(mesh.vertices), 3))
        angles = mesh.face_angles[order]
        np.add.at(vn, mesh.faces[order].ravel(), (angles[..., None] * fn[:, None]).reshape(-1, 3))
        en /= np.linalg.norm(en, axis=1, keepdims=True)
        vn /= np.linalg.norm(vn, axis=1, keepdims=True)
        f = mesh.faces[order]
        # indexed by the region codes of kernels._closest_on_triangle
        self._pseudo = np.stack(
            [
                fn,
                vn[f[:, 0]],
                vn[f[:, 1]],
                vn[f[:, 2]],
                en[fue[:, 0]],
                en[fue[:, 2]],
                en[fue[:, 1]],
            ],
            axis=1,
        )
        self._bounds = np.asarray(mesh.bounds, dtype=float)
        nb = -(-len(tri) // kernels.MESH_BLOCK)
        self._block_centre = np.empty((nb, 3))
        self._block_radius = np.empty(nb)
        for b in range(nb):
            rows = slice(b * kernels.MESH_BLOCK, (b + 1) * kernels.MESH_BLOCK)
            c = self._centroid[rows].mean(axis=0)
            self._block_centre[b] = c
            self._block_radius[b] = np.max(
                np.linalg.norm(self._centroid[rows] - c, axis=1) + self._rho[rows]
            )

    def tables(self) -> tuple[np.ndarray, ...]:
        """The face tables of `kernels.mesh_distances` (faces, then their blocks)."""
        return (
            self._a, self._ab, self._ac, self._pseudo, self._centroid, self._rho,
            self._block_centre, self._block_radius,
        )  # fmt: skip

    def query(self, q):
        field = kernels.mesh_distances(np.ascontiguousarray(q, dtype=float), *self.tables())
        d = field[:, 0]
        n = field[:, 1:]
        return q - d[:, None] * n, n, d

    def kernel_shape(self) -> KernelShape:
        return MeshSdf(self, *self._bounds).kernel_shape()
