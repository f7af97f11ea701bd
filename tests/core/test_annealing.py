"""VFSR (eqs 3.11-3.13) on test functions with known minima, avoid list, archive."""

import math

import numpy as np
import pytest

from handoff_core.annealing import (
    Schedule,
    accept_moves,
    anneal,
    neighbors,
    temperature,
)
from handoff_core.errors import PlanningError

D = 8
X_MIN = np.array([0.31, -0.42, 0.55, -0.12, 0.07, -0.63, 0.24, 0.48])


def sphere(x):
    return np.sum((x - X_MIN) ** 2, axis=1)


def rastrigin(x):
    # local minima about 1/3 apart in every coordinate, barriers 0.4 high
    z = x - X_MIN
    return np.sum(z**2 + 0.2 * (1.0 - np.cos(6.0 * np.pi * z)), axis=1)


def test_temperature_follows_eq_3_11():
    # T0 exp(-c k^(1/D)): k = 16, D = 4 -> 2 exp(-2); k = 81, c = 0.5 -> exp(-1.5)
    assert temperature(16, 2.0, 4) == pytest.approx(2.0 * math.exp(-2.0))
    assert temperature(81, 1.0, 4, c=0.5) == pytest.approx(math.exp(-1.5))
    k = np.array([1, 256, 6561])
    np.testing.assert_allclose(temperature(k, 1.0, 8), np.exp(-np.array([1.0, 2.0, 3.0])))


def test_schedule_reaches_final_ratio_at_last_step():
    sched = Schedule(final_generate=1e-3, final_accept=1e-5)
    c_gen, c_acc = sched.constants(D, 500)
    assert temperature(500, 1.0, D, c_gen) == pytest.approx(1e-3)
    assert temperature(500, 3.0, D, c_acc) == pytest.approx(3e-5)
    assert Schedule(c_generate=1.0).constants(D, 500)[0] == 1.0
    with pytest.raises(PlanningError):
        Schedule(final_accept=1.5)


def test_neighbors_stay_in_bounds():
    rng = np.random.default_rng(0)
    states = rng.choice([-0.999, 0.999, 0.0], size=(4000, D))
    for T in (5.0, 1.0, 0.1):
        out = neighbors(states, T, rng)
        assert out.shape == states.shape
        assert np.all(np.abs(out) <= 1.0)
    periodic = np.zeros(D, dtype=bool)
    periodic[0] = True
    out = neighbors(states, np.full(4000, 2.0), rng, periodic)
    assert np.all(np.abs(out) <= 1.0)


def test_neighbor_steps_log_uniform_with_median_T():
    # eq 3.12: |step| = T (1 + 1/T)^R, R ~ U(-1, 1): median T, min T^2/(1+T), random sign
    rng = np.random.default_rng(1)
    T = 0.01
    step = neighbors(np.zeros((20000, 1)), T, rng)[:, 0]
    assert np.median(np.abs(step)) == pytest.approx(T, rel=0.1)
    assert np.abs(step).min() >= T * T / (1 + T) * (1 - 1e-9)
    assert 0.47 < np.mean(step > 0) < 0.53


def test_acceptance_eq_3_13_and_infeasible_states():
    rng = np.random.default_rng(2)
    n = 20000
    ones = np.ones(n)
    inf = np.full(n, np.inf)
    assert accept_moves(ones, 0.5 * ones, 1.0, rng).all()  # better: always
    # worse by T: accepted with probability exp(-1) = 0.368
    assert np.mean(accept_moves(ones, 2.0 * ones, 1.0, rng)) == pytest.approx(
        math.exp(-1.0), abs=0.015
    )
    assert not accept_moves(ones, inf, 1e6, rng).any()  # feasible -> infeasible: never
    assert accept_moves(inf, 1e9 * ones, 1e-9, rng).all()  # infeasible -> feasible: always
    assert accept_moves(inf, inf, 1.0, rng).all()  # random walk through infeasible


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_finds_sphere_minimum(seed):
    res = anneal(sphere, D, n_iterations=20000, n_chains=16, seed=seed)
    assert np.max(np.abs(res.states[0] - X_MIN)) < 0.04
    assert res.costs[0] == pytest.approx(sphere(res.states[:1])[0])


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_finds_rastrigin_global_minimum(seed):
    res = anneal(rastrigin, D, n_iterations=20000, n_chains=16, seed=seed)
    # the nearest side minimum is ~0.33 away in some coordinate
    assert np.max(np.abs(res.states[0] - X_MIN)) < 0.05
    assert res.costs[0] < 0.05


def test_same_seed_same_result_different_seed_differs():
    kw = dict(n_iterations=3000, n_chains=8)
    a = anneal(rastrigin, D, seed=11, **kw)
    b = anneal(rastrigin, D, seed=11, **kw)
    c = anneal(rastrigin, D, seed=12, **kw)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.costs, b.costs)
    np.testing.assert_array_equal(a.history_best, b.history_best)
    assert not np.array_equal(a.states[0], c.states[0])


def test_budget_history_and_progress():
    calls = []
    rows = []

    def counted(x):
        rows.append(x.shape[0])
        return sphere(x)

    res = anneal(
        counted,
        D,
        n_iterations=1000,
        n_chains=64,
        seed=0,
        progress=lambda stage, f, best: calls.append((stage, f, best)),
        stage="test annealing",
    )
    # 1000 = 64 initial + 14 full batches + one batch of 40
    assert sum(rows) == 1000 == res.n_evaluations
    assert rows[-1] == 40
    assert res.history_evaluations[0] == 64 and res.history_evaluations[-1] == 1000
    assert np.all(np.diff(res.history_best) <= 0)
    assert res.history_best[-1] == pytest.approx(res.costs[0])
    assert {stage for stage, _, _ in calls} == {"test annealing"}
    fractions = [f for _, f, _ in calls]
    assert 9 <= len(fractions) <= 11 and fractions[-1] == 1.0
    assert fractions == sorted(fractions)


