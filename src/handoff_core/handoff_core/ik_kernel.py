"""Compiled inverse kinematics of a serial revolute arm (numba), thesis §3.2.2.

The same Levenberg-Marquardt descent as `arm.ArmModel` does with Pinocchio (its module
docstring), in one compiled call per query (all its starts) instead of about ten Pinocchio and numpy
calls per iteration. The chain is read once from the Pinocchio model (`IkChain.from_model`):
per joint i its placement in its parent X_PJi (4, 4) and its unit axis a_i in its own
frame, and the tip T's placement X_JnT in the last joint. Then, with every quantity as
Pinocchio defines it:

- forward kinematics X_BJi = X_BJ(i-1) X_PJi Rot(a_i, q_i), X_BT = X_BJn X_JnT;
- the tip Jacobian in the tip frame (Pinocchio's LOCAL), column i
  [R_BT^T (w_i x (p_BT - p_BJi)); R_BT^T w_i] with w_i = R_BJi a_i;
- the error e = log6(X_BT^-1 X_BT*) ([v; w], Pinocchio's order) and its Jacobian
  Jlog6 (the SE(3) log's, in closed form), Je = Jlog6(X_BT*^-1 X_BT) J.

The step solves the damped normal equations (Je Je^T + lambda I) y = e, symmetric
positive definite for lambda > 0, by Cholesky (`_normal_factor`, `_normal_step`; the
reference uses `np.linalg.solve`'s LU), and every product is a loop of this module with a
fixed summation order: no BLAS or LAPACK call (numba's `@` and `np.linalg` call them even
on 3x3 arrays), so a descent's result is a function of its inputs alone, bit for bit the
same in every process whatever its BLAS threads (tests/core/test_ik_kernel.py runs it in
two processes), and the loops are cheaper than the calls on these sizes.

`solve_starts` draws the random starts from the caller's numpy Generator as
`ArmModel`'s Pinocchio path does (numba's Generator shares its state), so both
implementations take the same starts; the scratch arrays of a descent are allocated
once per query (`_workspace`), not in each iteration; tests/core/test_ik_kernel.py
checks the pieces against Pinocchio (log6, Jlog6, the frame Jacobian) and whole solves
against the reference.

Lengths in metres, angles in radians.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

_AXES = {"RX": (1.0, 0.0, 0.0), "RY": (0.0, 1.0, 0.0), "RZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class IkChain:
    """A serial revolute chain: X_PJ (n, 4, 4) joint placements, axes (n, 3), X_JT (4, 4)."""

    X_PJ: np.ndarray
    axes: np.ndarray
    X_JT: np.ndarray

    @classmethod
    def from_model(cls, model, tip_id: int) -> IkChain | None:
        """The chain of a Pinocchio model whose joints 1..n form one serial chain of
        revolute joints ending at the tip frame's joint; None for any other model (the
        Pinocchio implementation then serves)."""
        n = model.njoints - 1
        if n == 0 or model.frames[tip_id].parentJoint != n:
            return None
        X_PJ, axes = np.zeros((n, 4, 4)), np.zeros((n, 3))
        for i in range(1, n + 1):
            if model.parents[i] != i - 1:
                return None
            joint = model.joints[i]
            kind = joint.shortname().replace("JointModel", "")
            if kind in _AXES:
                axis = np.array(_AXES[kind])
            elif kind == "RevoluteUnaligned":
                axis = np.array(joint.extract().axis, dtype=float)
            else:
                return None
            X_PJ[i - 1] = model.jointPlacements[i].homogeneous
            axes[i - 1] = axis / np.linalg.norm(axis)
        return cls(X_PJ, axes, np.array(model.frames[tip_id].placement.homogeneous))


@njit(cache=True)
def _rotation_into(axis, angle, R):
    """Rot(axis, angle) into the top-left (3, 3) block of `R`, Rodrigues' formula."""
    st, vt = math.sin(angle), 1.0 - math.cos(angle)
    x, y, z = axis[0], axis[1], axis[2]
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - vt * (y * y + z * z), vt * x * y - st * z, vt * x * z + st * y
    R[1, 0], R[1, 1], R[1, 2] = vt * x * y + st * z, 1.0 - vt * (x * x + z * z), vt * y * z - st * x
    R[2, 0], R[2, 1], R[2, 2] = vt * x * z - st * y, vt * y * z + st * x, 1.0 - vt * (x * x + y * y)


