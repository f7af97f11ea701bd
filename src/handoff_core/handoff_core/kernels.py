"""Compiled kernels (numba, `@njit(cache=True)`) of the annealer's hot path, thesis §3.2.1.

One batch step of the annealer used to cost about a thousand small numpy calls; these
kernels do the same arithmetic in one pass per batch, row by row:

- `grasp_contacts`: states s -> palm pose X_OG (the approach map of `grasp_state`),
  joints q at the eigengrasp amplitudes (§3.5) and the virtual contacts p_OC, n_OC in O
  (the monomial forward kinematics of `gripper_kinematics`);
- `closest`: closest point, outward normal and signed distance of a query point to the
  object: box, regular prism and sphere exactly (as `objects._Box`, `_Prism`,
  `_Sphere`), any other mesh by the trilinear voxel field of `objects.MeshSdf`;
- `hander_costs`: eq 3.1 C_h = k_d c_d + k_a c_a + k_c c_v + k_o c_o (eqs 3.2-3.5),
  with c_v's k nearest vertices among a cell's candidates (`vertex_candidates`);
- `collisions`: the annealer's collision test (a surface sample below the table top,
  or inside the object by more than the margin), stopping at the first bad sample; the
  samples are placed link by link from the link poses (`_link_in_O`), and a link whose
  samples' bounding sphere clears the object's and the table is not tested;
- `receiver_costs`: eq 3.6 C_r, the pair terms of eqs 3.7 and 3.8 added to C_h.

`python -m handoff_core.kernels --warm` compiles every kernel into numba's cache
(`__pycache__` beside this file), which `make setup` runs so that the first plan after
set-up does not pay for compilation. numba keys a cached function by its own file alone,
so a kernel that calls one of another module (`annealing_block.batch_steps` inlines the
collision tests) would keep the old callee after that module changed; the warm-up
therefore first drops the whole cache when any compiled module's source changed since
the last warm-up (`drop_stale_cache`). The numpy implementation stays the reference
(`HanderParams.backend = "numpy"`); tests/core/test_kernels.py checks that both agree.

Lengths in metres, angles in radians, costs dimensionless; frames O object, G palm.
"""

from __future__ import annotations

import hashlib
import math
import sys
from pathlib import Path

import numpy as np
from numba import njit

SHAPE_BOX = 0
SHAPE_PRISM = 1
SHAPE_SPHERE = 2
SHAPE_GRID = 3
MESH_BLOCK = 32
"""Faces per block of `mesh_distances`' two-level culling."""


