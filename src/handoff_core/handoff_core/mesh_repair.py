"""Making any triangle mesh a closed, outward-oriented solid to plan on (issue 11, "any mesh").

The planners need inside and outside (signed distances, eqs 3.2-3.5), so an object mesh
must be watertight. `repair_mesh` takes a mesh that is not and returns the closest
watertight solid it can, with a `Repair` that names what was done, tried in this order:

1. ``holes filled``: every hole bounded by a simple loop of boundary edges is closed, a
   loop of three edges by one triangle, a longer one by a fan of triangles from the mean
   of its vertices (so a box with a missing side or a sphere with punched holes gets its
   holes capped and keeps every original face). This generalises trimesh's
   `fill_holes`, which closes only triangular and quadrilateral holes.
2. When the mesh is still open (holes bounded by non-manifold edges, dangling faces,
   inconsistent winding) the shape decides:

   - ``convex hull``: a nearly convex mesh, whose surface lies within
     `CONVEX_DEPTH_TOL` of its convex hull's largest extent from the hull's surface,
     is replaced by that hull (exact for a convex shape, and the fingers cannot enter
     a concavity that is not there);
   - ``voxel remesh``: a strongly non-convex mesh (an L-shape, a torus) would lose its
     concavities to the hull, so it is remeshed: the generalised winding number
     (Jacobson et al. 2013, the sum of the faces' solid angles over 4 pi: 1 inside, 0
     outside, and about 1/2 across a hole, so holes need no closing first) is sampled
     on a grid of `REMESH_CELLS` cells along the longest side, and its 1/2 level set
     extracted by marching tetrahedra (six Kuhn tetrahedra per cell). The level set of
     a piecewise-linear field at a value no grid node takes is a closed 2-manifold, so
     the result is watertight by construction; it is within about a cell of the
     original surface.

`check_solid` then refuses what cannot be grasped whatever the repair: a mesh with no
volume (flat, or all faces degenerate). Lengths in metres.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import trimesh
from numba import njit

from handoff_core.errors import ObjectError

CONVEX_DEPTH_TOL = 0.03
"""Largest depth of a surface point inside the convex hull, over the hull's largest extent [-],
for a mesh to count as nearly convex (repaired by its hull rather than remeshed)."""
DEPTH_SAMPLES = 2000
"""Surface samples (besides the vertices) at which `convex_depth` measures the depth."""
REMESH_CELLS = 32
"""Grid cells of the voxel remesh along the mesh's longest side."""
REMESH_WORK = 1e8
"""Most (grid node x face) solid-angle evaluations of one remesh; larger meshes get a
coarser grid (never under `REMESH_MIN_CELLS` cells along the longest side)."""
REMESH_MIN_CELLS = 12
NUDGE = 1e-3
"""How far `marching_tetrahedra` moves nodes off the level, in field range per cell [-]."""
VOLUME_TOL = 1e-6
"""Smallest volume of a solid, over the cube of its bounding-box diagonal [-]."""


@dataclass(frozen=True)
class Repair:
    """What `repair_mesh` did: `method` ("holes filled", "convex hull", "voxel remesh")
    and a `detail` for people (counts, the remesh cell [m])."""

    method: str
    detail: str

    def __str__(self) -> str:
        return f"{self.method} ({self.detail})"


def open_edge_count(mesh: trimesh.Trimesh) -> int:
    """Edges used by only one face (0 for a closed mesh)."""
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def is_solid(mesh: trimesh.Trimesh) -> bool:
    """Watertight, consistently wound and of positive volume (after `fix_normals`)."""
    if len(mesh.faces) < 4 or not mesh.is_watertight or not mesh.is_winding_consistent:
        return False
    return bool(volume(mesh) > 0.0)


def fix_normals(mesh: trimesh.Trimesh) -> None:
    """trimesh's `fix_normals` (outward winding), without its warning for a zero volume."""
    with np.errstate(invalid="ignore", divide="ignore"):
        trimesh.repair.fix_normals(mesh)


