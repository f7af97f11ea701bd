"""The closing's contact tests compiled (numba): `FingerCloser._blocked_at` and the
retreat's penetration test in one call each.

For finger postures q_i and links l_j of one grasp X_OG: whether a dense sample of
link l_j at q_i lies below the table top, inside the object, or inside a primitive of
the hander's gripper (the receiver's closing against `obstacles.ObjectWithObstacle`).
"Inside the object" is the sign of `GraspObject.closest_points_near(p, 0)`: a
primitive's exact signed distance; a mesh's voxel-field lower bound, and the exact face
scan (`kernels.mesh_distances`) only where that bound does not place the point outside.
"Inside a primitive" is the sign of its box or cylinder signed distance
(`gripper_geometry.box_sdf`, `cylinder_sdf`): strictly inside on every axis. The
retreat (`deep_poses`) asks the same of the object at a depth: deeper than the closing's
tolerance.

The link poses come from the gripper's sparse pose table (`kernels._monomials`,
`_apply`) as in the annealing's collision test, so a sample's coordinates may differ
from the numpy path's in the last bits; only a sample within about 1e-16 m of a surface
can then be judged differently. Frames: O object, G palm, L link, S primitive.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from handoff_core.kernels import (
    LIPSCHITZ_GRID,
    SHAPE_GRID,
    _apply,
    _link_in_O,
    _monomials,
    _placed,
    closest,
    mesh_distances,
)


@njit(cache=True)
def _object_inside(x, y, z, kind, prm, table, mesh, bound, lo, hi, depth):
    """Whether p_O = (x, y, z) is deeper than `depth` [m] >= 0 inside the object by
    `closest_points_near` at `within` = 0 (module docstring). `mesh`: the exact query's
    face tables (`_MeshField.tables`), `bound` [m] the voxel field's error bound, `lo`,
    `hi` the mesh's bounding box; unused for a primitive."""
    d = closest(kind, prm, table, x, y, z)[6]
    if kind != SHAPE_GRID:
        return d < -depth
    cell = prm[3]
    lower = -math.inf
    if (
        prm[0] <= x <= prm[0] + cell * (prm[4] - 1)
        and prm[1] <= y <= prm[1] + cell * (prm[5] - 1)
        and prm[2] <= z <= prm[2] + cell * (prm[6] - 1)
    ):
        lower = d - bound
    bx = max(max(lo[0] - x, x - hi[0]), 0.0)
    by = max(max(lo[1] - y, y - hi[1]), 0.0)
    bz = max(max(lo[2] - z, z - hi[2]), 0.0)
    box = math.sqrt(bx * bx + by * by + bz * bz)
    if box > 0.0:
        lower = max(lower, box)
    if lower > -depth:  # the exact distance is at least the bound
        return False
    q = np.empty((1, 3))
    q[0, 0], q[0, 1], q[0, 2] = x, y, z
    a, ab, ac, pseudo, centroid, rho, block_centre, block_radius = mesh
    return (
        mesh_distances(q, a, ab, ac, pseudo, centroid, rho, block_centre, block_radius)[0, 0]
        < -depth
    )


@njit(cache=True)
def _ball_off_object(kind, prm, table, bound, cx, cy, cz, reach, depth):
    """Whether no point within `reach` [m] of c = (cx, cy, cz) is `_object_inside` at
    `depth`: a primitive's distance is 1-Lipschitz; a mesh's exact distance is at least
    the voxel field's less `bound`, which is `LIPSCHITZ_GRID`-Lipschitz."""
    d = closest(kind, prm, table, cx, cy, cz)[6]
    if kind != SHAPE_GRID:
        return d - reach >= -depth
    return d - LIPSCHITZ_GRID * reach - bound > -depth


@njit(cache=True)
def _primitive_inside(x, y, z, X_OS, half, is_cyl):
    """Whether p_O is strictly inside one of the primitives at `X_OS (S, 4, 4)`: boxes of
    half sizes `half[s]`, z-axis cylinders of radius half[s, 0] and half length
    half[s, 2] (a primitive farther than its half-diagonal is skipped)."""
    for s in range(X_OS.shape[0]):
        dx, dy, dz = x - X_OS[s, 0, 3], y - X_OS[s, 1, 3], z - X_OS[s, 2, 3]
        if dx * dx + dy * dy + dz * dz >= half[s, 0] ** 2 + half[s, 1] ** 2 + half[s, 2] ** 2:
            continue
        px = X_OS[s, 0, 0] * dx + X_OS[s, 1, 0] * dy + X_OS[s, 2, 0] * dz
        py = X_OS[s, 0, 1] * dx + X_OS[s, 1, 1] * dy + X_OS[s, 2, 1] * dz
        pz = X_OS[s, 0, 2] * dx + X_OS[s, 1, 2] * dy + X_OS[s, 2, 2] * dz
        if abs(pz) >= half[s, 2]:
            continue
        if is_cyl[s]:
            if math.hypot(px, py) < half[s, 0]:
                return True
        elif abs(px) < half[s, 0] and abs(py) < half[s, 1]:
            return True
    return False


