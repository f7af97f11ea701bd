"""Batched rigid-transform helpers (Drake monogram notation, ROS [x, y, z, w] quaternions).

Poses are 4x4 homogeneous matrices `X_AB`; batches carry the batch axes first,
so `X_AB` of N poses is `(N, 4, 4)` and points are `(..., 3)`.
"""

from __future__ import annotations

import math

import numpy as np


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: rotation vectors `(..., 3)` [rad] to matrices `(..., 3, 3)`."""
    rotvec = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    small = theta < 1e-12
    safe = np.where(small, 1.0, theta)
    k = rotvec / safe[..., 0]
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    K = np.stack(
        [
            np.stack([zero, -kz, ky], axis=-1),
            np.stack([kz, zero, -kx], axis=-1),
            np.stack([-ky, kx, zero], axis=-1),
        ],
        axis=-2,
    )
    eye = np.broadcast_to(np.eye(3), K.shape)
    s = np.sin(safe)
    c = np.cos(safe)
    R = eye + s * K + (1.0 - c) * (K @ K)
    return np.where(small, eye, R)


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternions `(..., 4)` as [x, y, z, w] to rotation matrices `(..., 3, 3)`."""
    q = np.asarray(q_xyzw, dtype=float)
    if q.shape == (4,):
        return _quat_to_matrix_one(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    rows = _rotation_rows(q[..., 0], q[..., 1], q[..., 2], q[..., 3])
    return np.stack([np.stack(row, -1) for row in rows], axis=-2)


def _quat_to_matrix_one(q: np.ndarray) -> np.ndarray:
    """`quat_to_matrix` of one quaternion in Python floats: the same operations in the same
    order (the norm's sum of squares as numpy sums four numbers), so the same bits, at a
    tenth of the time (the simulator reads two poses a step)."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(((x * x + y * y) + z * z) + w * w)
    return np.array(_rotation_rows(x / n, y / n, z / n, w / n))


def _rotation_rows(x, y, z, w) -> list[list]:
    """The rows of the rotation of the unit quaternion (x, y, z, w): floats or arrays."""
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices `(..., 3, 3)` to unit quaternions `(..., 4)` [x, y, z, w], w >= 0."""
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        return _one_matrix_to_quat(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    cands = np.stack(
        [
            np.stack(
                [
                    R[..., 2, 1] - R[..., 1, 2],
                    R[..., 0, 2] - R[..., 2, 0],
                    R[..., 1, 0] - R[..., 0, 1],
                    1 + trace,
                ],
                -1,
            ),
            np.stack(
                [
                    1 + m00 - m11 - m22,
                    R[..., 0, 1] + R[..., 1, 0],
                    R[..., 0, 2] + R[..., 2, 0],
                    R[..., 2, 1] - R[..., 1, 2],
                ],
                -1,
            ),
            np.stack(
                [
                    R[..., 0, 1] + R[..., 1, 0],
                    1 + m11 - m00 - m22,
                    R[..., 1, 2] + R[..., 2, 1],
                    R[..., 0, 2] - R[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    R[..., 0, 2] + R[..., 2, 0],
                    R[..., 1, 2] + R[..., 2, 1],
                    1 + m22 - m00 - m11,
                    R[..., 1, 0] - R[..., 0, 1],
                ],
                -1,
            ),
        ],
        axis=-2,
    )  # (..., 4 candidates, 4)
    pick = np.argmax(np.stack([trace, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def _one_matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """`matrix_to_quat` of one (3, 3) matrix in Python floats: a twentieth of the time of
    the array version (a 50 Hz pose stream converts one at a time), the same choice of
    candidate; the result within an ulp of it."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    trace = m00 + m11 + m22
    pick = max(range(4), key=(trace, m00, m11, m22).__getitem__)  # the first of ties
    if pick == 0:
        q = (m21 - m12, m02 - m20, m10 - m01, 1 + trace)
    elif pick == 1:
        q = (1 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12)
    elif pick == 2:
        q = (m01 + m10, 1 + m11 - m00 - m22, m12 + m21, m02 - m20)
    else:
        q = (m02 + m20, m12 + m21, 1 + m22 - m00 - m11, m10 - m01)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] / norm < 0 else 1.0
    return np.array([sign * v / norm for v in q])


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Assemble `X` `(..., 4, 4)` from rotation `(..., 3, 3)` and translation `(..., 3)`."""
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros((*shape, 4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def pose_from_quat(p: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """`X` from a position [m] and a quaternion [x, y, z, w]."""
    return make_pose(quat_to_matrix(q_xyzw), p)


def invert_pose(X_AB: np.ndarray) -> np.ndarray:
    """`X_BA` from `X_AB` `(..., 4, 4)`."""
    R = X_AB[..., :3, :3]
    p = X_AB[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, p))


def transform_points(X_AB: np.ndarray, p_BQ: np.ndarray) -> np.ndarray:
    """`p_AQ = X_AB p_BQ`; `X_AB` `(..., 4, 4)` broadcast against points `(..., M, 3)`."""
    p_BQ = np.asarray(p_BQ, dtype=float)
    if p_BQ.ndim == 1:
        return X_AB[..., :3, :3] @ p_BQ + X_AB[..., :3, 3]
    return p_BQ @ np.swapaxes(X_AB[..., :3, :3], -1, -2) + X_AB[..., None, :3, 3]


def rotate_vectors(X_AB: np.ndarray, v_B: np.ndarray) -> np.ndarray:
    """Rotate free vectors `(..., M, 3)` by the rotation part of `X_AB` `(..., 4, 4)`."""
    v_B = np.asarray(v_B, dtype=float)
    if v_B.ndim == 1:
        return X_AB[..., :3, :3] @ v_B
    return v_B @ np.swapaxes(X_AB[..., :3, :3], -1, -2)


def angle_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle [rad] in [0, pi] between vectors `(..., 3)`, robust near 0 and pi.

    atan2(|u x v|, u . v), with the cross product written out per component
    (np.cross costs more than the arithmetic on the small arrays of the annealer).
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), ux * vx + uy * vy + uz * vz)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] `(..., 3)` to rotation `(..., 3, 3)`: R = Rz(y) Ry(p) Rx(r)."""
    rpy = np.asarray(rpy, dtype=float)
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        axis=-2,
    )


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Rotation `(3, 3)` to URDF roll-pitch-yaw [rad] (inverse of `rpy_to_matrix`)."""
    R = np.asarray(R, dtype=float)
    sp = -R[2, 0]
    if abs(sp) < 1.0 - 1e-9:
        return np.array([math.atan2(R[2, 1], R[2, 2]), math.asin(sp), math.atan2(R[1, 0], R[0, 0])])
    pitch = math.copysign(math.pi / 2, sp)  # gimbal lock: put everything in yaw
    return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])


def pose_from_xyz_rpy(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """X (4, 4) from a translation [m] and URDF roll-pitch-yaw [rad]."""
    return make_pose(rpy_to_matrix(rpy), np.asarray(xyz, dtype=float))
