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

import math

import numpy as np
from numba import njit

from handoff_core.kernels import (
    SPHERE_SLACK,
    _apply,
    _inside,
    _link_in_O,
    _monomials,
    _placed,
    ball_outside,
)


@njit(cache=True)
def _near(x, y, z, X_OS, half, is_cyl, c, reach2):
    """Whether p_O = (x, y, z) is within `c` [m] of a primitive at `X_OS (S, 4, 4)`;
    `reach2 (S,)`: the squared half-diagonals of the grown boxes (`_reaches`), outside
    which a point cannot be in one."""
    for s in range(X_OS.shape[0]):
        dx, dy, dz = x - X_OS[s, 0, 3], y - X_OS[s, 1, 3], z - X_OS[s, 2, 3]
        if dx * dx + dy * dy + dz * dz >= reach2[s]:
            continue
        px = X_OS[s, 0, 0] * dx + X_OS[s, 1, 0] * dy + X_OS[s, 2, 0] * dz
        py = X_OS[s, 0, 1] * dx + X_OS[s, 1, 1] * dy + X_OS[s, 2, 1] * dz
        pz = X_OS[s, 0, 2] * dx + X_OS[s, 1, 2] * dy + X_OS[s, 2, 2] * dz
        hx, hy, hz = half[s, 0] + c, half[s, 1] + c, half[s, 2] + c
        in_box = abs(px) < hx and abs(py) < hy and abs(pz) < hz
        if in_box and (not is_cyl[s] or px * px + py * py < hx * hx):
            return True
    return False


@njit(cache=True)
def _reaches(half, c):
    """`(S,)` squared half-diagonals of the primitives' boxes grown by `c` [m], plus
    `kernels.SPHERE_SLACK` (a cylinder's box: (r, r, L / 2))."""
    out = np.empty(half.shape[0])
    for s in range(half.shape[0]):
        hx, hy, hz = half[s, 0] + c, half[s, 1] + c, half[s, 2] + c
        r = math.sqrt(hx * hx + hy * hy + hz * hz) + SPHERE_SLACK
        out[s] = r * r
    return out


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
def _place_links(R, flat, p_LB, XLs, c_O):
    """Every link's X_OL (top rows) into `XLs (nl, 3, 4)` and its samples' sphere centre
    into `c_O (nl, 3)`, for X_OG = R and the link poses X_GL `flat` (12 numbers per link)."""
    for link in range(XLs.shape[0]):
        _link_in_O(R, flat, link, XLs[link])
        c_O[link, 0], c_O[link, 1], c_O[link, 2] = _placed(XLs[link], p_LB, link)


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
    `kernels.collisions`), `shape_link`, `X_LS`, `r_half`, `r_is_cyl`.

    Each sample test visits a link's samples only when its samples' bounding sphere
    (`p_LB`, `r_LB`) could fail it: the sphere within the object's bounding sphere and
    not off the object (`kernels.ball_outside`),
    not wholly on or above a place plane, within reach of the hander's bounding sphere
    (each by `kernels.SPHERE_SLACK`).
    """
    B, nj = q.shape
    nl = starts.shape[0] - 1
    bad = np.zeros(B, dtype=np.bool_)
    U, mono = np.empty(3 * nj + 1), np.empty(cols.shape[0])
    flat = np.empty(indptr.shape[0] - 1)
    XLs, c_O = np.empty((nl, 3, 4)), np.empty((nl, 3))
    X_OS = np.empty((shape_link.shape[0], 4, 4))
    r2 = radius * radius
    h_r2 = (h_radius + clearance) ** 2
    h_reach2, r_reach2 = _reaches(h_half, clearance), _reaches(r_half, clearance)
    plane_norm = np.empty(planes.shape[0])
    for k in range(planes.shape[0]):
        n = planes[k]
        plane_norm[k] = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    for b in range(B):
        R = X[b]
        _monomials(q[b], cols, U, mono)
        _apply(mono, indptr, rows, vals, flat)
        _place_links(R, flat, p_LB, XLs, c_O)
        for link in range(nl):  # 1. inside the object
            reach = r_LB[link] + SPHERE_SLACK
            cx, cy, cz = c_O[link, 0], c_O[link, 1], c_O[link, 2]
            if math.sqrt(cx * cx + cy * cy + cz * cz) >= radius + reach:
                continue
            if ball_outside(kind, prm, table, cx, cy, cz, reach, margin):
                continue
            for i in range(starts[link], starts[link + 1]):
                x, y, z = _placed(XLs[link], p_L, i)
                if _inside(x, y, z, r2, center, half, kind, prm, table, margin):
                    bad[b] = True
                    break
            if bad[b]:
                break
        if bad[b]:
            continue
        if planes.shape[0]:  # 2. some place plane with every sample on or above it
            placeable = False
            for k in range(planes.shape[0]):
                n, n_norm = planes[k], plane_norm[k]
                above = True
                for link in range(nl):
                    if starts[link] == starts[link + 1]:
                        continue
                    c = c_O[link]
                    reach = n_norm * (r_LB[link] + SPHERE_SLACK)
                    if c[0] * n[0] + c[1] * n[1] + c[2] * n[2] - n[3] - reach >= 0.0:
                        continue
                    for i in range(starts[link], starts[link + 1]):
                        x, y, z = _placed(XLs[link], p_L, i)
                        if x * n[0] + y * n[1] + z * n[2] - n[3] < 0.0:
                            above = False
                            break
                    if not above:
                        break
                if above:
                    placeable = True
                    break
            if not placeable:
                bad[b] = True
                continue
        if not avoid_hander:
            continue
        for link in range(nl):  # 3. a receiver sample near the hander's primitives
            c = c_O[link]
            dx, dy, dz = c[0] - h_center[0], c[1] - h_center[1], c[2] - h_center[2]
            far = h_radius + clearance + r_LB[link] + SPHERE_SLACK
            if dx * dx + dy * dy + dz * dz >= far * far:
                continue
            for i in range(starts[link], starts[link + 1]):
                x, y, z = _placed(XLs[link], p_L, i)
                dx, dy, dz = x - h_center[0], y - h_center[1], z - h_center[2]
                if dx * dx + dy * dy + dz * dz < h_r2 and _near(
                    x, y, z, h_X_OS, h_half, h_is_cyl, clearance, h_reach2
                ):
                    bad[b] = True
                    break
            if bad[b]:
                break
        if bad[b]:
            continue
        _shape_poses(R, flat, shape_link, X_LS, X_OS)  # 4. a hander sample near the receiver
        for m in range(h_samples.shape[0]):
            x, y, z = h_samples[m, 0], h_samples[m, 1], h_samples[m, 2]
            if _near(x, y, z, X_OS, r_half, r_is_cyl, clearance, r_reach2):
                bad[b] = True
                break
    return bad