def sparse_columns(W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nonzeros of `W (K, J)` by column: (indptr `(J + 1,)`, rows, values).

    Column j of `mono @ W` is sum over i in [indptr[j], indptr[j + 1]) of
    mono[rows[i]] * values[i]: the kinematics tables are 80-90 % zeros.
    """
    W = np.asarray(W, dtype=float)
    rows, cols = np.nonzero(W.T)  # ordered by column, then row
    indptr = np.searchsorted(rows, np.arange(W.shape[1] + 1)).astype(np.int64)
    return indptr, cols.astype(np.int64), W.T[rows, cols].copy()


@njit(cache=True)
def _support(vx, vy, vz, half, clen):
    return min(abs(vx) * half[0] + abs(vy) * half[1] + abs(vz) * half[2], clen)


@njit(cache=True)
def _pose(s, half, clen, dmin, dmax, lateral, X):
    """One state's palm pose X_OG into `X (4, 4)` (grasp_state.GraspStateSpace.to_grasps)."""
    phi = math.pi * s[0]
    psi = math.pi * s[2]
    cp, sp = math.cos(phi), math.sin(phi)
    c, sn = math.cos(psi), math.sin(psi)
    cos_t = min(max(s[1], -1.0), 1.0)
    sin_t = math.sqrt(1.0 - cos_t * cos_t)
    ux, uy, uz = sin_t * cp, sin_t * sp, cos_t
    zx, zy, zz = -ux, -uy, -uz
    xx = c * -sp + sn * (cos_t * cp)
    xy = c * cp + sn * (cos_t * sp)
    xz = sn * -sin_t
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    delta = dmin + 0.5 * (s[3] + 1.0) * (dmax - dmin)
    r = _support(ux, uy, uz, half, clen) + delta
    o_x = s[4] * lateral * _support(xx, xy, xz, half, clen)
    o_y = s[5] * lateral * _support(yx, yy, yz, half, clen)
    X[0, 0], X[1, 0], X[2, 0] = xx, xy, xz
    X[0, 1], X[1, 1], X[2, 1] = yx, yy, yz
    X[0, 2], X[1, 2], X[2, 2] = zx, zy, zz
    X[0, 3] = r * ux + o_x * xx + o_y * yx
    X[1, 3] = r * uy + o_x * xy + o_y * yy
    X[2, 3] = r * uz + o_x * xz + o_y * yz
    X[3, 0], X[3, 1], X[3, 2], X[3, 3] = 0.0, 0.0, 0.0, 1.0


@njit(cache=True)
def _monomials(q, cols, U, mono):
    """The (1, sin q, cos q, q) monomials of one configuration (KinematicsTables.monomials)."""
    nj = q.shape[0]
    U[0] = 1.0
    for j in range(nj):
        U[1 + j] = math.sin(q[j])
        U[1 + nj + j] = math.cos(q[j])
        U[1 + 2 * nj + j] = q[j]
    for k in range(cols.shape[0]):
        v = U[cols[k, 0]]
        for d in range(1, cols.shape[1]):
            v *= U[cols[k, d]]
        mono[k] = v


@njit(cache=True)
def _apply(mono, indptr, rows, vals, out):
    for j in range(out.shape[0]):
        acc = 0.0
        for i in range(indptr[j], indptr[j + 1]):
            acc += mono[rows[i]] * vals[i]
        out[j] = acc


@njit(cache=True)
def grasp_contacts(
    s, half, clen, dmin, dmax, lateral, q_open, eig, q_lo, q_hi, cols, indptr, rows, vals
):
    """States `s (B, D)` -> X_OG `(B, 4, 4)`, q `(B, nj)`, p_OC and n_OC `(B, nc, 3)` in O.

    The palm pose of `grasp_state`, q = clip(q_open + a E, lower, upper) with
    a = (s[6:] + 1) / 2 (§3.5), the contacts in G from the sparse contact table
    (`sparse_columns(W_contact)`, columns [p_GC | n_GC]) moved to O by X_OG.
    """
    B = s.shape[0]
    nj = q_open.shape[0]
    ne = eig.shape[0]
    nc = (indptr.shape[0] - 1) // 6
    X = np.empty((B, 4, 4))
    q = np.empty((B, nj))
    p_O = np.empty((B, nc, 3))
    n_O = np.empty((B, nc, 3))
    U = np.empty(3 * nj + 1)
    mono = np.empty(cols.shape[0])
    g = np.empty(6 * nc)
    for b in range(B):
        _pose(s[b], half, clen, dmin, dmax, lateral, X[b])
        for j in range(nj):
            v = 0.0
            for e in range(ne):
                v += (0.5 * (s[b, 6 + e] + 1.0)) * eig[e, j]
            q[b, j] = min(max(q_open[j] + v, q_lo[j]), q_hi[j])
        _monomials(q[b], cols, U, mono)
        _apply(mono, indptr, rows, vals, g)
        R = X[b]
        for i in range(nc):
            px, py, pz = g[3 * i], g[3 * i + 1], g[3 * i + 2]
            nx, ny, nz = g[3 * nc + 3 * i], g[3 * nc + 3 * i + 1], g[3 * nc + 3 * i + 2]
            for r in range(3):
                p_O[b, i, r] = px * R[r, 0] + py * R[r, 1] + pz * R[r, 2] + R[r, 3]
                n_O[b, i, r] = nx * R[r, 0] + ny * R[r, 1] + nz * R[r, 2]
    return X, q, p_O, n_O


@njit(cache=True)
def _outward(dx, dy, dz, d, fx, fy, fz):
    if abs(d) > 1e-12:
        return dx / d, dy / d, dz / d
    return fx, fy, fz


@njit(cache=True)
def _box(qx, qy, qz, h):
    ex, ey, ez = abs(qx) - h[0], abs(qy) - h[1], abs(qz) - h[2]
    axis = 0
    top = ex
    if ey > top:
        axis, top = 1, ey
    if ez > top:
        axis, top = 2, ez
    outside = top > 0
    px = min(max(qx, -h[0]), h[0])
    py = min(max(qy, -h[1]), h[1])
    pz = min(max(qz, -h[2]), h[2])
    fx = fy = fz = 0.0
    if axis == 0:
        fx = math.copysign(1.0, qx)
        if not outside:
            px = math.copysign(h[0], qx)
    elif axis == 1:
        fy = math.copysign(1.0, qy)
        if not outside:
            py = math.copysign(h[1], qy)
    else:
        fz = math.copysign(1.0, qz)
        if not outside:
            pz = math.copysign(h[2], qz)
    dx, dy, dz = qx - px, qy - py, qz - pz
    d = math.sqrt(dx * dx + dy * dy + dz * dz) if outside else top
    nx, ny, nz = _outward(dx, dy, dz, d, fx, fy, fz)
    return px, py, pz, nx, ny, nz, d


@njit(cache=True)
def _prism(qx, qy, qz, prm, edge_n):
    n = int(prm[0])
    apothem, half_edge, hh = prm[1], prm[2], prm[3]
    k = math.floor(math.atan2(qy, qx) * (n / (2 * math.pi))) % n
    ex, ey = edge_n[k, 0], edge_n[k, 1]
    u = qx * ex + qy * ey
    w = qy * ex - qx * ey
    wc = min(max(w, -half_edge), half_edge)
    in_xy = u <= apothem
    sz = math.copysign(1.0, qz)
    inside = in_xy and abs(qz) <= hh
    side_depth = apothem - u
    cap_depth = hh - abs(qz)
    to_side = side_depth <= cap_depth
    if in_xy:
        px, py = qx, qy
    else:
        px, py = apothem * ex - wc * ey, apothem * ey + wc * ex
    pz = min(max(qz, -hh), hh)
    if inside and to_side:
        px, py = apothem * ex - w * ey, apothem * ey + w * ex
    if inside and not to_side:
        pz = sz * hh
    dx, dy, dz = qx - px, qy - py, qz - pz
    d = -min(side_depth, cap_depth) if inside else math.sqrt(dx * dx + dy * dy + dz * dz)
    if to_side:
        fx, fy, fz = ex, ey, 0.0
    else:
        fx, fy, fz = 0.0, 0.0, sz
    nx, ny, nz = _outward(dx, dy, dz, d, fx, fy, fz)
    return px, py, pz, nx, ny, nz, d


@njit(cache=True)
def _sphere(qx, qy, qz, radius):
    r = math.sqrt(qx * qx + qy * qy + qz * qz)
    if r > 0:
        nx, ny, nz = qx / r, qy / r, qz / r
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    return radius * nx, radius * ny, radius * nz, nx, ny, nz, r - radius


@njit(cache=True)
def _grid(qx, qy, qz, prm, field):
    """Trilinear signed distance and gradient of the voxel field (objects.MeshSdf).

    prm = [origin (3), cell, nx, ny, nz]; field `(nx ny nz, 4)` = (d, gradient) at the
    nodes. Outside the grid the query is clamped to it and the distance to the clamped
    point added (an upper bound of the true distance there, which is outside the object).
    """
    h = prm[3]
    nxg, nyg, nzg = int(prm[4]), int(prm[5]), int(prm[6])
    cx = min(max(qx, prm[0]), prm[0] + (nxg - 1) * h)
    cy = min(max(qy, prm[1]), prm[1] + (nyg - 1) * h)
    cz = min(max(qz, prm[2]), prm[2] + (nzg - 1) * h)
    fx, fy, fz = (cx - prm[0]) / h, (cy - prm[1]) / h, (cz - prm[2]) / h
    i = min(int(fx), nxg - 2)
    j = min(int(fy), nyg - 2)
    k = min(int(fz), nzg - 2)
    tx, ty, tz = fx - i, fy - j, fz - k
    acc0 = acc1 = acc2 = acc3 = 0.0
    for di in range(2):
        wx = tx if di else 1.0 - tx
        for dj in range(2):
            wy = ty if dj else 1.0 - ty
            for dk in range(2):
                w = wx * wy * (tz if dk else 1.0 - tz)
                row = ((i + di) * nyg + (j + dj)) * nzg + (k + dk)
                acc0 += w * field[row, 0]
                acc1 += w * field[row, 1]
                acc2 += w * field[row, 2]
                acc3 += w * field[row, 3]
    ox, oy, oz = qx - cx, qy - cy, qz - cz
    d = acc0 + math.sqrt(ox * ox + oy * oy + oz * oz)
    g = math.sqrt(acc1 * acc1 + acc2 * acc2 + acc3 * acc3)
    if g > 0:
        nx, ny, nz = acc1 / g, acc2 / g, acc3 / g
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    return qx - d * nx, qy - d * ny, qz - d * nz, nx, ny, nz, d


@njit(cache=True)
def closest(kind, prm, table, qx, qy, qz):
    """(p_OP (3 floats), outward normal (3 floats), signed distance) of one point of O."""
    if kind == SHAPE_BOX:
        return _box(qx, qy, qz, prm)
    if kind == SHAPE_PRISM:
        return _prism(qx, qy, qz, prm, table)
    if kind == SHAPE_SPHERE:
        return _sphere(qx, qy, qz, prm[0])
    return _grid(qx, qy, qz, prm, table)


@njit(cache=True)
def closest_points(kind, prm, table, q):
    """Batched `closest` of points `q (M, 3)`: points `(M, 3)`, normals `(M, 3)`, d `(M,)`."""
    m = q.shape[0]
    p = np.empty((m, 3))
    n = np.empty((m, 3))
    d = np.empty(m)
    for i in range(m):
        r = closest(kind, prm, table, q[i, 0], q[i, 1], q[i, 2])
        p[i, 0], p[i, 1], p[i, 2] = r[0], r[1], r[2]
        n[i, 0], n[i, 1], n[i, 2] = r[3], r[4], r[5]
        d[i] = r[6]
    return p, n, d


@njit(cache=True)
def _angle(ux, uy, uz, vx, vy, vz):
    """transforms.angle_between of two vectors [rad]."""
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ux * vx + uy * vy + uz * vz)