@njit(cache=True)
def _compose_into(X, Y, Z):
    """Z = X Y of two rigid transforms (4, 4), by hand (numba's @ calls BLAS on tiny
    arrays); Z must be neither X nor Y."""
    for i in range(3):
        for j in range(4):
            Z[i, j] = X[i, 0] * Y[0, j] + X[i, 1] * Y[1, j] + X[i, 2] * Y[2, j]
        Z[i, 3] += X[i, 3]
    Z[3, 0], Z[3, 1], Z[3, 2], Z[3, 3] = 0.0, 0.0, 0.0, 1.0


@njit(cache=True)
def _fk_into(X_PJ, axes, X_JT, q, p, w, X, Y, M, X_BT):
    """`chain_fk` into p (n, 3), w (n, 3) and X_BT (4, 4); X, Y, M (4, 4) are scratch.

    Two 4x4 buffers take turns as the running product (no array per joint)."""
    for r in range(4):
        for c in range(4):
            X[r, c] = 1.0 if r == c else 0.0
            M[r, c] = X[r, c]
    for i in range(q.shape[0]):
        _compose_into(X, X_PJ[i], Y)
        for r in range(3):
            p[i, r] = Y[r, 3]
            w[i, r] = Y[r, 0] * axes[i, 0] + Y[r, 1] * axes[i, 1] + Y[r, 2] * axes[i, 2]
        _rotation_into(axes[i], q[i], M)
        _compose_into(Y, M, X)
    _compose_into(X, X_JT, X_BT)


@njit(cache=True)
def chain_fk(X_PJ, axes, X_JT, q):
    """(p_BJ (n, 3) joint origins, w_B (n, 3) joint axes, X_BT (4, 4)) at q (n,)."""
    n = q.shape[0]
    p, w, X_BT = np.zeros((n, 3)), np.zeros((n, 3)), np.empty((4, 4))
    _fk_into(X_PJ, axes, X_JT, q, p, w, np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), X_BT)
    return p, w, X_BT


@njit(cache=True)
def _local_jacobian_into(p, w, X_BT, J):
    """`local_jacobian` into J (6, n)."""
    for i in range(p.shape[0]):
        dx, dy, dz = X_BT[0, 3] - p[i, 0], X_BT[1, 3] - p[i, 1], X_BT[2, 3] - p[i, 2]
        vx = w[i, 1] * dz - w[i, 2] * dy
        vy = w[i, 2] * dx - w[i, 0] * dz
        vz = w[i, 0] * dy - w[i, 1] * dx
        for r in range(3):  # R_BT^T v: the columns of R_BT
            J[r, i] = X_BT[0, r] * vx + X_BT[1, r] * vy + X_BT[2, r] * vz
            J[3 + r, i] = X_BT[0, r] * w[i, 0] + X_BT[1, r] * w[i, 1] + X_BT[2, r] * w[i, 2]


@njit(cache=True)
def local_jacobian(p, w, X_BT):
    """The tip's frame Jacobian (6, n) in the tip frame ([linear; angular])."""
    J = np.zeros((6, p.shape[0]))
    _local_jacobian_into(p, w, X_BT, J)
    return J


