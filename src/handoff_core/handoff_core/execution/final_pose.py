"""The final pose of a handoff: where the object is set down, and when it is there.

`final_pose_on_table` puts the scene's final pose (`final.X_WO`) on the table for any
object: xy and orientation kept, the lowest vertex on the table top.

A cube turned by 90 deg about any face normal is the same cube at the same place: the
final pose of a handoff is reached when the object is there up to such a rotation (its
`object_symmetry.symmetries`); a ball at any rotation (`object_symmetry.is_round`).
"""

from __future__ import annotations

import numpy as np

from handoff_core.object_symmetry import axis_rotations, symmetries
from handoff_core.scene import Scene
from handoff_core.transforms import make_pose


def final_pose_on_table(scene: Scene, X_WO: np.ndarray, vertices_O: np.ndarray) -> np.ndarray:
    """X_WO with its height changed so the object's lowest vertex touches the table top.

    vertices_O (V, 3) [m] in the object frame; xy and orientation are kept.
    """
    R = np.asarray(X_WO, dtype=float)[:3, :3]
    z_min = float(np.min((np.asarray(vertices_O) @ R.T)[:, 2]))
    return make_pose(R, np.array([X_WO[0, 3], X_WO[1, 3], scene.table.top_height - z_min]))


__all__ = [
    "axis_rotations",
    "equivalent_poses",
    "final_pose_on_table",
    "pose_error",
    "symmetries",
]


def equivalent_poses(X_WO: np.ndarray, rotations: list[np.ndarray]) -> list[np.ndarray]:
    """X_WO S for every symmetry S (as a pose about O): the same object, the same place."""
    out = []
    for R in rotations:
        S = np.eye(4)
        S[:3, :3] = R
        out.append(np.asarray(X_WO, dtype=float) @ S)
    return out


def pose_error(
    X_A: np.ndarray,
    X_B: np.ndarray,
    rotations: list[np.ndarray] | None = None,
    any_rotation: bool = False,
) -> tuple[float, float]:
    """(|p_A - p_B| [m], smallest angle of R_A^T R_B S over the symmetries S [rad]); the
    angle is 0 with `any_rotation` (a round object, `object_symmetry.is_round`)."""
    e_p = float(np.linalg.norm(X_A[:3, 3] - X_B[:3, 3]))
    if any_rotation:
        return e_p, 0.0
    R = np.asarray(X_A, dtype=float)[:3, :3].T @ np.asarray(X_B, dtype=float)[:3, :3]
    angles = [
        float(np.arccos(np.clip((np.trace(R @ S) - 1.0) / 2.0, -1.0, 1.0)))
        for S in (rotations or [np.eye(3)])
    ]
    return e_p, min(angles)
