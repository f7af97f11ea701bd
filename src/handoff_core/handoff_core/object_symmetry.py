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
"""

from __future__ import annotations

import itertools

import numpy as np

from handoff_core.objects import GraspObject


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
