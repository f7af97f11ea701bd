"""The annealer's compiled steps (handoff_core.annealing_kernels) against plain numpy
references: the fold at the bounds and the periodic wrap, eq 3.12's neighbours, eq 3.13's
acceptance with infinite costs, the lazy feasibility screen, the avoid list's periodic
"near" query and the archive's greedy non-maximum suppression against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core import annealing_kernels as ak
from handoff_core.annealing import _PointSet, accept_moves, near_states, neighbors

D = 8
PERIODIC = np.array([True, False, True, False, False, False, False, False])


def fold_reference(states, periodic):
    out = np.abs(states) > 1.0
    x = states[out]
    y = np.mod(x + 1.0, 4.0)
    folded = np.where(y > 2.0, 4.0 - y, y) - 1.0
    wrap = np.broadcast_to(periodic, states.shape)[out]
    folded = np.where(wrap, np.mod(x + 1.0, 2.0) - 1.0, folded)
    states = states.copy()
    states[out] = folded
    return states


def neighbors_reference(states, T, u, periodic):
    T = T[:, None]
    step = T * np.exp((2.0 * u[1] - 1.0) * np.log1p(1.0 / T))
    return fold_reference(states + np.copysign(step, u[0] - 0.5), periodic)


def accept_reference(c_current, c_new, T, r):
    with np.errstate(invalid="ignore"):
        delta = (c_current - c_new) / T
    delta = np.where(np.isinf(c_current) & np.isinf(c_new), np.inf, delta)
    return np.log(1.0 - r) < delta


def embed_reference(states, periodic):
    angle = np.pi * states[:, periodic]
    return np.concatenate(
        [states[:, ~periodic], np.cos(angle) / np.pi, np.sin(angle) / np.pi], axis=1
    )


def wrapped_distance(a, b, periodic):
    """Normalized-state distance, a periodic difference by its chord on a circle of
    circumference 2 (the module docstring of annealing)."""
    diff = a - b
    chord = 2.0 / np.pi * np.abs(np.sin(np.pi * diff / 2.0))
    return np.sqrt(np.sum(np.where(periodic, chord, diff) ** 2, axis=-1))


def test_fold_reflects_at_the_bounds_and_wraps_periodic_variables():
    rng = np.random.default_rng(0)
    edges = np.array([-1.0, 1.0, -1.0 - 1e-16, 1.0 + 2e-16, 3.0, -3.0, 5.0, 2.0, -2.0, 0.0])
    x = np.concatenate([edges, rng.uniform(-7.0, 7.0, 800 * D - edges.size)]).reshape(-1, D)
    for periodic in (PERIODIC, np.zeros(D, dtype=bool), np.ones(D, dtype=bool)):
        out = np.empty_like(x)
        ak.fold(x, periodic, out)
        np.testing.assert_array_equal(out, fold_reference(x, periodic))
        assert np.all(np.abs(out) <= 1.0)
    # reflection at the bound, wrap by the period 2
    assert ak.fold_value(1.25, False) == 0.75 and ak.fold_value(-1.25, False) == -0.75
    assert ak.fold_value(1.25, True) == -0.75 and ak.fold_value(-3.5, True) == 0.5


def test_neighbors_equal_the_numpy_formula():
    rng = np.random.default_rng(1)
    states = rng.choice([-0.999, 0.999, 0.0, 0.5], size=(300, D))
    T = np.exp(rng.uniform(np.log(1e-4), np.log(5.0), 300))
    u = np.random.default_rng(2).random((2, 300, D))
    ref = neighbors_reference(states, T, u, PERIODIC)
    out = neighbors(states, T, np.random.default_rng(2), PERIODIC)  # draws the same u
    np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-15)
    assert np.all(np.abs(out) <= 1.0)


def test_propose_temperatures_neighbours_and_jumps():
    rng = np.random.default_rng(3)
    B, nb = 12, 9
    states = rng.uniform(-1.0, 1.0, (B, D))
    steps = rng.integers(0, 5000, B)
    pending = rng.random(B) < 0.3
    jump_states = rng.uniform(-1.0, 1.0, (B, D))
    u = rng.random((2, nb, D))
    t0g, cg, t0a, ca = 1.0, 0.8, 3.5, 1.3
    k = steps[:nb] + 1
    root = np.power(k, 1.0 / D)
    T_gen, T_acc_ref = t0g * np.exp(-cg * root), t0a * np.exp(-ca * root)
    ref = neighbors_reference(states[:nb], T_gen, u, PERIODIC)
    ref[pending[:nb]] = jump_states[:nb][pending[:nb]]
    want_pending = pending.copy()
    want_pending[:nb] = False

    proposals, T_acc, jumped = np.empty((nb, D)), np.empty(B), np.empty(nb, dtype=bool)
    was_pending = pending[:nb].copy()
    n = ak.propose(states, steps, nb, 1.0 / D, t0g, cg, t0a, ca, u, PERIODIC,
                   pending, jump_states, proposals, T_acc, jumped)  # fmt: skip
    assert n == was_pending.sum()
    np.testing.assert_array_equal(jumped, was_pending)
    np.testing.assert_array_equal(pending, want_pending)
    np.testing.assert_array_equal(steps[:nb], k)
    np.testing.assert_allclose(T_acc[:nb], T_acc_ref, rtol=1e-14)
    np.testing.assert_allclose(proposals, ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(proposals[was_pending], jump_states[:nb][was_pending])


def test_acceptance_with_infinite_and_nan_costs():
    rng = np.random.default_rng(4)
    n = 4000
    pick = np.array([np.inf, np.nan, 0.0, 1.0, 2.5, -1.0])
    cc = rng.choice(pick[[0, 2, 3, 4, 5]], n)  # a chain's own cost is never nan
    cn = np.where(rng.random(n) < 0.5, rng.choice(pick, n), rng.normal(0.0, 2.0, n))
    T = np.exp(rng.uniform(-5.0, 2.0, n))
    r = rng.random(n)
    jumped = rng.random(n) < 0.1
    cn_inf = np.where(np.isnan(cn), np.inf, cn)
    want = accept_reference(cc, cn_inf, T, r) | jumped

    c_new, moved, tested = np.empty(n), np.empty(n, dtype=bool), np.empty(n, dtype=np.int64)
    m = ak.accept_step(cc, cn, T, r, jumped, c_new, moved, tested)
    np.testing.assert_array_equal(c_new, cn_inf)
    np.testing.assert_array_equal(moved, want)
    np.testing.assert_array_equal(tested[:m], np.flatnonzero(want & np.isfinite(cn_inf)))
    # the public function draws its uniforms itself: the same ones from the same seed
    np.testing.assert_array_equal(
        accept_moves(cc, cn_inf, T, np.random.default_rng(9)),
        accept_reference(cc, cn_inf, T, np.random.default_rng(9).random(n)),
    )
    inf, one = np.full(3, np.inf), np.ones(3)
    out = np.empty(3, dtype=bool)
    ak.accept(inf, inf, one, np.full(3, 0.999), out)
    assert out.all()  # random walk through infeasible states
    ak.accept(one, inf, np.full(3, 1e300), np.zeros(3), out)
    assert not out.any()  # feasible -> infeasible: never


def test_screen_drops_infeasible_proposals_unless_jumped():
    rng = np.random.default_rng(5)
    nb = 40
    c_new = rng.normal(size=nb)
    c_new[rng.random(nb) < 0.2] = np.inf
    moved = rng.random(nb) < 0.6
    jumped = rng.random(nb) < 0.2
    moved |= jumped
    tested = np.flatnonzero(moved & np.isfinite(c_new))
    ok = rng.random(tested.size) < 0.5
    # the reference: annealing.anneal's numpy formulation
    c_ref, m_ref = c_new.copy(), moved.copy()
    bad = tested[~ok]
    c_ref[bad] = np.inf
    m_ref[bad] &= jumped[bad]
    offer_ref = np.full(nb, np.inf)
    offer_ref[tested] = c_ref[tested]

    c_offer = np.empty(nb)
    ak.screen(tested, ok, jumped, c_new, moved, c_offer)
    np.testing.assert_array_equal(c_new, c_ref)
    np.testing.assert_array_equal(moved, m_ref)
    np.testing.assert_array_equal(c_offer, offer_ref)


def test_apply_moves_and_offer():
    rng = np.random.default_rng(6)
    B = 16
    states, costs = rng.uniform(-1, 1, (B, D)), rng.normal(size=B)
    proposals, c_new = rng.uniform(-1, 1, (B, D)), rng.normal(size=B)
    moved = rng.random(B) < 0.5
    s_ref, c_ref = states.copy(), costs.copy()
    s_ref[moved], c_ref[moved] = proposals[moved], c_new[moved]
    assert ak.apply_moves(states, costs, proposals, c_new, moved, c_new) == c_new.min()
    np.testing.assert_array_equal(states, s_ref)
    np.testing.assert_array_equal(costs, c_ref)

    buf_s, buf_c = np.zeros((20, D)), np.zeros(20)
    c_new[3] = np.nan
    take = c_new < 0.2
    n = ak.offer(buf_s, buf_c, 2, proposals, c_new, 0.2)
    assert n == 2 + take.sum()
    np.testing.assert_array_equal(buf_s[2:n], proposals[take])
    np.testing.assert_array_equal(buf_c[2:n], c_new[take])
    assert ak.offer(buf_s, buf_c, 19, proposals, c_new, 0.2) == -1  # does not fit
    assert ak.offer(buf_s, buf_c, 19, proposals, c_new, -np.inf) == 19  # nothing to take


def test_near_is_the_wrapped_distance():
    rng = np.random.default_rng(7)
    members = rng.uniform(-1.0, 1.0, (30, D))
    members[:10, 0] = 0.97
    # queries near members, the first 50 across the periodic seam at +-1
    queries = members[rng.integers(0, 30, 400)] + rng.normal(0.0, 0.09, (400, D))
    queries[:50] = members[rng.integers(0, 10, 50)] + rng.normal(0.0, 0.09, (50, D))
    queries[:50, 0] = -0.97 + rng.normal(0.0, 0.02, 50)
    queries = np.clip(queries, -1.0, 1.0)
    radius = 0.25
    dist = wrapped_distance(queries[:, None], members[None], PERIODIC).min(axis=1)
    keep = np.abs(dist - radius) > 1e-9  # no exact ties at the radius
    want = dist < radius
    assert 0.2 < want.mean() < 0.95 and want[:50].mean() > 0.2
    got = near_states(queries, members, radius, PERIODIC)
    np.testing.assert_array_equal(got[keep], want[keep])
    # the same as the numpy embedding's distance
    e_q, e_m = embed_reference(queries, PERIODIC), embed_reference(members, PERIODIC)
    np.testing.assert_allclose(ak.embed(queries, PERIODIC, D + 2), e_q, rtol=1e-15, atol=1e-16)
    d_emb = np.linalg.norm(e_q[:, None] - e_m[None], axis=-1).min(axis=1)
    np.testing.assert_allclose(d_emb, dist, atol=1e-12)
    points = _PointSet(D, None, capacity=2)  # grows; no periodic variables
    for m in members:
        points.add(m)
    d_plain = np.linalg.norm(queries[:, None] - members[None], axis=-1).min(axis=1)
    np.testing.assert_array_equal(points.near(queries, radius), d_plain < radius)


def nms_reference(pool, costs, periodic, avoid, avoid_radius, capacity, radius):
    """Brute force: in stable cost order, drop states near the avoid list, then keep each
    state farther than `radius` from all states kept before it."""
    order = np.argsort(costs, kind="stable")
    kept = []
    for i in order:
        if avoid.size and wrapped_distance(pool[i], avoid, periodic).min() < avoid_radius:
            continue
        if all(wrapped_distance(pool[i], pool[j], periodic) >= radius for j in kept):
            kept.append(i)
            if len(kept) == capacity:
                break
    return np.array(kept, dtype=np.int64)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_merge_is_greedy_non_maximum_suppression(seed):
    rng = np.random.default_rng(seed)
    P = 300
    centers = rng.uniform(-1.0, 1.0, (25, D))
    pool = np.clip(centers[rng.integers(0, 25, P)] + rng.normal(0.0, 0.1, (P, D)), -1.0, 1.0)
    pool[:20, 2] = np.sign(pool[:20, 2]) * rng.uniform(0.95, 1.0, 20)  # at the periodic seam
    costs = rng.normal(size=P)
    costs[rng.integers(0, P, 40)] = 0.5  # ties: stable order
    avoid = rng.uniform(-1.0, 1.0, (4, D))
    for capacity, radius, avoid_radius in ((56, 0.3, 0.4), (10, 0.1, 0.2), (500, 0.5, 0.0)):
        found = _PointSet(D, PERIODIC)
        for a in avoid:
            found.add(a)
        chosen = ak.merge(pool, costs, PERIODIC, D + 2, found.emb, found.n,
                          avoid_radius**2, capacity, radius**2)  # fmt: skip
        want = nms_reference(pool, costs, PERIODIC, avoid, avoid_radius, capacity, radius)
        np.testing.assert_array_equal(chosen, want)
        assert 0 < chosen.size <= capacity
    empty = _PointSet(D, PERIODIC)
    assert ak.merge(pool[:0], costs[:0], PERIODIC, D + 2, empty.emb, 0, 0.01, 5, 0.01).size == 0


def find_rows_reference(s, s_last):
    """The numpy lookup `cost_models.HanderCostModel.grasps` made before `find_rows`."""
    eq = s[:, 0, None] == s_last[:, 0]
    idx = eq.argmax(axis=1)
    if eq[np.arange(s.shape[0]), idx].all() and np.array_equal(s_last[idx], s):
        return idx
    return None


def test_find_rows_matches_the_numpy_lookup():
    rng = np.random.default_rng(8)
    s_last = rng.uniform(-1.0, 1.0, (32, D))
    s_last[5, 0] = s_last[9, 0]  # two rows share a first coordinate
    s_last[7, 0] = np.nan
    cases = [
        s_last[[3, 0, 31, 3]],
        s_last[[9]],  # the first row with its first coordinate is row 5: no match
        s_last[[5, 9]],
        s_last[[2, 7]],  # nan never matches
        np.where(np.arange(D) == 4, 0.5, s_last[[1, 2]]),  # one coordinate differs
        np.concatenate([s_last[[4]], rng.uniform(-1.0, 1.0, (1, D))]),
    ]
    for s in cases:
        got, want = ak.find_rows(np.ascontiguousarray(s), s_last), find_rows_reference(s, s_last)
        if want is None:
            assert got.size == 0
        else:
            np.testing.assert_array_equal(got, want)
    assert find_rows_reference(cases[0], s_last) is not None