@njit(cache=True)
def _cell_of(x, y, z, gprm):
    """(the row of the grid cell holding (x, y, z), or -1 outside; the point's distance
    [m] from that cell's centre) for gprm = origin, cell, n."""
    h = gprm[3]
    i = math.floor((x - gprm[0]) / h)
    j = math.floor((y - gprm[1]) / h)
    k = math.floor((z - gprm[2]) / h)
    nx, ny, nz = int(gprm[4]), int(gprm[5]), int(gprm[6])
    if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
        return -1, 0.0
    dx = x - (gprm[0] + (i + 0.5) * h)
    dy = y - (gprm[1] + (j + 0.5) * h)
    dz = z - (gprm[2] + (k + 0.5) * h)
    return (i * ny + j) * nz + k, math.sqrt(dx * dx + dy * dy + dz * dz)


SORTED_CANDIDATES = 256
"""A vertex grid cell with at most this many candidates keeps them sorted by their
distance from its centre (`vertex_candidates`), so `hander_costs` stops at the first
that cannot be nearer."""
NO_VERTEX_GRID = (
    np.zeros(7), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32),
    np.zeros(0, dtype=np.float32),
)  # fmt: skip
"""`hander_costs`' gprm, gptr, grows, gdist without a grid (every vertex scanned), of the
types `vertex_candidates` gives, so both share one compiled signature."""


