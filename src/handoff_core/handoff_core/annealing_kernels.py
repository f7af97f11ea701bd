"""Compiled per-step work of the VFSR annealer (numba, `@njit(cache=True)`), thesis §3.6.

`annealing.anneal` runs a batch step of `n_chains` chains as a handful of small numpy
calls per piece; on batches of 32 chains in D = 8 their Python overhead was about half
of the annealing. These kernels do the same arithmetic in one pass per batch:

- `propose`: eq 3.11's temperatures in each chain's own step count (one root k^(1/D)
  shared by generation and acceptance), eq 3.12's neighbours, folded back into
  [-1, 1] (reflected at the bounds, periodic variables wrapped), and the pending jumps;
- `accept`, `accept_step`: eq 3.13's test exp((c_c - c_n) / T) > R(0, 1) as
  log(R') < delta with R' = 1 - R, and the infinite-cost conventions of
  `annealing.accept_moves`; `screen`: the lazy feasibility test's verdicts;
- `apply_moves`, `offer`: the chains' masked updates and the archive's candidate buffer;
- `near`, `hits`, `merge`: the avoid list's "within radius" query and the archive's
  greedy non-maximum suppression, in the periodic embedding of `annealing` (a periodic
  variable x of period 2 as the point (cos(pi x), sin(pi x)) / pi, whose chord is the
  wrapped difference for small differences);
- `find_rows`: the cost models' lookup of the screened proposals in the last batch.

The uniforms are drawn by the caller with numpy's generator, in the order and shapes
the numpy implementation drew them, and passed in: a seed gives the same runs. Every
elementwise operation is the one numpy did (same operands in the same order, IEEE
arithmetic, the C library's exp, log, log1p, pow, sin and cos), so states and costs are
bit for bit those of the numpy formulation wherever numpy also calls the C library (its
own vectorized float64 exp and log serve AVX-512 machines only; there they may differ in
the last bit). Sums of squares (squared distances compared against a radius) are
accumulated in index order, not numpy's or BLAS' vectorized order, which can decide a
comparison lying within an ulp of the radius the other way. `handoff plan`'s
plans came out bit-identical to the numpy formulation's on an AVX2 machine;
tests/core/test_annealing_kernels.py checks each kernel against a numpy reference.

States are normalized coordinates in [-1, 1]; temperatures in normalized coordinates
(generation) or cost units (acceptance).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _mod(x, m):
    """x mod m with the sign of m (numpy's `np.mod` on floats: fmod, then shifted by m)."""
    r = np.fmod(x, m)
    if r != 0.0:
        if (m < 0.0) != (r < 0.0):
            r += m
    else:
        r = math.copysign(0.0, m)
    return r


@njit(cache=True)
def fold_value(x, wrap):
    """x mapped back into [-1, 1]: reflected at the bounds, or wrapped (period 2)."""
    if not abs(x) > 1.0:
        return x
    if wrap:
        return _mod(x + 1.0, 2.0) - 1.0
    y = _mod(x + 1.0, 4.0)
    return (4.0 - y if y > 2.0 else y) - 1.0


@njit(cache=True)
def fold(states, periodic, out):
    """`out (B, D)` = `states (B, D)` folded into [-1, 1] (`periodic (D,)` bool wraps)."""
    for b in range(states.shape[0]):
        for d in range(states.shape[1]):
            out[b, d] = fold_value(states[b, d], periodic[d])


@njit(cache=True)
def neighbors(states, T, u, periodic, out):
    """Eq 3.12 into `out (B, D)`: states + sgn(u0 - 1/2) T (1 + 1/T)^(2 u1 - 1), folded.

    `T (B,)` generation temperature per chain, `u (2, B, D)` uniforms in [0, 1).
    """
    for b in range(states.shape[0]):
        t = T[b]
        lg = math.log1p(1.0 / t)
        for d in range(states.shape[1]):
            step = t * math.exp((2.0 * u[1, b, d] - 1.0) * lg)
            x = states[b, d] + math.copysign(step, u[0, b, d] - 0.5)
            out[b, d] = fold_value(x, periodic[d])


@njit(cache=True)
def propose(
    states, steps, nb, inv_D, t0_gen, c_gen, t0_acc, c_acc, u, periodic,
    pending, jump_states, proposals, T_acc, jumped,
):  # fmt: skip
    """One batch's proposals of the first `nb` chains; returns the number of jumps.

    Counts a step for each chain (`steps (B,)` int, in place), takes eq 3.11's
    T = T0 exp(-c k^(1/D)) for generation and acceptance (`T_acc (B,)`, out), writes
    eq 3.12's neighbours to `proposals (nb, D)` (out) or, for a chain with a pending
    jump, its `jump_states` row; `jumped (nb,)` (out) marks these, `pending` is cleared.
    """
    n_jumped = 0
    D = states.shape[1]
    for b in range(nb):
        steps[b] += 1
        root = float(steps[b]) ** inv_D  # eq 3.11, shared by both temperatures
        t = t0_gen * math.exp(-c_gen * root)
        T_acc[b] = t0_acc * math.exp(-c_acc * root)
        if pending[b]:
            pending[b] = False
            jumped[b] = True
            n_jumped += 1
            for d in range(D):
                proposals[b, d] = jump_states[b, d]
            continue
        jumped[b] = False
        lg = math.log1p(1.0 / t)
        for d in range(D):
            step = t * math.exp((2.0 * u[1, b, d] - 1.0) * lg)
            x = states[b, d] + math.copysign(step, u[0, b, d] - 0.5)
            proposals[b, d] = fold_value(x, periodic[d])
    return n_jumped


@njit(cache=True)
def accept(c_current, c_new, T, r, out):
    """Eq 3.13 into `out (B,)` bool: log(1 - r) < (c_c - c_n) / T, `r (B,)` in [0, 1).

    Between two infinite costs the chain moves (delta = +inf); a nan delta (an
    infinite proposal from a feasible state, or a nan cost) never does.
    """
    for b in range(c_new.shape[0]):
        cc, cn = c_current[b], c_new[b]
        delta = math.inf if math.isinf(cc) and math.isinf(cn) else (cc - cn) / T[b]
        out[b] = math.log(1.0 - r[b]) < delta


@njit(cache=True)
def accept_step(c_current, c_raw, T, r, jumped, c_new, moved, tested):
    """`accept` of a batch step: a nan cost counts as +inf (`c_new`, out) and a jumped
    chain always moves (`moved`, out). The chains that move to a finite cost (those a
    lazy feasibility test must screen) go to `tested` (out) in order; returns how many.
    """
    m = 0
    for b in range(c_raw.shape[0]):
        c_new[b], moved[b] = accept_row(c_current[b], c_raw[b], T[b], r[b], jumped[b])
        if moved[b] and math.isfinite(c_new[b]):
            tested[m] = b
            m += 1
    return m


@njit(cache=True)
def accept_row(cc, cn, T, r, jumped):
    """One chain of `accept_step`: (its cost, nan as +inf; whether it moves)."""
    if math.isnan(cn):
        cn = math.inf
    delta = math.inf if math.isinf(cc) and math.isinf(cn) else (cc - cn) / T
    return cn, (math.log(1.0 - r) < delta) or jumped


@njit(cache=True)
def screen(tested, ok, jumped, c_new, moved, c_offer):
    """The lazy feasibility test's verdicts `ok` on the rows `tested`: an infeasible
    proposal costs +inf and is not taken (unless it is a jump); `c_offer (B,)` (out, +inf
    elsewhere) gets the costs of the tested rows, for the archive."""
    for b in range(c_offer.shape[0]):
        c_offer[b] = math.inf
    for i in range(tested.shape[0]):
        b = tested[i]
        if ok[i]:
            c_offer[b] = c_new[b]
        else:
            c_new[b] = math.inf
            moved[b] = moved[b] and jumped[b]


@njit(cache=True)
def apply_moves(states, costs, proposals, c_new, moved, c_offer):
    """Moved chains take their proposal and its cost; returns min(c_offer) (inf if empty)."""
    best = math.inf
    for b in range(proposals.shape[0]):
        if moved[b]:
            for d in range(proposals.shape[1]):
                states[b, d] = proposals[b, d]
            costs[b] = c_new[b]
        if c_offer[b] < best:
            best = c_offer[b]
    return best


@njit(cache=True)
def offer(buf_states, buf_costs, n_buf, states, costs, threshold):
    """Append the rows with cost < `threshold` to the buffer after its `n_buf` rows.

    Returns the new fill, or -1 (buffer untouched) if they do not fit.
    """
    m = 0
    for b in range(costs.shape[0]):
        if costs[b] < threshold:  # inf and nan never pass
            m += 1
    if m == 0:
        return n_buf
    if n_buf + m > buf_costs.shape[0]:
        return -1
    k = n_buf
    for b in range(costs.shape[0]):
        if costs[b] < threshold:
            for d in range(states.shape[1]):
                buf_states[k, d] = states[b, d]
            buf_costs[k] = costs[b]
            k += 1
    return k


@njit(cache=True)
def embed_row(x, periodic, out):
    """The embedding of one state `x (D,)` into `out`: the other variables, then
    cos(pi x_p) / pi and sin(pi x_p) / pi of the periodic ones."""
    k = 0
    for d in range(x.shape[0]):
        if not periodic[d]:
            out[k] = x[d]
            k += 1
    for d in range(x.shape[0]):
        if periodic[d]:
            out[k] = math.cos(math.pi * x[d]) / math.pi
            k += 1
    for d in range(x.shape[0]):
        if periodic[d]:
            out[k] = math.sin(math.pi * x[d]) / math.pi
            k += 1


@njit(cache=True)
def embed(states, periodic, n_emb):
    """`(B, n_emb)` embeddings of `states (B, D)` (see `embed_row`)."""
    out = np.empty((states.shape[0], n_emb))
    for b in range(states.shape[0]):
        embed_row(states[b], periodic, out[b])
    return out


@njit(cache=True)
def _near_row(e, members, n, r2):
    for j in range(n):
        d2 = 0.0
        for k in range(e.shape[0]):
            diff = e[k] - members[j, k]
            d2 += diff * diff
        if d2 < r2:
            return True
    return False


@njit(cache=True)
def near(states, periodic, members, n, r2, out):
    """`out (B,)` bool: state b lies within sqrt(r2) of one of the first `n` rows of
    `members` (embedded, `(N, n_emb)`)."""
    e = np.empty(members.shape[1])
    for b in range(states.shape[0]):
        embed_row(states[b], periodic, e)
        out[b] = _near_row(e, members, n, r2)


@njit(cache=True)
def hits(states, moved, jumped, periodic, members, n, r2, out):
    """Chains that moved by a proposal (not a jump) into the avoid radius: their indices
    into `out`, in order; returns how many."""
    e = np.empty(members.shape[1])
    m = 0
    for b in range(moved.shape[0]):
        if moved[b] and not jumped[b]:
            embed_row(states[b], periodic, e)
            if _near_row(e, members, n, r2):
                out[m] = b
                m += 1
    return m


@njit(cache=True)
def merge(pool, pool_costs, periodic, n_emb, members, n_members, avoid_r2, capacity, r2):
    """Greedy non-maximum suppression of `pool (P, D)`: the indices (in the pool) of the
    kept states, cheapest first.

    In stable cost order, states within sqrt(avoid_r2) of the first `n_members` avoid
    rows are dropped; then the cheapest remaining state is kept and every state within
    sqrt(r2) of it dropped, until `capacity` are kept or none remain.
    """
    P = pool.shape[0]
    order = np.argsort(pool_costs, kind="mergesort")  # stable
    emb = np.empty((P, n_emb))
    alive = np.empty(P, dtype=np.int64)
    n_alive = 0
    for i in range(P):
        embed_row(pool[order[i]], periodic, emb[i])
        if not _near_row(emb[i], members, n_members, avoid_r2):
            alive[n_alive] = i
            n_alive += 1
    chosen = np.empty(min(capacity, P), dtype=np.int64)
    n_chosen = 0
    while n_chosen < capacity and n_alive > 0:
        i = alive[0]
        chosen[n_chosen] = order[i]
        n_chosen += 1
        m = 0
        for a in range(n_alive):
            j = alive[a]
            d2 = 0.0
            for k in range(n_emb):
                diff = emb[j, k] - emb[i, k]
                d2 += diff * diff
            if d2 >= r2:
                alive[m] = j
                m += 1
        n_alive = m
    return chosen[:n_chosen]


@njit(cache=True)
def find_rows(s, s_last):
    """Each row of `s (m, D)` as a row index of `s_last (B, D)`, or an empty array when a
    row is missing: for the cost models' lookup of the proposals the annealer screens
    (`cost_models.HanderCostModel.grasps`, rows of the batch just evaluated).

    Row i is matched to the first row of `s_last` with the same first coordinate, which
    must then equal it exactly in every coordinate (a nan never matches).
    """
    m, B, D = s.shape[0], s_last.shape[0], s.shape[1]
    idx = np.empty(m, dtype=np.int64)
    for i in range(m):
        j = 0
        while j < B and s_last[j, 0] != s[i, 0]:
            j += 1
        if j == B:
            return idx[:0]
        for d in range(1, D):
            if s_last[j, d] != s[i, d]:
                return idx[:0]
        idx[i] = j
    return idx


def warm() -> None:
    """Compile the kernels into numba's cache (a batch of 2 chains in D = 3)."""
    B, D = 2, 3
    s = np.zeros((B, D))
    periodic = np.array([True, False, False])
    T = np.ones(B)
    u = np.full((2, B, D), 0.5)
    out = np.empty((B, D))
    fold(s, periodic, out)
    fold_value(0.5, False)
    neighbors(s, T, u, periodic, out)
    flags = np.zeros(B, dtype=np.bool_)
    steps = np.zeros(B, dtype=np.int64)
    propose(s, steps, B, 1.0 / D, 1.0, 1.0, 1.0, 1.0, u, periodic, flags.copy(), s, out, T.copy(),
            flags.copy())  # fmt: skip
    moved = flags.copy()
    accept(T, T, T, T, moved)
    idx = np.empty(B, dtype=np.int64)
    m = accept_step(T, T, T, T, flags, T.copy(), moved, idx)
    screen(idx[:m], np.ones(m, dtype=np.bool_), flags, T.copy(), moved, T.copy())
    apply_moves(s, T.copy(), out, T, moved, T)
    offer(np.empty((4, D)), np.empty(4), 0, s, T, 2.0)
    emb = embed(s, periodic, D + 1)
    near(s, periodic, emb, B, 0.01, moved)
    hits(s, moved, flags, periodic, emb, B, 0.01, np.empty(B, dtype=np.int64))
    merge(s, T, periodic, D + 1, emb, B, 0.01, 4, 0.01)
    find_rows(s, s)