def volume(mesh: trimesh.Trimesh) -> float:
    """The enclosed volume [m^3] (trimesh's, without its warning for a zero volume)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(mesh.volume)


def repair_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, Repair]:
    """A closed solid from a non-watertight `mesh` and the repair that made it (see the
    module docstring). Raises ObjectError when the mesh has no volume to repair to."""
    filled = fill_holes(mesh)
    if filled is not None:
        closed, n_holes, n_added = filled
        return closed, Repair("holes filled", f"{n_holes} holes closed by {n_added} faces")
    depth = convex_depth(mesh)
    if depth <= CONVEX_DEPTH_TOL:
        hull = convex_hull(mesh)
        return hull, Repair(
            "convex hull",
            f"the holes could not be filled; nearly convex (deepest vertex "
            f"{100 * depth:.1f} % of the size inside its hull)",
        )
    remeshed, cell = voxel_remesh(mesh)
    return remeshed, Repair(
        "voxel remesh",
        f"the holes could not be filled; non-convex, remeshed on {1000 * cell:.2g} mm cells "
        f"({len(remeshed.faces)} faces)",
    )


def fill_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int, int] | None:
    """(closed mesh, holes, faces added) with every boundary loop capped, or None when the
    boundary does not split into loops or the result is not a solid.

    Boundary edges are taken in their faces' direction; capping a loop with triangles of
    the opposite direction keeps the winding consistent. A vertex where two holes touch
    (two faces meeting only there) starts two loops, each capped on its own.
    """
    m = mesh.copy()
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
    faces = np.asarray(m.faces)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    open_rows = trimesh.grouping.group_rows(np.sort(directed, axis=1), require_count=1)
    edges = directed[open_rows]
    if len(edges) == 0:
        return None
    out_v, out_n = np.unique(edges[:, 0], return_counts=True)
    in_v, in_n = np.unique(edges[:, 1], return_counts=True)
    if not (np.array_equal(out_v, in_v) and np.array_equal(out_n, in_n)):
        return None  # a boundary edge of two faces' direction: not loops (bad winding)
    following: dict[int, list[int]] = {}
    for a, b in edges.tolist():
        following.setdefault(a, []).append(b)
    vertices = [np.asarray(m.vertices, dtype=float)]
    n_v = len(vertices[0])
    new_faces, n_holes = [], 0
    loops = _simple_loops(following)
    if loops is None:
        return None
    for loop in loops:
        n_holes += 1
        if len(loop) == 3:
            new_faces.append([loop[2], loop[1], loop[0]])
            continue
        centre = vertices[0][loop].mean(axis=0)
        vertices.append(centre[None])
        c = n_v
        n_v += 1
        for a, b in zip(loop, loop[1:] + loop[:1], strict=True):
            new_faces.append([b, a, c])
    closed = trimesh.Trimesh(
        np.concatenate(vertices), np.concatenate([faces, np.array(new_faces)]), process=True
    )
    closed = _without_flat_bodies(closed)
    fix_normals(closed)
    if not is_solid(closed):
        return None
    return closed, n_holes, len(new_faces)


def _without_flat_bodies(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh without its connected parts of no volume (an island face left between
    holes gets capped from below: a two-sided triangle inside the filled hole)."""
    parts = trimesh.graph.connected_components(
        mesh.face_adjacency, min_len=1, nodes=np.arange(len(mesh.faces)), engine="scipy"
    )
    if len(parts) < 2:
        return mesh
    tri = np.asarray(mesh.triangles, dtype=float)
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    diagonal = float(np.linalg.norm(mesh.extents))
    keep = [p for p in parts if abs(signed[p].sum()) > VOLUME_TOL * diagonal**3]
    if not keep:
        return mesh
    kept = trimesh.Trimesh(mesh.vertices, mesh.faces[np.concatenate(keep)], process=True)
    kept.remove_unreferenced_vertices()
    return kept


def _simple_loops(following: dict[int, list[int]]) -> list[list[int]] | None:
    """Split directed boundary edges (vertex -> ends) into simple loops: a walk that comes
    back to a vertex it passed cuts off the loop from there. None when a walk gets stuck
    (a vertex with more boundary edges in than out: not a boundary of loops)."""
    loops = []
    while following:
        path = [next(iter(following))]
        where = {path[0]: 0}
        while path:
            if path[-1] not in following:
                return None
            v = _take(following, path[-1])
            if v not in where:
                where[v] = len(path)
                path.append(v)
                continue
            i = where[v]  # back at a vertex of the path: cut off the loop from it
            loops.append(path[i:])
            for u in path[i + 1 :]:
                del where[u]
            del path[i + 1 :]
            if i == 0 and v not in following:
                path = []  # the walk is back at its start with nothing left there
    return loops


def _take(following: dict[int, list[int]], v: int) -> int:
    """Pop one boundary edge leaving vertex v; its end."""
    ends = following[v]
    w = ends.pop()
    if not ends:
        del following[v]
    return w