@njit(cache=True)
def vertex_candidates(centres, vertices, k, slack):
    """Per cell centre c: the vertices v with |c - v| <= d_k(c) + slack, nearest to c
    first, as (indptr, rows, their distances |c - v| [m]).

    d_k(c) is the distance from c to its k-th nearest vertex; with `slack` twice the
    cell's half diagonal r they include the k nearest vertices of every point q of the
    cell (|q - v| <= d_k(q) <= d_k(c) + r gives |c - v| <= d_k(c) + 2r). A scan for q
    may skip any candidate with |c - v| - |q - c| above its k-th distance so far (|q - v|
    is at least that). A cell of at most `SORTED_CANDIDATES` has them all sorted by
    |c - v|, so the scan stops at the first it may skip; a larger one (a dense mesh,
    whose sort would cost seconds) only its k nearest first. The distances are kept as
    float32 (within 2^-24 relative of the float64 ones), rows as int32.
    """
    m, nv = centres.shape[0], vertices.shape[0]
    counts = np.zeros(m, dtype=np.int64)
    d = np.empty(nv)
    best = np.empty(k)
    limits = np.empty(m)
    for i in range(m):
        n = 0
        for v in range(nv):
            dx = centres[i, 0] - vertices[v, 0]
            dy = centres[i, 1] - vertices[v, 1]
            dz = centres[i, 2] - vertices[v, 2]
            d[v] = math.sqrt(dx * dx + dy * dy + dz * dz)
            if n < k:
                n += 1
            elif d[v] >= best[n - 1]:
                continue
            j = n - 1
            while j > 0 and best[j - 1] > d[v]:
                best[j] = best[j - 1]
                j -= 1
            best[j] = d[v]
        limits[i] = best[k - 1] + slack
        for v in range(nv):
            if d[v] <= limits[i]:
                counts[i] += 1
    indptr = np.zeros(m + 1, dtype=np.int64)
    for i in range(m):
        indptr[i + 1] = indptr[i] + counts[i]
    rows = np.empty(indptr[m], dtype=np.int32)  # 4 + 4 bytes a candidate
    dist = np.empty(indptr[m], dtype=np.float32)
    for i in range(m):
        c = indptr[i]
        for v in range(nv):
            dx = centres[i, 0] - vertices[v, 0]
            dy = centres[i, 1] - vertices[v, 1]
            dz = centres[i, 2] - vertices[v, 2]
            dv = math.sqrt(dx * dx + dy * dy + dz * dz)
            if dv <= limits[i]:
                rows[c] = v
                dist[c] = dv
                c += 1
        lo, hi = indptr[i], indptr[i + 1]
        if hi - lo <= SORTED_CANDIDATES:  # all of them by their distance from c
            order = np.argsort(dist[lo:hi], kind="mergesort")
            rows[lo:hi] = rows[lo:hi][order]
            dist[lo:hi] = dist[lo:hi][order]
            continue
        for j in range(lo, min(lo + k, hi)):  # the k nearest to c first, in order
            near = j
            for t in range(j + 1, hi):
                if dist[t] < dist[near]:
                    near = t
            rows[j], rows[near] = rows[near], rows[j]
            dist[j], dist[near] = dist[near], dist[j]
    return indptr, rows, dist


