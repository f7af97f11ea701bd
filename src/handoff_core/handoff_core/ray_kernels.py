"""Rays cast against a triangle mesh, compiled (numba): where each ray first meets the
surface beyond a given distance.

Every face is tested with the Moller-Trumbore intersection (the hit's barycentric
coordinates u, v and its distance t along the ray solved from
o + t d = a + u (b - a) + v (c - a) by Cramer's rule), so a query costs O(F) with no
spatial index to build: on the meshes planned here (12 to a few thousand faces) a
batch of a few hundred rays takes about a millisecond, where trimesh's rtree-backed
caster took 30-100 ms on the 1,280-face sphere (its per-ray Python work dominates), and
there is no index that a fork could leave stale (`contact_margin.process_copy`).

A hit on an edge or a vertex is kept when its barycentric coordinates are within
`EDGE_TOLERANCE` of the triangle, so a ray through a shared edge hits both faces; the
nearer one (the lower face index on a tie) is returned. Lengths in metres; the
directions need not be unit (t is then in units of |d|).
"""

from __future__ import annotations

import numpy as np
from numba import njit

EDGE_TOLERANCE = 1e-12
"""Slack of the barycentric tests [-]: a hit this far outside a face still counts."""
PARALLEL = 1e-18
"""|det| below which a ray counts as parallel to a face's plane [m^2 per unit of d]."""


def triangle_arrays(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corner a and edges b - a, c - a `(F, 3)` each of the triangles `(F, 3, 3)`."""
    tri = np.ascontiguousarray(triangles, dtype=float)
    return tri[:, 0].copy(), tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]


@njit(cache=True)
def first_hits(origins, directions, a, ab, ac, t_min):
    """For rays o + t d (origins, directions `(n, 3)`): the smallest t > t_min at which
    each meets a face `(a, ab, ac)` of `triangle_arrays`, and that face's index;
    (inf, -1) for a ray that meets none. Returns (t `(n,)`, face `(n,)` int64)."""
    n, nf = origins.shape[0], a.shape[0]
    t_hit = np.full(n, np.inf)
    face = np.full(n, -1, dtype=np.int64)
    for r in range(n):
        ox, oy, oz = origins[r, 0], origins[r, 1], origins[r, 2]
        dx, dy, dz = directions[r, 0], directions[r, 1], directions[r, 2]
        best, best_face = np.inf, -1
        for f in range(nf):
            e1x, e1y, e1z = ab[f, 0], ab[f, 1], ab[f, 2]
            e2x, e2y, e2z = ac[f, 0], ac[f, 1], ac[f, 2]
            px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
            det = e1x * px + e1y * py + e1z * pz
            if abs(det) < PARALLEL:
                continue
            inv = 1.0 / det
            sx, sy, sz = ox - a[f, 0], oy - a[f, 1], oz - a[f, 2]
            u = (sx * px + sy * py + sz * pz) * inv
            if u < -EDGE_TOLERANCE or u > 1.0 + EDGE_TOLERANCE:
                continue
            qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < -EDGE_TOLERANCE or u + v > 1.0 + EDGE_TOLERANCE:
                continue
            t = (e2x * qx + e2y * qy + e2z * qz) * inv
            if t > t_min and t < best:
                best, best_face = t, f
        t_hit[r], face[r] = best, best_face
    return t_hit, face


def warm() -> None:
    """Compile `first_hits` into numba's cache."""
    tri = triangle_arrays(np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]))
    first_hits(np.array([[0.2, 0.2, 1.0]]), np.array([[0.0, 0.0, -1.0]]), *tri, 0.0)
