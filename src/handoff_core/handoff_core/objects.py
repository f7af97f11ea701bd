"""Objects to grasp: the Table 5.1 primitives, mesh files, and batched closest-point queries.

The heuristics of §3.2.1 need, for every virtual contact, the nearest object surface
point, its outward normal (eqs 3.2, 3.3, 3.5) and the distances to the nearest mesh
vertices (eq 3.4). These are evaluated on ~10^3 points per annealing step, so the
queries are vectorised:

- the Table 5.1 primitives are answered analytically and exactly for their meshes
  (box; cylinder as the regular n-gon prism that its mesh is); the sphere is answered
  for the true sphere (its 642-vertex icosphere mesh lies within 0.17 mm of it; a
  coarse mesh keeps the vertex heuristic c_v, collision geometry and markers cheap);
- any other closed triangle mesh uses a lazily filled hash grid whose cells store the
  faces that can be nearest to any point of the cell (`_MeshField`), then exact
  point-triangle projection; signs come from angle-weighted pseudo-normals
  (Bærentzen and Aanæs 2005), exact whenever the nearest face is among the candidates.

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

from handoff_core.errors import ObjectError

KNOWN_OBJECT_IDS = (
    "small_box",
    "large_box",
    "small_cylinder",
    "large_cylinder",
    "cube",
    "sphere",
)
MESH_SUFFIXES = (".stl", ".obj", ".ply")
FACET_TOL = 1e-4
"""Largest distance between a cylinder's round side and its mesh [m]."""
BRUTE_FORCE_VERTICES = 16
"""Meshes with at most this many vertices skip the k-d tree in `nearest_vertex_distances`."""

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


class GraspObject:
    """A closed, outward-oriented triangle mesh in its frame O with fast proximity queries.

    Build it with `load_object` or `object_from_mesh`. Attributes:
    name; mesh (`trimesh.Trimesh` in O); vertices `(V, 3)` [m]; characteristic_length,
    the largest vertex distance from O's origin [m] (the GWS torque scale);
    half_extents `(3,)` and aabb_center `(3,)` of the axis-aligned bounding box [m].
    """

    def __init__(self, name: str, mesh: trimesh.Trimesh, _shape: _Shape | None = None):
        self.name = name
        self.mesh = mesh
        self.vertices = np.asarray(mesh.vertices, dtype=float)
        lo, hi = mesh.bounds
        self.half_extents = 0.5 * (hi - lo)
        self.aabb_center = 0.5 * (hi + lo)
        self.characteristic_length = float(np.linalg.norm(self.vertices, axis=1).max())
        self._shape = _shape if _shape is not None else _MeshField(mesh)
        self._vertex_tree = cKDTree(self.vertices)

    def __repr__(self) -> str:
        n_v, n_f = len(self.vertices), len(self.mesh.faces)
        return f"GraspObject({self.name!r}, {n_v} vertices, {n_f} faces)"

    def closest_points(self, p_OQ: np.ndarray) -> ClosestPoints:
        """Closest surface points, outward normals and signed distances of `p_OQ (..., 3)` [m].

        Gives d_i of eq 3.2 and n̂_s of eqs 3.3 and 3.5.
        """
        q = _as_points(p_OQ, "p_OQ")
        batch = q.shape[:-1]
        flat = q.reshape(-1, 3)
        if flat.shape[0] == 0:
            return ClosestPoints(np.zeros((*batch, 3)), np.zeros((*batch, 3)), np.zeros(batch))
        p, n, d = self._shape.query(flat)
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