@njit(cache=True)
def _dot3(a, b):
    """a . b of two 3-vectors, summed left to right."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _mul_into(A, B, C):
    """C = A B (m, n) of A (m, k) and B (k, n), each entry summed over k in order."""
    m, k, n = A.shape[0], A.shape[1], B.shape[1]
    for i in range(m):
        for j in range(n):
            s = 0.0
            for r in range(k):
                s += A[i, r] * B[r, j]
            C[i, j] = s


@njit(cache=True)
def _rotation_error(X, X_des, R, v):
    """The angle [rad] of R_BT^T R_BT*, the tip's rotation error; R (3, 3) and v (3,)
    are scratch."""
    for i in range(3):
        for j in range(3):
            R[i, j] = X[0, i] * X_des[0, j] + X[1, i] * X_des[1, j] + X[2, i] * X_des[2, j]
    _log3_into(R, v)
    return math.sqrt(_dot3(v, v))


@njit(cache=True)
def _position_error(X, X_des):
    """|p_BT* - p_BT| [m]."""
    dx, dy, dz = X_des[0, 3] - X[0, 3], X_des[1, 3] - X[1, 3], X_des[2, 3] - X[2, 3]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _log3_into(R, out):
    """The rotation vector of R (the top-left 3x3 block of R) into out (3,); returns its
    angle theta [rad] in [0, pi]."""
    c = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    v0, v1, v2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    theta = math.atan2(0.5 * math.sqrt(v0 * v0 + v1 * v1 + v2 * v2), c)  # acos loses digits at pi
    if theta < 1e-4 or math.pi - theta > 1e-3:
        f = 0.5 * (1.0 + theta * theta / 6.0) if theta < 1e-4 else 0.5 * theta / math.sin(theta)
        out[0], out[1], out[2] = f * v0, f * v1, f * v2
        return theta
    # near pi, vee vanishes: the axis from the symmetric part, (R + R^T)/2 = c I + (1 - c) a a^T
    k = 0
    b_kk = (0.5 * (R[0, 0] + R[0, 0]) - c) / (1.0 - c)
    for j in range(1, 3):
        b_jj = (0.5 * (R[j, j] + R[j, j]) - c) / (1.0 - c)
        if b_jj > b_kk:
            k, b_kk = j, b_jj
    norm = math.sqrt(max(b_kk, 1e-300))
    for i in range(3):
        eye = c if i == k else c * 0.0
        out[i] = ((0.5 * (R[i, k] + R[k, i]) - eye) / (1.0 - c)) / norm
    if out[0] * v0 + out[1] * v1 + out[2] * v2 < 0.0:
        out[0], out[1], out[2] = -out[0], -out[1], -out[2]
    out[0], out[1], out[2] = theta * out[0], theta * out[1], theta * out[2]
    return theta


@njit(cache=True)
def _coefficients(theta):
    """alpha, beta, beta'/theta of the SE(3) log's closed forms."""
    t2 = theta * theta
    if theta < 0.1:  # series: the closed forms cancel catastrophically near 0
        t4 = t2 * t2
        beta = 1.0 / 12.0 + t2 / 720.0 + t4 / 30240.0 + t4 * t2 / 1209600.0
        return 1.0 - beta * t2, beta, 1.0 / 360.0 + t2 / 7560.0 + t4 / 201600.0
    st, ct = math.sin(theta), math.cos(theta)
    inv = 1.0 / (2.0 * (1.0 - ct))
    alpha = theta * st * inv
    beta = 1.0 / t2 - st / theta * inv
    beta_dot_over_theta = -2.0 / (t2 * t2) + (1.0 + st / theta) * inv / t2
    return alpha, beta, beta_dot_over_theta


@njit(cache=True)
def _log6_into(X, out, w):
    """`log6` into out (6,); w (3,) is scratch."""
    theta = _log3_into(X, w)
    px, py, pz = X[0, 3], X[1, 3], X[2, 3]
    alpha, beta, _ = _coefficients(theta)
    bd = beta * (w[0] * px + w[1] * py + w[2] * pz)
    # alpha p - (w x p) / 2 + beta (w . p) w, entry by entry
    out[0] = alpha * px - 0.5 * (w[1] * pz - w[2] * py) + bd * w[0]
    out[1] = alpha * py - 0.5 * (w[2] * px - w[0] * pz) + bd * w[1]
    out[2] = alpha * pz - 0.5 * (w[0] * py - w[1] * px) + bd * w[2]
    out[3], out[4], out[5] = w[0], w[1], w[2]


@njit(cache=True)
def log6(X):
    """[v; w] (6,), the twist whose exponential is X (4, 4)."""
    out = np.empty(6)
    _log6_into(X, out, np.empty(3))
    return out


@njit(cache=True)
def _jlog6_into(X, J, A, C, w, p):
    """`jlog6` into J (6, 6), whose lower-left block must hold zeros; A, C (3, 3), w, p (3,)
    are scratch."""
    theta = _log3_into(X, w)
    p[0], p[1], p[2] = X[0, 3], X[1, 3], X[2, 3]
    alpha, beta, bdot = _coefficients(theta)
    wp = _dot3(w, p)
    g = theta * theta * bdot + 2.0 * beta
    bw = bdot * wp
    wpb = wp * beta
    for i in range(3):
        v_i = bw * w[i] - g * p[i]
        for j in range(3):
            eye = 1.0 if i == j else 0.0
            A[i, j] = alpha * eye + beta * (w[i] * w[j]) + 0.5 * _skew_entry(w, i, j)
            C[i, j] = v_i * w[j] + beta * (w[i] * p[j]) + wpb * eye + 0.5 * _skew_entry(p, i, j)
    for i in range(3):
        for j in range(3):
            J[i, j] = A[i, j]
            J[3 + i, 3 + j] = A[i, j]
            acc = 0.0
            for r in range(3):
                acc += C[i, r] * A[r, j]
            J[i, 3 + j] = acc


@njit(cache=True)
def jlog6(X):
    """d log6(X) / d (right perturbation) (6, 6), Pinocchio's Jlog6.

    [[A, C A], [0, A]] with A = Jlog3(w) = alpha I + beta w w^T + [w]/2 and
    C = d(V^-1(w) p)/dw = (alpha'/theta) p w^T + [p]/2 + (beta'/theta)(w.p) w w^T
    + beta w p^T + beta (w.p) I, where alpha'/theta = -(theta^2 beta'/theta + 2 beta).
    Entry by entry, in the order of the matrix expressions (the same bits).
    """
    J = np.zeros((6, 6))
    _jlog6_into(X, J, np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3))
    return J


@njit(cache=True)
def _skew_entry(v, i, j):
    """Entry (i, j) of the cross-product matrix [v]_x."""
    if i == j:
        return 0.0
    if i == 0:
        return -v[2] if j == 1 else v[1]
    if i == 1:
        return v[2] if j == 0 else -v[0]
    return -v[1] if j == 0 else v[0]


@njit(cache=True)
def _inverse_into(X, out):
    """out = X^-1 of a rigid transform (4, 4): [R^T, -R^T p]."""
    for i in range(3):
        for j in range(3):
            out[i, j] = X[j, i]
        out[i, 3] = -(X[0, i] * X[0, 3] + X[1, i] * X[1, 3] + X[2, i] * X[2, 3])
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


Workspace = namedtuple(
    "Workspace",
    "p w X Y M X_BT Xinv iMd dMi err J Jl Je A C v3 p3 L y pull projected correction dq Jp",
)
"""The scratch arrays of one descent (`_workspace`): the forward kinematics' (p, w, X, Y,
M, X_BT), the task's (Xinv, iMd, dMi, err, J, Jl with zeros in its lower-left block, Je;
A, C, v3, p3 of the SE(3) log), the step's (L, y, dq) and the null-space pull's (pull,
projected, Jp; `correction`, the pose correction of `_toward_rest`)."""


@njit(cache=True)
def _workspace(n):
    """The `Workspace` of an n-joint chain: allocated once per `solve_starts` call rather
    than in every iteration, which cost about half of an iteration's time."""
    f4 = np.empty((4, 4))
    return Workspace(
        np.empty((n, 3)), np.empty((n, 3)), f4, f4.copy(), f4.copy(), f4.copy(), f4.copy(),
        f4.copy(), f4.copy(), np.empty(6), np.empty((6, n)), np.zeros((6, 6)), np.empty((6, n)),
        np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((6, 6)),
        np.empty(6), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(6),
    )  # fmt: skip