@njit(cache=True)
def blocked_links(
    X_OG, postures, links, cols, indptr, rows, vals, starts, p_L, p_LB, r_LB,
    kind, prm, table, mesh, bound, lo, hi,
    has_table, n_table, h_table, h_X_OS, h_half, h_is_cyl, h_center, h_radius,
):  # fmt: skip
    """`(P, L)` bool: link `links[j]` at posture `postures[i]` (`(P, nj)` [rad]) of the
    grasp X_OG `(4, 4)` has a dense sample (`p_L[starts[l]:starts[l + 1]]` in link l's
    frame) with n_table . p < h_table (if `has_table`), inside the object (`kind`
    to `hi`: `_object_inside`) or inside a hander primitive (`h_X_OS (S, 4, 4)` in O,
    S = 0 without a hander; all within the ball `h_center`, `h_radius`). `cols` to
    `vals`: the gripper's sparse link pose table; `p_LB`, `r_LB`: a ball around each
    link's samples in its frame, by which a test no sample of the link can fail is
    skipped for the whole link."""
    P, L = postures.shape[0], links.shape[0]
    nj = postures.shape[1]
    out = np.zeros((P, L), dtype=np.bool_)
    U = np.empty(3 * nj + 1)
    mono = np.empty(cols.shape[0])
    flat = np.empty(indptr.shape[0] - 1)
    XL = np.empty((3, 4))
    n_norm = math.sqrt(n_table[0] ** 2 + n_table[1] ** 2 + n_table[2] ** 2)
    for i in range(P):
        _monomials(postures[i], cols, U, mono)
        _apply(mono, indptr, rows, vals, flat)
        for j in range(L):
            link = links[j]
            _link_in_O(X_OG, flat, link, XL)
            cx, cy, cz = _placed(XL, p_LB, link)
            reach = r_LB[link]
            below = has_table and (
                cx * n_table[0] + cy * n_table[1] + cz * n_table[2] - n_norm * reach < h_table
            )
            into = not _ball_off_object(kind, prm, table, bound, cx, cy, cz, reach, 0.0)
            hx, hy, hz = cx - h_center[0], cy - h_center[1], cz - h_center[2]
            near = h_X_OS.shape[0] > 0 and hx * hx + hy * hy + hz * hz < (h_radius + reach) ** 2
            if not (below or into or near):
                continue
            for s in range(starts[link], starts[link + 1]):
                x, y, z = _placed(XL, p_L, s)
                if below and x * n_table[0] + y * n_table[1] + z * n_table[2] < h_table:
                    out[i, j] = True
                    break
                if into and _object_inside(x, y, z, kind, prm, table, mesh, bound, lo, hi, 0.0):
                    out[i, j] = True
                    break
                if near and _primitive_inside(x, y, z, h_X_OS, h_half, h_is_cyl):
                    out[i, j] = True
                    break
    return out


@njit(cache=True)
def deep_poses(
    X_OG, q, cols, indptr, rows, vals, starts, p_L, p_LB, r_LB,
    kind, prm, table, mesh, bound, lo, hi, depth,
):  # fmt: skip
    """`(K,)` bool: with the palm at `X_OG[k]` (`(K, 4, 4)`) and the fingers at q `(nj,)`
    [rad], a dense sample of some link lies deeper than `depth` [m] inside the object
    (`_object_inside`; the other arguments as `blocked_links`'): the retreat's test."""
    K, nl = X_OG.shape[0], starts.shape[0] - 1
    out = np.zeros(K, dtype=np.bool_)
    U = np.empty(3 * q.shape[0] + 1)
    mono = np.empty(cols.shape[0])
    flat = np.empty(indptr.shape[0] - 1)
    XL = np.empty((3, 4))
    _monomials(q, cols, U, mono)
    _apply(mono, indptr, rows, vals, flat)
    for k in range(K):
        for link in range(nl):
            _link_in_O(X_OG[k], flat, link, XL)
            cx, cy, cz = _placed(XL, p_LB, link)
            if _ball_off_object(kind, prm, table, bound, cx, cy, cz, r_LB[link], depth):
                continue
            for s in range(starts[link], starts[link + 1]):
                x, y, z = _placed(XL, p_L, s)
                if _object_inside(x, y, z, kind, prm, table, mesh, bound, lo, hi, depth):
                    out[k] = True
                    break
            if out[k]:
                break
    return out


def warm() -> None:
    """Compile `blocked_links` and `deep_poses` into numba's cache: one closing test and
    one retreat of the KG-3 on the cube (every object and hander takes the same argument
    types: `GraspObject.near_query_args` and `HanderObstacle.primitive_arrays` give
    placeholders of them)."""
    from handoff_core.closing import FingerCloser
    from handoff_core.gripper import load_gripper
    from handoff_core.objects import load_object
    from handoff_core.paths import config_path
    from handoff_core.transforms import make_pose

    gripper = load_gripper(config_path("grippers/kg3.yaml"))
    X_OG = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.1]))
    table = (np.array([0.0, 0.0, 1.0]), -0.05)
    closer, cube = FingerCloser(gripper), load_object("cube")
    closer._blocked_at(cube, X_OG, [gripper.q_open], [1], table)
    closer.retreat(cube, X_OG, gripper.q_open)