@njit(cache=True)
def hander_costs(
    p_O, n_O, kind, prm, table, vertices, vertex_k, pairs, weights, gprm, gptr, grows, gdist
):  # fmt: skip
    """Eq 3.1 C_h `(B,)` of contacts p_OC, n_OC `(B, nc, 3)` (heuristics.hander_cost).

    weights = (k_d, k_a, k_c, k_o); c_v sums the `vertex_k` nearest of `vertices`,
    among the candidates of the contact's cell of the vertex grid (gprm = origin, cell,
    shape; `vertex_candidates` gptr, grows, gdist; those that cannot be nearer than the
    k-th so far skipped by their distance from the cell's centre, the rest of a sorted
    cell with them), or, outside it or without a grid (empty gptr), all of them. Exact
    either way: the same k smallest distances, so the same c_v to the bit. Also returns
    the outward normals n_OS.
    """
    B, nc = p_O.shape[0], p_O.shape[1]
    k_d, k_a, k_c, k_o = weights[0], weights[1], weights[2], weights[3]
    out = np.empty(B)
    n_S = np.empty((B, nc, 3))
    best = np.empty(max(vertex_k, 1))
    grid = gptr.shape[0] > 0
    for b in range(B):
        c_d = 0.0
        c_a = 0.0
        c_v = 0.0
        for i in range(nc):
            r = closest(kind, prm, table, p_O[b, i, 0], p_O[b, i, 1], p_O[b, i, 2])
            n_S[b, i, 0], n_S[b, i, 1], n_S[b, i, 2] = r[3], r[4], r[5]
            c_d += abs(r[6])
            c_a += _angle(n_O[b, i, 0], n_O[b, i, 1], n_O[b, i, 2], -r[3], -r[4], -r[5])
            if k_c > 0:
                cell, dq = -1, 0.0
                if grid:
                    cell, dq = _cell_of(p_O[b, i, 0], p_O[b, i, 1], p_O[b, i, 2], gprm)
                lo, hi = (gptr[cell], gptr[cell + 1]) if cell >= 0 else (0, vertices.shape[0])
                sorted_cell = hi - lo <= SORTED_CANDIDATES
                m = 0
                reach = np.inf  # a candidate farther than this from q cannot enter
                for r in range(lo, hi):
                    # gdist is float32: 1e-7 relative covers its rounding (2^-24)
                    if cell >= 0 and gdist[r] * (1.0 - 1e-7) - dq > reach:
                        if sorted_cell:  # and every later one
                            break
                        continue
                    v = grows[r] if cell >= 0 else r
                    dx = p_O[b, i, 0] - vertices[v, 0]
                    dy = p_O[b, i, 1] - vertices[v, 1]
                    dz = p_O[b, i, 2] - vertices[v, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if m < vertex_k:
                        m += 1
                    elif d2 >= best[m - 1]:
                        continue
                    j = m - 1
                    while j > 0 and best[j - 1] > d2:
                        best[j] = best[j - 1]
                        j -= 1
                    best[j] = d2
                    if m == vertex_k:  # with a margin for the rounding of the distances
                        reach = math.sqrt(best[m - 1]) * (1.0 + 1e-9) + 1e-12
                for j in range(vertex_k):
                    c_v += math.sqrt(best[j]) * (1.0 / (j + 1))
        cost = k_d * c_d + k_a * c_a
        if k_c > 0:
            cost = cost + k_c * c_v
        if k_o > 0:
            c_o = 0.0
            for p in range(pairs.shape[0]):
                i0, i1 = pairs[p, 0], pairs[p, 1]
                c_o += _angle(
                    n_S[b, i0, 0], n_S[b, i0, 1], n_S[b, i0, 2],
                    n_S[b, i1, 0], n_S[b, i1, 1], n_S[b, i1, 2],
                )  # fmt: skip
            cost = cost + k_o * -c_o
        out[b] = cost
    return out, n_S


@njit(cache=True)
def receiver_costs(c_h, p_h, p_r, g_h, X, target, k_dg, k_ag):
    """Eq 3.6 C_r = C_h + k_dg c_dg + k_ag c_ag `(B,)` (heuristics.receiver_cost).

    c_h `(B,)` eq 3.1 of the receiver's contacts p_r `(B, nr, 3)`; p_h `(nh, 3)` the
    hander's contacts; c_dg = -sum_ij |p_h_i - p_r_j| (eq 3.7, negated: maximized);
    c_ag = |angle(g_h, z of X_OG) - target| (eq 3.8) with g_h `(3,)` the hander's
    approach axis and X `(B, 4, 4)` the receiver palm poses.
    """
    B = c_h.shape[0]
    out = np.empty(B)
    for b in range(B):
        cost = c_h[b]
        if k_dg > 0:
            total = 0.0
            for i in range(p_h.shape[0]):
                for j in range(p_r.shape[1]):
                    dx = p_h[i, 0] - p_r[b, j, 0]
                    dy = p_h[i, 1] - p_r[b, j, 1]
                    dz = p_h[i, 2] - p_r[b, j, 2]
                    total += math.sqrt(dx * dx + dy * dy + dz * dz)
            cost = cost + k_dg * -total
        if k_ag > 0:
            angle = _angle(g_h[0], g_h[1], g_h[2], X[b, 0, 2], X[b, 1, 2], X[b, 2, 2])
            cost = cost + k_ag * abs(angle - target)
        out[b] = cost
    return out


SPHERE_SLACK = 1e-9
"""[m] by which a link's bounding sphere must clear the object's bounding sphere and the
table before `collisions` skips the link (covers the rounding of the two placements)."""


@njit(cache=True)
def _link_in_O(R, flat, link, XL):
    """X_OL = X_OG X_GL, top three rows, into `XL (3, 4)`: R = X_OG `(4, 4)`, `flat` the
    link poses' top three rows, 12 per link (`GripperModel.link_poses`)."""
    o = 12 * link
    for r in range(3):
        for c in range(4):
            v = R[r, 0] * flat[o + c] + R[r, 1] * flat[o + 4 + c] + R[r, 2] * flat[o + 8 + c]
            XL[r, c] = v + R[r, 3] if c == 3 else v


@njit(cache=True)
def _placed(XL, p, i):
    """Row i of `p (m, 3)` placed by XL `(3, 4)` (the top rows of a pose): (x, y, z)."""
    px, py, pz = p[i, 0], p[i, 1], p[i, 2]
    x = XL[0, 0] * px + XL[0, 1] * py + XL[0, 2] * pz + XL[0, 3]
    y = XL[1, 0] * px + XL[1, 1] * py + XL[1, 2] * pz + XL[1, 3]
    z = XL[2, 0] * px + XL[2, 1] * py + XL[2, 2] * pz + XL[2, 3]
    return x, y, z


@njit(cache=True)
def _inside(x, y, z, r2, center, half, kind, prm, table, margin):
    """Whether p_O = (x, y, z) lies deeper than `margin` [m] inside the object: never
    outside the bounding sphere (radius^2 `r2`) or box (`center`, `half`), else by the
    exact signed distance of `closest`."""
    if x * x + y * y + z * z >= r2:
        return False
    if (
        abs(x - center[0]) >= half[0]
        or abs(y - center[1]) >= half[1]
        or abs(z - center[2]) >= half[2]
    ):
        return False
    return closest(kind, prm, table, x, y, z)[6] < -margin


LIPSCHITZ_GRID = 2.0
"""A bound of the voxel field's Lipschitz constant (`_grid`): its nodes hold the exact,
1-Lipschitz signed distance, so each partial derivative of the trilinear interpolation
is at most 1 (sqrt(3) in all); clamping to the grid and adding the distance to it keeps
it within 2."""


@njit(cache=True)
def ball_outside(kind, prm, table, cx, cy, cz, reach, margin):
    """Whether no point within `reach` [m] of (cx, cy, cz) in O lies deeper than
    `margin` inside the object by `_inside`'s signed distance d: d(p) >= d(c) - L |p - c|
    with L = 1 for the primitives' exact distance and `LIPSCHITZ_GRID` for the grid's."""
    lipschitz = LIPSCHITZ_GRID if kind == SHAPE_GRID else 1.0
    return closest(kind, prm, table, cx, cy, cz)[6] >= lipschitz * reach - margin


@njit(cache=True)
def collisions(
    X, q, cols, indptr, rows, vals, starts, p_L, p_LB, r_LB, has_table, n_table, h_table,
    kind, prm, table, radius, center, half, margin,
):  # fmt: skip
    """`(B,)` bool: a surface sample of grasp b is below the table top or inside the object.

    The gripper's collision samples, link by link (`cost_models`' surface tables: the
    link poses X_GL from the sparse pose table `indptr`, `rows`, `vals` of the monomials
    `cols`, then link l's samples `p_L[starts[l]:starts[l + 1]]` placed by X_OG X_GL),
    tested one at a time: n_table . p < h_table is below the table (if `has_table`),
    then `_inside`'s test; a grasp stops at its first bad sample. A link whose samples'
    bounding sphere (`p_LB`, `r_LB` in its frame) lies outside the object's bounding
    sphere `radius` and above the table by `SPHERE_SLACK` has no bad sample and is
    skipped.
    """
    B, nj = q.shape
    bad = np.zeros(B, dtype=np.bool_)
    U = np.empty(3 * nj + 1)
    mono = np.empty(cols.shape[0])
    flat = np.empty(indptr.shape[0] - 1)
    XL = np.empty((3, 4))
    r2 = radius * radius
    n_norm = math.sqrt(n_table[0] ** 2 + n_table[1] ** 2 + n_table[2] ** 2)
    for b in range(B):
        _monomials(q[b], cols, U, mono)
        _apply(mono, indptr, rows, vals, flat)
        R = X[b]
        for link in range(starts.shape[0] - 1):
            if starts[link] == starts[link + 1]:
                continue
            _link_in_O(R, flat, link, XL)
            cx, cy, cz = _placed(XL, p_LB, link)
            reach = r_LB[link] + SPHERE_SLACK
            off_object = math.sqrt(cx * cx + cy * cy + cz * cz) >= radius + reach
            above_table = not has_table
            if not above_table:
                above = cx * n_table[0] + cy * n_table[1] + cz * n_table[2] - n_norm * reach
                above_table = above >= h_table
            if off_object and above_table:
                continue
            if not off_object:
                off_object = ball_outside(kind, prm, table, cx, cy, cz, reach, margin)
                if off_object and above_table:
                    continue
            for i in range(starts[link], starts[link + 1]):
                x, y, z = _placed(XL, p_L, i)
                if not above_table and (x * n_table[0] + y * n_table[1] + z * n_table[2] < h_table):
                    bad[b] = True
                    break
                if not off_object and _inside(x, y, z, r2, center, half, kind, prm, table, margin):
                    bad[b] = True
                    break
            if bad[b]:
                break
    return bad


@njit(cache=True)
def _closest_on_triangle(qx, qy, qz, a, ab, ac):
    """Closest point on triangle (a, a + ab, a + ac) to q and its Voronoi region code.

    Ericson, Real-Time Collision Detection §5.1.5, as objects._closest_on_triangles:
    0 face, 1/2/3 vertex a/b/c, 4 edge ab, 5 edge ac, 6 edge bc.
    """
    apx, apy, apz = qx - a[0], qy - a[1], qz - a[2]
    d1 = ab[0] * apx + ab[1] * apy + ab[2] * apz
    d2 = ac[0] * apx + ac[1] * apy + ac[2] * apz
    if d1 <= 0 and d2 <= 0:
        return a[0], a[1], a[2], 1
    abab = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
    acab = ac[0] * ab[0] + ac[1] * ab[1] + ac[2] * ab[2]
    acac = ac[0] * ac[0] + ac[1] * ac[1] + ac[2] * ac[2]
    d3 = d1 - abab
    d4 = d2 - acab
    if d3 >= 0 and d4 <= d3:
        return a[0] + ab[0], a[1] + ab[1], a[2] + ab[2], 2
    d5 = d1 - acab
    d6 = d2 - acac
    if d6 >= 0 and d5 <= d6:
        return a[0] + ac[0], a[1] + ac[1], a[2] + ac[2], 3
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        t = d1 / (d1 - d3)
        return a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2], 4
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        t = d2 / (d2 - d6)
        return a[0] + t * ac[0], a[1] + t * ac[1], a[2] + t * ac[2], 5
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 >= d3 and d5 >= d6:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        s = 1.0 - t
        return (
            a[0] + s * ab[0] + t * ac[0],
            a[1] + s * ab[1] + t * ac[1],
            a[2] + s * ab[2] + t * ac[2],
            6,
        )
    denom = va + vb + vc
    s = vb / denom
    t = vc / denom
    return (
        a[0] + s * ab[0] + t * ac[0],
        a[1] + s * ab[1] + t * ac[1],
        a[2] + s * ab[2] + t * ac[2],
        0,
    )