def load_object(spec: str | os.PathLike, scale: float = 1.0) -> GraspObject:
    """A Table 5.1 object by id, or a watertight STL/OBJ/PLY mesh file.

    Known objects are centred at O with z up: boxes have length, width, height along
    x, y, z; cylinders have their axis along z. A mesh file keeps
    its own frame as O; `scale` converts its units to metres (0.001 for millimetres).
    Raises ObjectError for an unknown id, a missing, unreadable, empty, non-finite or
    non-watertight mesh.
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
        np.asarray(loaded.vertices, dtype=float) * scale, loaded.faces, path.stem, source=str(path)
    )


def object_from_mesh(
    vertices: np.ndarray, faces: np.ndarray, name: str, *, source: str | None = None
) -> GraspObject:
    """A GraspObject from an inline mesh: `vertices (V, 3)` [m] in O, `faces (F, 3)` indices.

    The frame of the given vertices is O. Duplicate vertices are merged, degenerate
    faces dropped and the winding made outward. Raises ObjectError for an empty,
    non-finite, badly indexed or non-watertight mesh.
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
    mesh = trimesh.Trimesh(v, f, process=True, validate=True)
    if len(mesh.faces) == 0:
        raise ObjectError(f"object mesh {where} is empty: all its faces are degenerate")
    if not mesh.is_watertight:
        open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise ObjectError(
            f"object mesh {where} is not watertight ({open_edges} open edges, "
            f"{len(mesh.faces)} faces): close its holes so inside and outside are defined"
        )
    trimesh.repair.fix_normals(mesh)
    if not mesh.is_winding_consistent or mesh.volume <= 0:
        raise ObjectError(f"object mesh {where} has inconsistent face winding or no volume")
    return GraspObject(name, mesh)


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

    def query(self, q):
        r = _norm(q)
        n = np.where((r > 0)[:, None], q / np.where(r > 0, r, 1.0)[:, None], [0.0, 0.0, 1.0])
        return self.radius * n, n, r - self.radius