def convex_hull(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The convex hull of the mesh's vertices; ObjectError when they span no volume."""
    try:
        hull = trimesh.convex.convex_hull(np.asarray(mesh.vertices, dtype=float))
    except Exception as exc:  # qhull: coplanar or too few points
        raise ObjectError(f"its vertices span no volume ({exc.__class__.__name__})") from None
    fix_normals(hull)
    if not is_solid(hull):
        raise ObjectError("its vertices span no volume")
    return hull


def convex_depth(mesh: trimesh.Trimesh) -> float:
    """Deepest vertex inside the convex hull (distance to the hull's surface) over the
    hull's largest extent [-], over the vertices and `DEPTH_SAMPLES` points spread over the
    faces by area (seeded: the same mesh gives the same answer); 0 for a convex mesh, inf
    when the vertices span no volume."""
    try:
        hull = convex_hull(mesh)
    except ObjectError:
        return math.inf
    n = np.asarray(hull.face_normals, dtype=float)
    offset = np.einsum("ij,ij->i", n, np.asarray(hull.triangles)[:, 0])
    samples, _ = trimesh.sample.sample_surface(mesh, DEPTH_SAMPLES, seed=0)
    v = np.concatenate([np.asarray(mesh.vertices, dtype=float), samples])
    depth = (offset[None, :] - v @ n.T).min(axis=1)  # distance to the nearest facet plane
    return float(max(depth.max(), 0.0) / np.max(hull.extents))


def winding_numbers(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Generalised winding numbers `(M,)` of `points (M, 3)` [m] (Jacobson et al. 2013):
    sum over faces of the signed solid angle (Van Oosterom and Strackee 1983) / (4 pi)."""
    tri = np.ascontiguousarray(mesh.triangles, dtype=float)
    return _winding_numbers(np.ascontiguousarray(points, dtype=float), tri)


@njit(cache=True)
def _winding_numbers(points, tri):
    out = np.zeros(points.shape[0])
    for m in range(points.shape[0]):
        px, py, pz = points[m, 0], points[m, 1], points[m, 2]
        total = 0.0
        for f in range(tri.shape[0]):
            ax, ay, az = tri[f, 0, 0] - px, tri[f, 0, 1] - py, tri[f, 0, 2] - pz
            bx, by, bz = tri[f, 1, 0] - px, tri[f, 1, 1] - py, tri[f, 1, 2] - pz
            cx, cy, cz = tri[f, 2, 0] - px, tri[f, 2, 1] - py, tri[f, 2, 2] - pz
            la = math.sqrt(ax * ax + ay * ay + az * az)
            lb = math.sqrt(bx * bx + by * by + bz * bz)
            lc = math.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            den = (
                la * lb * lc
                + (ax * bx + ay * by + az * bz) * lc
                + (bx * cx + by * cy + bz * cz) * la
                + (cx * ax + cy * ay + cz * az) * lb
            )
            total += 2.0 * math.atan2(det, den)
        out[m] = total / (4.0 * math.pi)
    return out


# The six Kuhn tetrahedra of a unit cell (corner index = x + 2 y + 4 z): for every order of
# the axes, the path 0 -> +e_a -> +e_b -> +e_c = 7. Neighbouring cells split their shared
# faces alike, so the tetrahedra form one conforming triangulation of the grid.
_KUHN = np.array(
    [[0, 1 << a, (1 << a) | (1 << b), 7] for a, b, _ in itertools.permutations(range(3))]
)
_TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def _tet_cases() -> list[list[tuple[int, int, int]]]:
    """Per inside-pattern (bit i: tetrahedron vertex i inside) the triangles, as tet edges."""
    edge_of = {tuple(e): k for k, e in enumerate(_TET_EDGES.tolist())}

    def e(i: int, j: int) -> int:
        return edge_of[(min(i, j), max(i, j))]

    cases = []
    for pattern in range(16):
        inside = [i for i in range(4) if pattern >> i & 1]
        outside = [i for i in range(4) if not pattern >> i & 1]
        if len(inside) in (0, 4):
            cases.append([])
        elif len(inside) in (1, 3):
            lone, others = (inside[0], outside) if len(inside) == 1 else (outside[0], inside)
            cases.append([tuple(e(lone, o) for o in others)])
        else:
            (a, b), (c, d) = inside, outside
            cases.append([(e(a, c), e(a, d), e(b, d)), (e(a, c), e(b, d), e(b, c))])
    return cases


_CASES = _tet_cases()


def marching_tetrahedra(
    values: np.ndarray, origin: np.ndarray, cell: float, level: float
) -> trimesh.Trimesh:
    """The closed surface where the grid field `values (nx, ny, nz)` (nodes at origin +
    cell * index [m]) crosses `level`, wound outward (towards values below `level`).

    Nodes within `NUDGE` x (field range / cells along the longest side) of `level` are
    moved that far below it first: no node then lies on the level set, which makes the
    surface a 2-manifold (and no triangle degenerate).
    """
    nx, ny, nz = values.shape
    nudge = NUDGE * float(np.ptp(values)) / max(values.shape)
    values = np.where(np.abs(values - level) < nudge, level - nudge, values)
    idx = np.arange(nx * ny * nz).reshape(nx, ny, nz)
    base = idx[:-1, :-1, :-1].reshape(-1)
    corner = np.array([(c & 1) * ny * nz + (c >> 1 & 1) * nz + (c >> 2 & 1) for c in range(8)])
    flat = values.reshape(-1)
    nodes = (base[:, None] + corner[None, :])[:, _KUHN].reshape(-1, 4)  # (cells*6, 4)
    inside = flat[nodes] > level
    pattern = (inside * (1 << np.arange(4))).sum(axis=1)
    keep = (pattern > 0) & (pattern < 15)
    nodes, pattern = nodes[keep], pattern[keep]
    tri_edges, tri_tet = [], []
    for p in range(1, 15):
        rows = np.flatnonzero(pattern == p)
        for t in _CASES[p]:
            tri_edges.append(np.broadcast_to(np.array(t), (len(rows), 3)))
            tri_tet.append(rows)
    tri_edges = np.concatenate(tri_edges)
    tri_tet = np.concatenate(tri_tet)
    ends = nodes[tri_tet[:, None, None], _TET_EDGES[tri_edges]]  # (T, 3, 2) node pairs
    ends = np.sort(ends, axis=2)
    keys, inverse = np.unique(ends.reshape(-1, 2), axis=0, return_inverse=True)
    ijk = np.stack(np.unravel_index(keys, values.shape), axis=-1).astype(float)  # (E, 2, 3)
    f0, f1 = flat[keys[:, 0]], flat[keys[:, 1]]
    t = ((level - f0) / (f1 - f0))[:, None]
    points = origin + cell * (ijk[:, 0] + t * (ijk[:, 1] - ijk[:, 0]))
    faces = inverse.reshape(-1, 3)
    # Orient every triangle to face from the inside nodes of its tetrahedron to the outside.
    tet = nodes[tri_tet]
    tet_p = np.stack(np.unravel_index(tet, values.shape), axis=-1).astype(float)
    tet_in = inside[keep][tri_tet]
    n_in = tet_in.sum(axis=1, keepdims=True)
    out_dir = (tet_p * ~tet_in[..., None]).sum(axis=1) / (4 - n_in) - (
        tet_p * tet_in[..., None]
    ).sum(axis=1) / n_in
    tri = points[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, out_dir) < 0.0
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(points, faces, process=False)  # vertices are unique already


def voxel_remesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, float]:
    """(closed remesh, cell [m]): the 1/2 level set of the generalised winding number on a
    grid (module docstring). ObjectError when it encloses nothing."""
    lo, hi = np.asarray(mesh.bounds, dtype=float)
    size = float(np.max(hi - lo))
    if not size > 0.0:
        raise ObjectError("it has no extent")
    cells = REMESH_CELLS
    aspect = float(np.prod(np.maximum((hi - lo) / size, 1.0 / REMESH_CELLS)))
    while cells > REMESH_MIN_CELLS and aspect * (cells + 3) ** 3 * len(mesh.faces) > REMESH_WORK:
        cells -= 2
    cell = size / cells
    origin = lo - 1.5 * cell  # one empty node layer beyond the bounds on every side
    shape = np.ceil((hi - lo) / cell).astype(int) + 4
    axes = [origin[i] + cell * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    w = winding_numbers(mesh, grid).reshape(shape)
    if not np.any(w > 0.5):
        raise ObjectError("it encloses no volume at the remesh resolution")
    remeshed = marching_tetrahedra(w, origin, cell, 0.5)
    fix_normals(remeshed)
    if not is_solid(remeshed):
        raise ObjectError("its voxel remesh is not a closed solid")
    return remeshed, cell


def check_solid(mesh: trimesh.Trimesh, where: str) -> None:
    """ObjectError unless `mesh` is a closed, consistently wound solid whose volume is at
    least `VOLUME_TOL` times the cube of its bounding-box diagonal (not flat)."""
    if not mesh.is_winding_consistent or not mesh.is_watertight:
        raise ObjectError(f"object mesh {where} has inconsistent face winding")
    diagonal = float(np.linalg.norm(mesh.extents))
    if not volume(mesh) > VOLUME_TOL * diagonal**3:
        raise ObjectError(
            f"object mesh {where} is degenerate: volume {volume(mesh):.3g} m^3 for a "
            f"{diagonal:.3g} m bounding-box diagonal (flat or inside out)"
        )
