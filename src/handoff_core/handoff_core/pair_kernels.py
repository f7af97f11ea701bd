"""The receiver's collision test (`cost_models.ReceiverCostModel.collides`), compiled.

One grasp at a time, cheapest test first, a grasp stopping at its first failed test:

1. a receiver surface sample deeper than `margin` inside the object (`kernels._inside`);
2. with table planes (`place_clearance.place_planes`), no plane with every sample on
   or above it (a finger under the object where it is set down);
3. with `avoid_hander`, a receiver sample within `clearance` [m] of the hander
   gripper's primitives (its bounding sphere first), then a hander sample within
   `clearance` of the receiver's primitives at this grasp.

"Within clearance of a primitive" is `gripper_geometry.Primitives.inside`'s test: inside
the box (a cylinder: its axis-aligned box and its radius) grown by the clearance, in the
primitive's frame S. Frames: O object, G palm, L link, S primitive. Lengths in metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from handoff_core.kernels import _inside, samples_in


@njit(cache=True)
def _near(x, y, z, X_OS, half, is_cyl, c):
    """Whether p_O = (x, y, z) is within `c` [m] of a primitive at `X_OS (S, 4, 4)`."""
    for s in range(X_OS.shape[0]):
        dx, dy, dz = x - X_OS[s, 0, 3], y - X_OS[s, 1, 3], z - X_OS[s, 2, 3]
        px = X_OS[s, 0, 0] * dx + X_OS[s, 1, 0] * dy + X_OS[s, 2, 0] * dz
        py = X_OS[s, 0, 1] * dx + X_OS[s, 1, 1] * dy + X_OS[s, 2, 1] * dz
        pz = X_OS[s, 0, 2] * dx + X_OS[s, 1, 2] * dy + X_OS[s, 2, 2] * dz
        hx, hy, hz = half[s, 0] + c, half[s, 1] + c, half[s, 2] + c
        in_box = abs(px) < hx and abs(py) < hy and abs(pz) < hz
        if in_box and (not is_cyl[s] or px * px + py * py < hx * hx):
            return True
    return False


@njit(cache=True)
def _shape_poses(X, flat, shape_link, X_LS, out):
    """X_OS = X_OG X_GL X_LS of every primitive into `out (S, 4, 4)`; `flat`: the link
    poses' top three rows, 12 per link (`GripperModel.link_poses`)."""
    for s in range(shape_link.shape[0]):
        o = 12 * shape_link[s]
        for k in range(4):
            # column k of X_GL X_LS, then X_OG times it
            v0 = flat[o + 0] * X_LS[s, 0, k] + flat[o + 1] * X_LS[s, 1, k]
            v0 += flat[o + 2] * X_LS[s, 2, k] + flat[o + 3] * X_LS[s, 3, k]
            v1 = flat[o + 4] * X_LS[s, 0, k] + flat[o + 5] * X_LS[s, 1, k]
            v1 += flat[o + 6] * X_LS[s, 2, k] + flat[o + 7] * X_LS[s, 3, k]
            v2 = flat[o + 8] * X_LS[s, 0, k] + flat[o + 9] * X_LS[s, 1, k]
            v2 += flat[o + 10] * X_LS[s, 2, k] + flat[o + 11] * X_LS[s, 3, k]
            v3 = X_LS[s, 3, k]
            for r in range(3):
                out[s, r, k] = X[r, 0] * v0 + X[r, 1] * v1 + X[r, 2] * v2 + X[r, 3] * v3
        out[s, 3, 0], out[s, 3, 1], out[s, 3, 2], out[s, 3, 3] = 0.0, 0.0, 0.0, 1.0


@njit(cache=True)
def receiver_collisions(
    X, q, cols, indptr, rows, vals, starts, p_L, p_LB, r_LB, kind, prm, table, radius,
    center, half, margin, planes, avoid_hander, clearance, h_center, h_radius, h_X_OS,
    h_half, h_is_cyl, h_samples, shape_link, X_LS, r_half, r_is_cyl,
):  # fmt: skip
    """`(B,)` bool: grasp b (X_OG `(B, 4, 4)`, q `(B, nj)`) fails a test of the module
    docstring. Object: `kind`, `prm`, `table`, `radius`, `center`, `half`, `margin` (as
    `kernels.collisions`); `planes (P, 4)` (P = 0: not checked); the hander: `h_center`,
    `h_radius` (its bounding sphere), `h_X_OS`, `h_half`, `h_is_cyl` (primitives in O),
    `h_samples (M, 3)`; the receiver: its surface tables (`cols` to `r_LB`, as
    `kernels.collisions`; the link spheres unused here: every sample is tested against
    the place planes), `shape_link`, `X_LS`, `r_half`, `r_is_cyl`."""
    B, nj = q.shape
    ns = p_L.shape[0]
    bad = np.zeros(B, dtype=np.bool_)
    U, mono, XL = np.empty(3 * nj + 1), np.empty(cols.shape[0]), np.empty((3, 4))
    p = np.empty((ns, 3))
    flat = np.empty(indptr.shape[0] - 1)
    X_OS = np.empty((shape_link.shape[0], 4, 4))
    above = np.empty(planes.shape[0], dtype=np.bool_)
    r2 = radius * radius
    h_r2 = (h_radius + clearance) ** 2
    for b in range(B):
        R = X[b]
        samples_in(q[b], R, cols, indptr, rows, vals, starts, p_L, U, mono, flat, XL, p)
        for i in range(ns):
            if _inside(p[i, 0], p[i, 1], p[i, 2], r2, center, half, kind, prm, table, margin):
                bad[b] = True
                break
        if bad[b]:
            continue
        if planes.shape[0]:
            above[:] = True
            for i in range(ns):
                for k in range(planes.shape[0]):
                    n = planes[k]
                    if p[i, 0] * n[0] + p[i, 1] * n[1] + p[i, 2] * n[2] - n[3] < 0.0:
                        above[k] = False
            if not above.any():
                bad[b] = True
                continue
        if not avoid_hander:
            continue
        for i in range(ns):
            dx, dy, dz = p[i, 0] - h_center[0], p[i, 1] - h_center[1], p[i, 2] - h_center[2]
            if dx * dx + dy * dy + dz * dz < h_r2 and _near(
                p[i, 0], p[i, 1], p[i, 2], h_X_OS, h_half, h_is_cyl, clearance
            ):
                bad[b] = True
                break
        if bad[b]:
            continue
        _shape_poses(R, flat, shape_link, X_LS, X_OS)  # flat: the link poses of samples_in
        for m in range(h_samples.shape[0]):
            x, y, z = h_samples[m, 0], h_samples[m, 1], h_samples[m, 2]
            if _near(x, y, z, X_OS, r_half, r_is_cyl, clearance):
                bad[b] = True
                break
    return bad