def _closest_on_triangles(
    q: np.ndarray, a: np.ndarray, ab: np.ndarray, ac: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points on triangles (a, a + ab, a + ac) to q, all `(..., 3)` broadcast.

    Voronoi-region method (Ericson, Real-Time Collision Detection §5.1.5). Also returns
    the region code: 0 face, 1/2/3 vertex a/b/c, 4 edge ab, 5 edge ac, 6 edge bc.
    """
    ap = q - a
    d1 = np.einsum("...i,...i->...", ab, ap)
    d2 = np.einsum("...i,...i->...", ac, ap)
    d3 = d1 - np.einsum("...i,...i->...", ab, ab)  # ab . (q - b)
    d4 = d2 - np.einsum("...i,...i->...", ac, ab)  # ac . (q - b)
    d5 = d1 - np.einsum("...i,...i->...", ab, ac)  # ab . (q - c)
    d6 = d2 - np.einsum("...i,...i->...", ac, ac)  # ac . (q - c)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2

    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        s = vb / denom
        t = vc / denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    region = np.zeros(s.shape, dtype=np.int64)
    # outside the face: edge and vertex regions; the vertex tests, applied last, win ties
    for code, inside, s_r, t_r in (
        (6, (va <= 0) & (d4 >= d3) & (d5 >= d6), 1.0 - t_bc, t_bc),
        (5, (vb <= 0) & (d2 >= 0) & (d6 <= 0), 0.0, t_ac),
        (4, (vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, 0.0),
        (3, (d6 >= 0) & (d5 <= d6), 0.0, 1.0),
        (2, (d3 >= 0) & (d4 <= d3), 1.0, 0.0),
        (1, (d1 <= 0) & (d2 <= 0), 0.0, 0.0),
    ):
        s = np.where(inside, s_r, s)
        t = np.where(inside, t_r, t)
        region[inside] = code
    return a + s[..., None] * ab + t[..., None] * ac, region


class _MeshField(_Shape):
    """Exact-candidate hash grid over a closed triangle mesh, filled on first use.

    A cell with centre c and half-diagonal r stores the faces f with
    dist(c, f) <= D(c) + 2r, D(c) the distance from c to the mesh: by the triangle
    inequality they include the nearest face of every point of the cell, so the
    query is exact. Queries are grouped by candidate count so that a cell with a few
    faces is not padded to the longest list; lists longer than `_MAX_CANDIDATES` keep
    the faces nearest c (approximate there).
    """

    _OFFSET = 1 << 20
    _MAX_CELLS = 1_000_000
    _MAX_CANDIDATES = 256

    def __init__(self, mesh: trimesh.Trimesh):
        tri = np.asarray(mesh.triangles, dtype=float)
        self._a = tri[:, 0]
        self._ab = tri[:, 1] - tri[:, 0]
        self._ac = tri[:, 2] - tri[:, 0]
        self._centroid = tri.mean(axis=1)
        self._rho = np.linalg.norm(tri - self._centroid[:, None], axis=2).max(axis=1)
        self._centroid_tree = cKDTree(self._centroid)
        fn = np.asarray(mesh.face_normals, dtype=float)
        fue = mesh.faces_unique_edges  # edges (v0 v1), (v1 v2), (v2 v0) of each face
        en = np.zeros((len(mesh.edges_unique), 3))
        np.add.at(en, fue.ravel(), np.repeat(fn, 3, axis=0))
        vn = np.zeros((len(mesh.vertices), 3))
        np.add.at(
            vn, mesh.faces.ravel(), (mesh.face_angles[..., None] * fn[:, None]).reshape(-1, 3)
        )
        en /= np.linalg.norm(en, axis=1, keepdims=True)
        vn /= np.linalg.norm(vn, axis=1, keepdims=True)
        f = mesh.faces
        # indexed by the region codes of _closest_on_triangles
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
        self._cell = float(np.clip(0.5 * np.median(mesh.edges_unique_length), 5e-4, 2e-3))
        self._r = self._cell * math.sqrt(3) / 2
        self._clear()

    def _clear(self) -> None:
        self._keys = np.empty(0, dtype=np.int64)  # sorted cell keys
        self._rows = np.empty(0, dtype=np.int64)  # their cell rows
        self._start = np.empty(0, dtype=np.int64)  # per row: first candidate
        self._count = np.empty(0, dtype=np.int64)  # per row: number of candidates
        # per candidate, concatenated over rows: face f and its supporting plane at the
        # cell centre c, d_f(q) >= u_f(c).q + beta_f with beta_f = d_f(c) - u_f(c).c
        self._faces = np.empty(0, dtype=np.int64)
        self._beta = np.empty(0)
        self._uc = np.empty((0, 3))

    def query(self, q):
        rows = self._cell_rows(q)
        start, count = self._start[rows], self._count[rows]
        # the face nearest the cell centre gives an upper bound d0 ...
        best = self._faces[start]
        p, region = _closest_on_triangles(q, self._a[best], self._ab[best], self._ac[best])
        d2 = np.einsum("ij,ij->i", q - p, q - p)
        # ... and d_f is convex, so d_f(q) >= d_f(c) + u_f(c).(q - c) rules most faces out
        rest = count - 1
        qi = np.repeat(np.arange(len(q)), rest)
        k = start[qi] + 1 + np.arange(len(qi)) - np.repeat(np.cumsum(rest) - rest, rest)
        lower = np.einsum("ij,ij->i", self._uc[k], q[qi]) + self._beta[k]
        hit = lower < np.sqrt(d2[qi])
        qi, k = qi[hit], k[hit]
        if len(qi):
            f = self._faces[k]
            pk, rk = _closest_on_triangles(q[qi], self._a[f], self._ab[f], self._ac[f])
            dk = np.einsum("ij,ij->i", q[qi] - pk, q[qi] - pk)
            order = np.lexsort((dk, qi))
            first = order[np.r_[True, qi[order][1:] != qi[order][:-1]]]
            win = first[dk[first] < d2[qi[first]]]
            j = qi[win]
            p[j], d2[j], best[j], region[j] = pk[win], dk[win], f[win], rk[win]
        pseudo = self._pseudo[best, region]
        diff = q - p
        dist = np.sqrt(d2)
        d = np.where(np.einsum("ij,ij->i", diff, pseudo) < 0, -dist, dist)
        return p, _outward(diff, d, pseudo), d

    def _cell_rows(self, q: np.ndarray) -> np.ndarray:
        ijk = np.clip(np.floor(q / self._cell), 1 - self._OFFSET, self._OFFSET - 1).astype(np.int64)
        u = ijk + self._OFFSET
        key = (u[:, 0] << 42) | (u[:, 1] << 21) | u[:, 2]
        pos = np.searchsorted(self._keys, key)
        found = np.zeros(len(key), dtype=bool)
        if len(self._keys):
            found = self._keys[np.minimum(pos, len(self._keys) - 1)] == key
        if not found.all():
            new_keys, first = np.unique(key[~found], return_index=True)
            if len(self._keys) + len(new_keys) > self._MAX_CELLS:  # bound memory: start afresh
                self._clear()
                found[:] = False
                new_keys, first = np.unique(key, return_index=True)
            self._add_cells(new_keys, (ijk[~found][first] + 0.5) * self._cell)
            pos = np.searchsorted(self._keys, key)
        return self._rows[pos]

    def _add_cells(self, keys: np.ndarray, centres: np.ndarray) -> None:
        chunk = 4096
        for i in range(0, len(centres), chunk):
            part = centres[i : i + chunk]
            faces, dc, uc, count = self._candidates(part)
            self._start = np.concatenate([self._start, len(self._faces) + np.cumsum(count) - count])
            self._count = np.concatenate([self._count, count])
            self._faces = np.concatenate([self._faces, faces])
            beta = dc - np.einsum("ij,ij->i", uc, np.repeat(part, count, axis=0))
            self._beta = np.concatenate([self._beta, beta])
            self._uc = np.concatenate([self._uc, uc])
        keys = np.concatenate([self._keys, keys])
        rows = np.concatenate([self._rows, np.arange(len(self._rows), len(keys))])
        order = np.argsort(keys, kind="stable")
        self._keys, self._rows = keys[order], rows[order]

    def _candidates(self, c: np.ndarray) -> tuple[np.ndarray, ...]:
        """Candidates of cells with centres `c (m, 3)`, nearest first, concatenated.

        Returns their faces, distances d_f(c), unit gradients u_f(c) and counts per cell.

        Face f can be nearest somewhere in the cell (|q - c| <= r) only if
        d_f(c) - D(c) <= r max |u_f - u_g| over the cell, g the face nearest c and u the
        unit gradients of the face distances. |u_f - u_g| <= 2, and away from the surface
        (D > r) it is at most |u_f(c) - u_g(c)| + 2r / (D - r), since a distance
        gradient is 1/d-Lipschitz: far cells then keep only a few faces.
        """
        m = len(c)
        upper, _ = self._centroid_tree.query(c)  # a centroid lies on its face: D <= upper
        balls = self._centroid_tree.query_ball_point(c, upper + 2 * self._r + self._rho.max())
        ri = np.repeat(np.arange(m), [len(b) for b in balls])
        fi = np.concatenate(balls).astype(np.int64)
        near = np.linalg.norm(c[ri] - self._centroid[fi], axis=1) - self._rho[fi]
        ri, fi = ri[near <= upper[ri] + 2 * self._r], fi[near <= upper[ri] + 2 * self._r]
        p, _ = _closest_on_triangles(c[ri], self._a[fi], self._ab[fi], self._ac[fi])
        diff = c[ri] - p
        dist = np.linalg.norm(diff, axis=1)
        order = np.lexsort((dist, ri))
        ri, fi, dist, diff = ri[order], fi[order], dist[order], diff[order]
        first = np.searchsorted(ri, np.arange(m))  # each row's nearest face comes first
        d_c = dist[first][ri]  # D(c) of each pair's cell
        u = diff / np.maximum(dist, 1e-300)[:, None]
        far = d_c > 1.5 * self._r
        spread = np.linalg.norm(u - u[first][ri], axis=1)
        spread += 2 * self._r / np.where(far, d_c - self._r, 1.0)
        slack = self._r * np.where(far, np.minimum(spread, 2.0), 2.0)
        keep = dist <= d_c + slack + 1e-12
        ri, fi, dist, u = ri[keep], fi[keep], dist[keep], u[keep]
        rank = np.arange(len(ri)) - np.searchsorted(ri, np.arange(m))[ri]
        take = rank < self._MAX_CANDIDATES
        return fi[take], dist[take], u[take], np.bincount(ri[take], minlength=m)
