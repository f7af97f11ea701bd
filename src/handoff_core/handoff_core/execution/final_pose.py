"""The final pose of a handoff: where the object is set down, and when it is there.

`final_pose_on_table` puts the scene's final pose (`final.X_WO`) on the table for any
object: xy and orientation kept, the lowest vertex on the table top.

A cube turned by 90 deg about any face normal is the same cube at the same place: the
final pose of a handoff is reached when the object is there up to such a rotation. The
candidates are the 24 proper rotations that permute the axes of the object frame O (with
signs), R = P with P a signed permutation matrix, det P = +1; R is a symmetry when it
maps the mesh's vertex set onto itself, every R p_OV within `tolerance` [m] of a vertex
(O is at the bounding-box centre, so rotations about it keep the object in place). The
Table 5.1 cube has all 24; a box with three different sides the 4 half turns; the
n-gon prisms (cylinders) those of their n-gon that are axis turns; the icosphere the 4
half turns its mesh has; a generic mesh only the identity.
"""

from __future__ import annotations

import itertools

import numpy as np

from handoff_core.objects import GraspObject
from handoff_core.scene import Scene
from handoff_core.transforms import make_pose


def final_pose_on_table(scene: Scene, X_WO: np.ndarray, vertices_O: np.ndarray) -> np.ndarray:
    """X_WO with its height changed so the object's lowest vertex touches the table top.

    vertices_O (V, 3) [m] in the object frame; xy and orientation are kept.
    """
    R = np.asarray(X_WO, dtype=float)[:3, :3]
    z_min = float(np.min((np.asarray(vertices_O) @ R.T)[:, 2]))
    return make_pose(R, np.array([X_WO[0, 3], X_WO[1, 3], scene.table.top_height - z_min]))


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
    """Rotations R (3, 3) among `axis_rotations` with R V = V for the vertex set V of obj."""
    V = np.asarray(obj.vertices, dtype=float)
    out = []
    for R in axis_rotations():
        W = V @ R.T
        d2 = ((W[:, None, :] - V[None, :, :]) ** 2).sum(axis=-1).min(axis=1)
        if np.all(d2 <= tolerance**2):
            out.append(R)
    return out


def equivalent_poses(X_WO: np.ndarray, rotations: list[np.ndarray]) -> list[np.ndarray]:
    """X_WO S for every symmetry S (as a pose about O): the same object, the same place."""
    out = []
    for R in rotations:
        S = np.eye(4)
        S[:3, :3] = R
        out.append(np.asarray(X_WO, dtype=float) @ S)
    return out


def pose_error(
    X_A: np.ndarray, X_B: np.ndarray, rotations: list[np.ndarray] | None = None
) -> tuple[float, float]:
    """(|p_A - p_B| [m], smallest angle of R_A^T R_B S over the symmetries S [rad])."""
    R = np.asarray(X_A, dtype=float)[:3, :3].T @ np.asarray(X_B, dtype=float)[:3, :3]
    angles = [
        float(np.arccos(np.clip((np.trace(R @ S) - 1.0) / 2.0, -1.0, 1.0)))
        for S in (rotations or [np.eye(3)])
    ]
    return float(np.linalg.norm(X_A[:3, 3] - X_B[:3, 3])), min(angles)