@njit(cache=True)
def _task(X_PJ, axes, X_JT, q, X_des, ws):
    """err (6,) and Je (6, n) (arrays of the `Workspace` ws), position and rotation errors
    at q (`arm.ArmModel._solve`)."""
    _fk_into(X_PJ, axes, X_JT, q, ws.p, ws.w, ws.X, ws.Y, ws.M, ws.X_BT)
    _inverse_into(ws.X_BT, ws.Xinv)
    _compose_into(ws.Xinv, X_des, ws.iMd)
    _log6_into(ws.iMd, ws.err, ws.v3)
    _inverse_into(ws.iMd, ws.dMi)
    _jlog6_into(ws.dMi, ws.Jl, ws.A, ws.C, ws.v3, ws.p3)
    _local_jacobian_into(ws.p, ws.w, ws.X_BT, ws.J)
    _mul_into(ws.Jl, ws.J, ws.Je)
    err = ws.err
    pe = _position_error(ws.X_BT, X_des)
    re = math.sqrt(err[3] * err[3] + err[4] * err[4] + err[5] * err[5])
    return err, ws.Je, pe, re


@njit(cache=True)
def _normal_factor(Je, damping, L):
    """L (6, 6) lower triangular, L L^T = Je Je^T + damping I (Cholesky), into L.

    The damped normal matrix is symmetric positive definite for damping > 0 (its
    eigenvalues are at least `damping`), so the factorization needs no pivoting; only
    its lower triangle is formed (and read).
    """
    m, n = Je.shape
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += Je[i, k] * Je[j, k]
            if i == j:
                s += damping
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(s) if i == j else s / L[j, j]