@njit(cache=True)
def mesh_distances(nodes, a, ab, ac, pseudo, centroid, rho, block_centre, block_radius):
    """Exact signed distance and outward normal `(M, 4)` of points to a closed mesh.

    The faces come in blocks of `MESH_BLOCK` consecutive faces (spatially sorted), each
    with a bounding ball (`block_centre`, `block_radius`); a block, then a face (ball
    around its centroid of radius `rho`), is skipped when it lies farther than the best
    face so far, so a query costs O(F / MESH_BLOCK) plus a few faces. The previous
    point's best face seeds the bound (batches come in neighbouring order). Signs from
    the angle-weighted pseudo-normals `pseudo (F, 7, 3)` of the region codes.
    """
    m = nodes.shape[0]
    nf = a.shape[0]
    nb = block_centre.shape[0]
    out = np.empty((m, 4))
    seed = 0
    for i in range(m):
        qx, qy, qz = nodes[i, 0], nodes[i, 1], nodes[i, 2]
        px, py, pz, reg = _closest_on_triangle(qx, qy, qz, a[seed], ab[seed], ac[seed])
        best2 = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
        bf, bx, by, bz, br = seed, px, py, pz, reg
        best = math.sqrt(best2)
        for blk in range(nb):
            cx = qx - block_centre[blk, 0]
            cy = qy - block_centre[blk, 1]
            cz = qz - block_centre[blk, 2]
            lim = best + block_radius[blk]
            if cx * cx + cy * cy + cz * cz > lim * lim:
                continue
            for f in range(blk * MESH_BLOCK, min((blk + 1) * MESH_BLOCK, nf)):
                cx, cy, cz = qx - centroid[f, 0], qy - centroid[f, 1], qz - centroid[f, 2]
                lim = best + rho[f]
                if cx * cx + cy * cy + cz * cz > lim * lim:
                    continue
                px, py, pz, reg = _closest_on_triangle(qx, qy, qz, a[f], ab[f], ac[f])
                d2 = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
                if d2 < best2:
                    best2, best = d2, math.sqrt(d2)
                    bf, bx, by, bz, br = f, px, py, pz, reg
        seed = bf
        dx, dy, dz = qx - bx, qy - by, qz - bz
        n = pseudo[bf, br]
        d = -best if dx * n[0] + dy * n[1] + dz * n[2] < 0 else best
        nx, ny, nz = _outward(dx, dy, dz, d, n[0], n[1], n[2])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = d, nx, ny, nz
    return out