def test_keep_returns_distinct_sorted_states():
    res = anneal(rastrigin, D, n_iterations=5000, n_chains=16, seed=0, keep=6, distinct_radius=0.2)
    assert res.states.shape == (6, D)
    assert np.all(np.diff(res.costs) >= 0)
    dist = np.linalg.norm(res.states[:, None] - res.states[None], axis=-1)
    assert dist[np.triu_indices(6, 1)].min() > 0.2
    np.testing.assert_allclose(res.costs, rastrigin(res.states))


def test_infinite_cost_region_never_returned():
    # the unconstrained minimum X_MIN has x0 = 0.31 > 0: the optimum is on x0 = 0
    def walled(x):
        return np.where(x[:, 0] > 0.0, np.inf, sphere(x))

    res = anneal(walled, D, n_iterations=10000, n_chains=16, seed=0, keep=8)
    assert res.states.shape[0] == 8
    assert np.all(res.states[:, 0] <= 0.0)
    assert np.all(np.isfinite(res.costs))
    assert res.states[0, 0] > -0.05


def two_basins(x):
    # global minimum at A (cost 0), a second basin at B (cost 0.05)
    a = np.sum((x - 0.5) ** 2, axis=1)
    b = np.sum((x + 0.5) ** 2, axis=1) + 0.05
    return np.minimum(a, b)


def test_avoid_list_steers_away_from_rejected_region():
    def feasible(s):  # an "IK check" rejecting the region around A
        return bool(np.linalg.norm(s - 0.5) > 0.6)

    res = anneal(
        two_basins,
        D,
        n_iterations=20000,
        n_chains=16,
        seed=0,
        check_fn=feasible,
        check_interval=50,
        avoid_radius=0.5,
    )
    assert res.n_checks > 20000 // 50 - 1
    assert len(res.avoid_list) > 0
    assert not any(feasible(s) for s in res.avoid_list)
    assert all(feasible(s) for s in res.states)
    # best states sit in B's basin, not merely at the edge of A's
    assert np.max(np.abs(res.states[0] + 0.5)) < 0.1

    # the same run without a check finds A
    free = anneal(two_basins, D, n_iterations=20000, n_chains=16, seed=0)
    assert np.max(np.abs(free.states[0] - 0.5)) < 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_avoid_radius_makes_chains_jump_away(seed):
    # Only 19 checks in the run, too few to check every chain in A's basin.
    # With a 0.5 avoid radius one rejected state near A repels every chain
    # that converges there, so even unverified results end in B; with a tiny
    # radius the unchecked chains stay in A.
    def feasible(s):
        return bool(np.linalg.norm(s - 0.5) > 0.6)

    kw = dict(
        n_iterations=20000,
        n_chains=16,
        seed=seed,
        check_fn=feasible,
        check_interval=1000,
        verify_final=False,
    )
    res = anneal(two_basins, D, avoid_radius=0.5, **kw)
    assert res.n_jumps > 0
    assert all(feasible(s) for s in res.states)
    assert np.max(np.abs(res.states[0] + 0.5)) < 0.1
    near = np.linalg.norm(res.states[:, None] - res.avoid_list[None], axis=-1) < 0.5
    assert not near.any()
    tiny = anneal(two_basins, D, avoid_radius=1e-6, **kw)
    assert np.max(np.abs(tiny.states[0] - 0.5)) < 0.1


def test_always_infeasible_check_terminates():
    res = anneal(
        sphere,
        D,
        n_iterations=2000,
        n_chains=8,
        seed=0,
        check_fn=lambda s: False,
        check_interval=100,
        max_jump_tries=3,
    )
    assert res.states.shape == (0, D)
    # each periodic check costs 1 + 3 jump tries; the final check tries the archive
    assert res.n_checks <= (2000 // 100) * 4 + 40 + 200


def test_initial_state_is_used():
    res = anneal(sphere, D, n_iterations=200, n_chains=8, seed=0, initial=X_MIN[None])
    assert res.costs[0] == 0.0
    np.testing.assert_array_equal(res.states[0], X_MIN)


def test_input_errors():
    with pytest.raises(PlanningError):
        anneal(sphere, D, n_iterations=10, n_chains=16, seed=0)
    with pytest.raises(PlanningError):
        anneal(lambda x: np.zeros(3), D, n_iterations=100, n_chains=16, seed=0)
    with pytest.raises(PlanningError):
        anneal(sphere, D, n_iterations=100, n_chains=4, seed=0, initial=np.full((1, D), 2.0))


def test_nothing_feasible_gives_no_states():
    result = anneal(
        lambda s: np.sum(s * s, axis=1),
        3,
        n_iterations=400,
        seed=0,
        n_chains=8,
        feasible_fn=lambda s: np.zeros(s.shape[0], dtype=bool),
    )
    assert result.states.shape == (0, 3)
    assert result.costs.shape == (0,)


def test_lazy_feasibility_keeps_only_feasible_states():
    # the half space x0 < 0 is infeasible; the unconstrained minimum at the origin is on its edge
    result = anneal(
        lambda s: np.sum((s + 0.5) ** 2, axis=1),
        3,
        n_iterations=4000,
        seed=1,
        n_chains=8,
        keep=5,
        feasible_fn=lambda s: s[:, 0] >= 0.0,
    )
    assert result.states.shape[0] > 0
    assert np.all(result.states[:, 0] >= 0.0)
    np.testing.assert_allclose(result.states[0], [0.0, -0.5, -0.5], atol=0.05)