@njit(cache=True)
def _normal_step(Je, L, r, y, out):
    """out (n,) = Je^T (Je Je^T + damping I)^-1 r, with L from `_normal_factor`: forward
    then back substitution (in y (m,)), then the product with Je^T."""
    m, n = Je.shape
    for i in range(m):
        s = r[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += Je[i, j] * y[i]
        out[j] = s


@njit(cache=True)
def _add_null_pull(Je, L, q, rest, gain, dq, ws):
    """dq += gain (q_rest - q) projected into the null space of Je
    (`arm.ArmModel._null_pull`)."""
    m, n = Je.shape
    pull, Jp = ws.pull, ws.Jp
    for j in range(n):
        pull[j] = gain * (rest[j] - q[j])
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += Je[i, j] * pull[j]
        Jp[i] = s
    _normal_step(Je, L, Jp, ws.y, ws.projected)
    for j in range(n):
        dq[j] += pull[j] - ws.projected[j]


@njit(cache=True)
def _clip_step(q, dq, lower, upper, out):
    """out = q + dq clamped into [lower, upper] (np.minimum(np.maximum(.)), nan kept)."""
    for j in range(q.shape[0]):
        v = q[j] + dq[j]
        if v < lower[j]:
            v = lower[j]
        if v > upper[j]:
            v = upper[j]
        out[j] = v


@njit(cache=True)
def _toward_rest(
    X_PJ, axes, X_JT, X_des, q, rest, lower, upper, tol_p, tol_r, gain, damp0, steps, ws
):
    L, dq, step = ws.L, ws.dq, ws.correction
    pe = re = 0.0
    spent = True
    for _ in range(steps):
        err, Je, _, _ = _task(X_PJ, axes, X_JT, q, X_des, ws)
        _normal_factor(Je, damp0, L)
        for j in range(q.shape[0]):
            dq[j] = 0.0
        _add_null_pull(Je, L, q, rest, gain, dq, ws)
        _normal_step(Je, L, err, ws.y, step)
        big = False
        for j in range(q.shape[0]):
            dq[j] += step[j]
            big = big or not abs(dq[j]) < 1e-4
        if not big:
            spent = False
            break
        q_new = np.empty_like(q)
        _clip_step(q, dq, lower, upper, q_new)
        _fk_into(X_PJ, axes, X_JT, q_new, ws.p, ws.w, ws.X, ws.Y, ws.M, ws.X_BT)
        pe_new = _position_error(ws.X_BT, X_des)
        re_new = _rotation_error(ws.X_BT, X_des, ws.A, ws.v3)
        if pe_new > tol_p or re_new > tol_r:
            spent = False
            break
        q, pe, re = q_new, pe_new, re_new
    if spent:
        return q, pe, re
    _fk_into(X_PJ, axes, X_JT, q, ws.p, ws.w, ws.X, ws.Y, ws.M, ws.X_BT)
    return q, _position_error(ws.X_BT, X_des), _rotation_error(ws.X_BT, X_des, ws.A, ws.v3)


@njit(cache=True)
def solve(
    X_PJ, axes, X_JT, X_des, q, lower, upper, tol_p, tol_r, max_it, max_stall,
    rest, use_rest, damp0, damp, max_step, gain, rest_steps, ws,
):  # fmt: skip
    """One Levenberg-Marquardt descent from q (n,), updated in place: (q, position err
    [m], rotation err [rad], iterations), exactly `arm.ArmModel._solve`'s steps (`rest`
    used when `use_rest`); `ws`: the scratch arrays of `_workspace(n)`.

    Every product and solve is a loop of this module in a fixed order (no BLAS or
    LAPACK call), so the result depends on the inputs only, not on the process's BLAS
    build, threads or buffer alignment. damp0 > 0 keeps the normal matrix definite.
    """
    L, y, dq = ws.L, ws.y, ws.dq
    n = q.shape[0]
    prev = np.inf
    n_stall = 0
    pe = re = np.inf
    it = 0
    for it in range(1, max_it + 1):
        err, Je, pe, re = _task(X_PJ, axes, X_JT, q, X_des, ws)
        if pe <= tol_p and re <= tol_r:
            if use_rest:
                q, pe, re = _toward_rest(
                    X_PJ, axes, X_JT, X_des, q, rest, lower, upper, tol_p, tol_r, gain,
                    damp0, rest_steps, ws,
                )  # fmt: skip
            return q, pe, re, it
        e2 = 0.0
        for k in range(6):
            e2 += err[k] * err[k]
        n_stall = n_stall + 1 if e2 > 0.95 * prev else 0
        if n_stall >= max_stall:
            break
        prev = min(prev, e2)
        damping = damp0 + damp * e2
        _normal_factor(Je, damping, L)
        _normal_step(Je, L, err, y, dq)
        if use_rest:
            _add_null_pull(Je, L, q, rest, gain, dq, ws)
        # Active set: joints at a limit that the step pushes further out are frozen.
        blocked = False
        for j in range(n):
            if (q[j] <= lower[j] and dq[j] < 0.0) or (q[j] >= upper[j] and dq[j] > 0.0):
                blocked = True
                for r in range(6):
                    Je[r, j] = 0.0
        if blocked:
            _normal_factor(Je, damping, L)
            _normal_step(Je, L, err, y, dq)
        step = 0.0  # np.abs(dq).max(): a nan propagates
        for j in range(n):
            a = abs(dq[j])
            if a > step or a != a:
                step = a
                if a != a:
                    break
        if step > max_step:
            scale = max_step / step
            for j in range(n):
                dq[j] *= scale
        _clip_step(q, dq, lower, upper, q)
    return q, pe, re, it


CONVERGED, POLISHED, NOT_CONVERGED, OUT_OF_REACH, NOT_FINITE, NOT_ROTATION = range(6)
"""`solve_starts` outcomes: a start converged; the best start converged when polished;
none did; the target lies beyond the reach sphere (no start tried); the target has a
non-finite entry; its rotation part is not a rotation matrix."""

ORTHONORMAL_ATOL, ORTHONORMAL_RTOL = 1e-6, 1e-5
"""|R^T R - I| <= atol + rtol |I|, elementwise: `np.allclose(R.T @ R, I)`'s test."""


@njit(cache=True)
def _target_outcome(X):
    """NOT_FINITE, NOT_ROTATION or CONVERGED (a valid target) for X (4, 4)."""
    for i in range(4):
        for j in range(4):
            if not math.isfinite(X[i, j]):
                return NOT_FINITE
    for i in range(3):
        for j in range(3):
            g = X[0, i] * X[0, j] + X[1, i] * X[1, j] + X[2, i] * X[2, j]
            eye = 1.0 if i == j else 0.0
            if not abs(g - eye) <= ORTHONORMAL_ATOL + ORTHONORMAL_RTOL * eye:
                return NOT_ROTATION
    a, b, c = X[0, 0], X[0, 1], X[0, 2]
    d, e, f = X[1, 0], X[1, 1], X[1, 2]
    g, h, i = X[2, 0], X[2, 1], X[2, 2]
    if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0.0:
        return NOT_ROTATION
    return CONVERGED


@njit(cache=True)
def solve_starts(
    rng, X_PJ, axes, X_JT, X_des, q_seed, seeded, restarts, lower, upper, shoulder, reach,
    tol_p, tol_r, max_it, max_stall, rest, use_rest, damp0, damp, max_step, gain, rest_steps,
):  # fmt: skip
    """`arm.ArmModel.ik` in one call: (outcome, q, position err [m], rotation err [rad],
    iterations, starts used, distance of the target from the shoulder [m]).

    X_des (4, 4) is checked (NOT_FINITE, NOT_ROTATION) and, when its position is farther
    from `shoulder` than `reach` [m] (`ArmModel.reachable`'s bound, its margin included),
    refused untried (OUT_OF_REACH, q the clipped `q_seed`). Else `solve` runs from the
    clipped q_seed when `seeded`, then from random configurations lower + (upper -
    lower) u, u drawn from `rng` (a numpy Generator) one start at a time, exactly as the
    Pinocchio path draws them, until one converges (CONVERGED); when none does, the
    start whose errors in units of their tolerances sum least is polished (4 max_it
    iterations, no stall limit) if both are under 20 tolerances (POLISHED when that
    converges); else NOT_CONVERGED with that best start's result.
    """
    n = lower.shape[0]
    q_clip = np.minimum(np.maximum(q_seed, lower), upper)
    outcome = _target_outcome(X_des)
    if outcome != CONVERGED:
        return outcome, q_clip, np.inf, np.inf, 0, 0, 0.0
    dx, dy, dz = X_des[0, 3] - shoulder[0], X_des[1, 3] - shoulder[1], X_des[2, 3] - shoulder[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not dist <= reach:
        return OUT_OF_REACH, q_clip, np.inf, np.inf, 0, 0, dist
    target = np.empty((4, 4))  # pin.SE3's homogeneous layout: a rigid bottom row
    target[:3] = X_des[:3]
    target[3, 0], target[3, 1], target[3, 2], target[3, 3] = 0.0, 0.0, 0.0, 1.0
    span = upper - lower
    ws = _workspace(n)
    best_pe, best_re = np.inf, np.inf
    best_q = q_clip
    iters = 0
    for s in range(restarts + 1):
        q0 = q_clip.copy() if s == 0 and seeded else lower + span * rng.random(n)
        q, pe, re, it = solve(
            X_PJ, axes, X_JT, target, q0, lower, upper, tol_p, tol_r, max_it, max_stall,
            rest, use_rest, damp0, damp, max_step, gain, rest_steps, ws,
        )  # fmt: skip
        iters += it
        if pe / tol_p + re / tol_r < best_pe / tol_p + best_re / tol_r:
            best_pe, best_re, best_q = pe, re, q
        if pe <= tol_p and re <= tol_r:
            return CONVERGED, q, pe, re, iters, s + 1, dist
    if best_pe < 20.0 * tol_p and best_re < 20.0 * tol_r:
        q2, pe2, re2, it = solve(
            X_PJ, axes, X_JT, target, best_q.copy(), lower, upper, tol_p, tol_r, 4 * max_it,
            10**9, rest, use_rest, damp0, damp, max_step, gain, rest_steps, ws,
        )  # fmt: skip
        iters += it
        if pe2 <= tol_p and re2 <= tol_r:
            return POLISHED, q2, pe2, re2, iters, restarts + 1, dist
    return NOT_CONVERGED, best_q, best_pe, best_re, iters, restarts + 1, dist


def warm() -> None:
    """Compile the kernels into numba's cache (a two-joint chain)."""
    X_PJ = np.stack([np.eye(4), np.eye(4)])
    X_PJ[1, 0, 3] = 0.3
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    X_JT = np.eye(4)
    X_JT[0, 3] = 0.2
    q = np.zeros(2)
    _, _, X = chain_fk(X_PJ, axes, X_JT, np.array([0.3, 0.2]))
    lim = np.full(2, math.pi)
    for use_rest in (False, True):
        solve_starts(np.random.default_rng(0), X_PJ, axes, X_JT, X, q, True, 1, -lim, lim,
                     np.zeros(3), 1.0, 1e-3, 1e-2, 5, 8, q, use_rest, 1e-6, 0.05, 0.6, 0.5,
                     5)  # fmt: skip