CACHE_STAMP = "handoff_kernels.sources.sha256"
"""The file in `__pycache__` holding the digest of the compiled modules' sources."""


def _cache_dir() -> Path:
    """numba's cache of this package's kernels: `__pycache__` beside this file."""
    return Path(__file__).resolve().parent / "__pycache__"


def compiled_sources() -> list[Path]:
    """This package's modules that define numba kernels, in name order."""
    here = Path(__file__).resolve().parent
    return [p for p in sorted(here.glob("*.py")) if "@njit" in p.read_text(encoding="utf-8")]


def sources_digest() -> str:
    """sha256 of the compiled modules' names and sources."""
    h = hashlib.sha256()
    for p in compiled_sources():
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def drop_stale_cache(cache: Path | None = None, digest: str | None = None) -> int:
    """Remove numba's cached kernels (`*.nbi`, `*.nbc` in `cache`, default this package's
    `__pycache__`) unless they were compiled from the sources of `digest` (default
    `sources_digest()`), as `CACHE_STAMP` there says; returns how many files were
    removed. `warm` writes the stamp once every kernel is compiled."""
    cache = _cache_dir() if cache is None else cache
    stamp = cache / CACHE_STAMP
    digest = sources_digest() if digest is None else digest
    if stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == digest:
        return 0
    stale = [*cache.glob("*.nbi"), *cache.glob("*.nbc")]
    for f in stale:
        f.unlink(missing_ok=True)
    stamp.unlink(missing_ok=True)
    return len(stale)


