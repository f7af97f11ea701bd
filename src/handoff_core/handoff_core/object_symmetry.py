"""The rotations that leave an object where it is: its symmetries among the axis turns.

A cube turned by 90 deg about any face normal is the same cube at the same place. The
candidates are the 24 proper rotations that permute the axes of the object frame O (with
signs), R = P with P a signed permutation matrix, det P = +1; R is a symmetry when it
maps the mesh's vertex set onto itself, every R p_OV within `tolerance` [m] of a vertex
(O is at the bounding-box centre, so rotations about it keep the object in place). The
Table 5.1 cube has all 24; a box with three different sides the 4 half turns; the
n-gon prisms (cylinders) those of their n-gon that are axis turns (8 for Table 5.1's);
the icosphere the 12 its mesh has; a generic mesh only the identity. The executive's final pose
(`execution.final_pose`) and the receiver's place check (`place_clearance`) use them.

A ball is the same ball at the same place whatever its orientation: `is_round` finds a
mesh whose vertices all lie on one sphere about O and whose faces are small enough to
follow it (the Table 5.1 sphere, any finely tessellated ball; a box's corners lie on one
sphere too, its faces do not).
Every rotation is then a symmetry, which no finite list holds: its final pose is reached
at any orientation, and it may be set down resting on any point of its surface, so
`round_directions` samples the directions of world up in O it may rest with (a
Fibonacci lattice, the nearest of two neighbours about 25 deg apart for 64).
"""

from __future__ import annotations

import itertools

import numpy as np

from handoff_core.objects import GraspObject

ROUND_TOLERANCE = 1e-5
"""[m] how far from one sphere about O a round object's vertices may lie (`is_round`)."""
ROUND_FACETING = 0.01
"""How far inside that sphere a round object's face centroids may lie, a fraction of its
radius (a level-3 icosphere's: 0.3 %; a cube's: 42 %)."""
ROUND_DIRECTIONS = 64
"""Resting directions sampled for a round object (`round_directions`)."""


def axis_rotations() -> list[np.ndarray]:
    """The 24 proper signed-permutation rotations (3, 3), the identity first."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            R = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs, strict=True)):
                R[row, col] = sign
            if np.linalg.det(R) > 0:
                out.append(R)
    out.sort(key=lambda R: -np.trace(R))  # identity (trace 3) first
    return out


def symmetries(obj: GraspObject, tolerance: float = 1e-5) -> list[np.ndarray]:
    """Rotations R (3, 3) among `axis_rotations` with R V = V for the vertex set V of obj:
    each rotated vertex within `tolerance` [m] of a vertex, by the object's nearest-vertex
    query (`GraspObject.nearest_vertex_distances`, a k-d tree on larger meshes)."""
    V = np.asarray(obj.vertices, dtype=float)
    return [
        R
        for R in axis_rotations()
        if np.all(obj.nearest_vertex_distances(V @ R.T, 1)[:, 0] <= tolerance)
    ]


def is_round(obj: GraspObject, tolerance: float = ROUND_TOLERANCE) -> bool:
    """Whether obj is a ball, symmetric under every rotation: every vertex within
    `tolerance` [m] of one sphere about O (their distances from O span at most
    2 `tolerance`), and every face centroid within ROUND_FACETING of its radius of it."""
    V = np.asarray(obj.vertices, dtype=float)
    r = np.linalg.norm(V, axis=1)
    if not r.size or float(r.max() - r.min()) > 2.0 * tolerance:
        return False
    centroids = np.asarray(obj.mesh.triangles_center, dtype=float)
    depth = r.mean() - np.linalg.norm(centroids, axis=1)
    return bool(np.all(depth <= ROUND_FACETING * r.mean()))


def round_directions(n: int = ROUND_DIRECTIONS) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (a Fibonacci lattice: z evenly
    spaced in (-1, 1), longitudes by the golden angle), +z and -z nearest the ends."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) of least angle with R a = b, a and b unit vectors (3,)
    (Rodrigues' formula; a half turn about an axis normal to a when b = -a)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)