def warm() -> None:
    """Compile every kernel (on small inputs of every object kind) into numba's cache,
    after dropping a cache compiled from other sources (`drop_stale_cache`)."""
    drop_stale_cache()
    _compile_all()
    cache = _cache_dir()
    if cache.is_dir():
        (cache / CACHE_STAMP).write_text(sources_digest() + "\n", encoding="utf-8")


def _compile_all() -> None:
    f8 = np.zeros
    cols = np.zeros((2, 2), dtype=np.intp)
    ptr_c, rows_c, vals_c = sparse_columns(np.ones((2, 36)))
    ptr_s, rows_s, vals_s = sparse_columns(np.ones((2, 24)))  # two links' poses
    starts, p_L = np.array([0, 1, 2], dtype=np.intp), np.zeros((2, 3))
    surface = (cols, ptr_s, rows_s, vals_s, starts, p_L, f8((2, 3)), np.ones(2))
    s = np.zeros((2, 8))
    X, q, p_O, n_O = grasp_contacts(
        s, np.ones(3), 1.0, 0.0, 0.1, 1.0, f8(6), f8((2, 6)), -np.ones(6), np.ones(6),
        cols, ptr_c, rows_c, vals_c,
    )  # fmt: skip
    pairs = np.array([[0, 1]], dtype=np.intp)
    shapes = [
        (SHAPE_BOX, np.ones(3), f8((0, 2))),
        (SHAPE_PRISM, np.array([4.0, 1.0, 1.0, 1.0]), np.ones((4, 2))),
        (SHAPE_SPHERE, np.ones(1), f8((0, 2))),
        (SHAPE_GRID, np.array([0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0]), np.ones((8, 4))),
    ]
    for kind, prm, table in shapes:
        gprm = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
        for grid in (NO_VERTEX_GRID, (gprm, *vertex_candidates(f8((1, 3)), f8((3, 3)), 2, 0.1))):
            hander_costs(p_O, n_O, kind, prm, table, f8((3, 3)), 2, pairs, np.ones(4), *grid)
        closest_points(kind, prm, table, f8((2, 3)))
        receiver_costs(f8(2), f8((6, 3)), p_O, f8(3), X, 1.0, 1.0, 1.0)
        collisions(
            X, q, *surface, True, np.ones(3), 0.0, kind, prm, table, 1.0, f8(3), np.ones(3), 0.0
        )
    tri = np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    mesh_distances(
        f8((2, 3)), *tri, np.ones((1, 7, 3)), f8((1, 3)), np.ones(1), f8((1, 3)), np.ones(1)
    )
    from handoff_core import ik_kernel  # the arm's IK descent (arm.ArmModel)

    ik_kernel.warm()
    from handoff_core import annealing_kernels  # the annealer's steps (annealing.anneal)

    annealing_kernels.warm()
    from handoff_core import annealing_block  # the hander's steps in one loop

    annealing_block.warm()
    from handoff_core import closing_kernels  # the closing's contact test

    closing_kernels.warm()
    from handoff_core import ray_kernels  # the antipodal seeds' rays

    ray_kernels.warm()


def main(argv: list[str] | None = None) -> int:
    """`python -m handoff_core.kernels --warm`: fill numba's cache with every kernel."""
    args = sys.argv[1:] if argv is None else argv
    if args != ["--warm"]:
        print("usage: python -m handoff_core.kernels --warm", file=sys.stderr)
        return 2
    warm()
    print("handoff_core.kernels: compiled kernels cached")
    return 0


if __name__ == "__main__":
    sys.exit(main())
