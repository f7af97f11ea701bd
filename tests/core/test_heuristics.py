"""Eqs 3.1-3.8 against hand computations on tiny inputs, and batch consistency."""

import math

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.heuristics import (
    HeuristicWeights,
    angle_cost,
    distance_cost,
    gripper_angle_cost,
    gripper_distance_cost,
    hander_cost,
    opposition_cost,
    receiver_cost,
    vertex_cost,
)

S45 = math.sqrt(0.5)


def test_distance_cost_sums_absolute_distances():
    # row 0: |0.01| + |-0.02| + |0| = 0.03; row 1: 0.5 + 0.5 + |-1| = 2
    d = np.array([[0.01, -0.02, 0.0], [0.5, 0.5, -1.0]])
    np.testing.assert_allclose(distance_cost(d), [0.03, 2.0])


def test_angle_cost_uses_flipped_pad_normal():
    # object normal n_OS = +z (top face) for all three contacts;
    # pad 0 points down (-z) onto it: angle(-z, -z) = 0
    # pad 1 points along +x: angle(+x, -z) = pi/2
    # pad 2 points up (+z), away from the surface: angle(+z, -z) = pi
    # sum = 3 pi / 2
    n_OS = np.array([[[0, 0, 1.0]] * 3])
    n_OC = np.array([[[0, 0, -1.0], [1.0, 0, 0], [0, 0, 1.0]]])
    np.testing.assert_allclose(angle_cost(n_OC, n_OS), [1.5 * math.pi])
    # pad tilted 45 deg from -z: angle((0, s45, -s45), -z) = pi/4
    tilted = np.array([[[0, S45, -S45]]])
    np.testing.assert_allclose(angle_cost(tilted, np.array([[[0, 0, 1.0]]])), [math.pi / 4])


def test_vertex_cost_weights_by_rank():
    # contact 0: 0.01/1 + 0.02/2 + 0.03/3 = 0.03
    # contact 1: 0.00/1 + 0.06/2 + 0.09/3 = 0.06 -> total 0.09
    d_sorted = np.array([[[0.01, 0.02, 0.03], [0.0, 0.06, 0.09]]])
    np.testing.assert_allclose(vertex_cost(d_sorted), [0.09])


def test_opposition_cost_over_pairs():
    # surface normals at contacts: +x, -x, +y; pairs (0, 1) -> pi, (0, 2) -> pi/2
    # c_o = -(pi + pi/2)
    n_OS = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]]])
    np.testing.assert_allclose(opposition_cost(n_OS, np.array([[0, 1], [0, 2]])), [-1.5 * math.pi])
    np.testing.assert_allclose(opposition_cost(n_OS, np.zeros((0, 2), int)), [0.0])
    with pytest.raises(PlanningError):
        opposition_cost(n_OS, np.array([[0, 3]]))


def test_gripper_distance_cost_negated_sum():
    # hander (0,0,0), (1,0,0); receiver (0,0,1), (0,3,4)
    # |h0-r0| = 1, |h0-r1| = 5, |h1-r0| = sqrt(2), |h1-r1| = sqrt(1 + 9 + 16) = sqrt(26)
    p_h = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    p_r = np.array([[[0.0, 0, 1], [0.0, 3, 4]]])
    expected = -(6.0 + math.sqrt(2) + math.sqrt(26))
    np.testing.assert_allclose(gripper_distance_cost(p_h, p_r), [expected])
    # a per-grasp hander batch (N, nh, 3) gives the same
    np.testing.assert_allclose(gripper_distance_cost(p_h[None], p_r), [expected])


def test_gripper_angle_cost():
    # g_h = +z; g_r = -z with G = pi -> |pi - pi| = 0
    # g_r = +x with G = pi -> |pi/2 - pi| = pi/2
    # g_r = (0, s45, s45) with G = 0 -> pi/4
    g_r = np.array([[0, 0, -1.0], [1.0, 0, 0]])
    np.testing.assert_allclose(
        gripper_angle_cost(np.array([0, 0, 1.0]), g_r, math.pi), [0.0, math.pi / 2], atol=1e-12
    )
    np.testing.assert_allclose(
        gripper_angle_cost(np.array([[0, 0, 1.0]]), np.array([[0, S45, S45]]), 0.0),
        [math.pi / 4],
    )


def _tiny_inputs():
    d = np.array([[0.01, -0.02, 0.0]])  # c_d = 0.03
    n_OS = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]]])  # c_o = -1.5 pi
    n_OC = -n_OS  # pads flat on the surface: c_a = 0
    n_OC[0, 2] = [0, 0, 1.0]  # except pad 2 at pi/2 from -n_OS: c_a = pi/2
    d_sorted = np.array([[[0.01, 0.02, 0.03]] * 3])  # 3 x 0.03 = 0.09
    pairs = np.array([[0, 1], [0, 2]])
    return d, n_OC, n_OS, d_sorted, pairs


def test_hander_cost_combines_eq_3_1():
    d, n_OC, n_OS, d_sorted, pairs = _tiny_inputs()
    w = HeuristicWeights(k_d=1.0, k_a=2.0, k_c=3.0, k_o=4.0)
    # 1 * 0.03 + 2 * pi/2 + 3 * 0.09 + 4 * (-1.5 pi)
    expected = 0.03 + math.pi + 0.27 - 6.0 * math.pi
    np.testing.assert_allclose(hander_cost(d, n_OC, n_OS, d_sorted, pairs, w), [expected])
    with pytest.raises(PlanningError):
        hander_cost(d, n_OC, n_OS, None, pairs, w)
    no_vertex = HeuristicWeights(k_d=1.0, k_a=2.0, k_c=0.0, k_o=4.0)
    np.testing.assert_allclose(
        hander_cost(d, n_OC, n_OS, None, pairs, no_vertex), [expected - 0.27]
    )


def test_receiver_cost_adds_eq_3_6_terms():
    d, n_OC, n_OS, d_sorted, pairs = _tiny_inputs()
    w = HeuristicWeights(k_d=1.0, k_a=2.0, k_c=3.0, k_o=4.0, k_dg=0.5, k_ag=2.0)
    p_h = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    p_r = np.array([[[0.0, 0, 1], [0.0, 3, 4]]])
    g_h = np.array([0, 0, 1.0])
    g_r = np.array([[1.0, 0, 0]])
    c_h = hander_cost(d, n_OC, n_OS, d_sorted, pairs, w)
    # + 0.5 * -(6 + sqrt 2 + sqrt 26) + 2 * |pi/2 - pi|
    expected = c_h - 0.5 * (6.0 + math.sqrt(2) + math.sqrt(26)) + 2.0 * (math.pi / 2)
    got = receiver_cost(c_h, p_h, p_r, g_h, g_r, math.pi, w)
    np.testing.assert_allclose(got, expected)


def _unit(rng, shape):
    v = rng.normal(size=shape)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_batch_equals_one_by_one():
    rng = np.random.default_rng(7)
    N, nc, k, nr = 6, 3, 5, 4
    d = rng.normal(scale=0.02, size=(N, nc))
    n_OC, n_OS = _unit(rng, (N, nc, 3)), _unit(rng, (N, nc, 3))
    d_sorted = np.sort(rng.uniform(0, 0.1, (N, nc, k)), axis=-1)
    pairs = np.array([[0, 1], [0, 2]])
    p_h = rng.normal(size=(N, 3, 3))
    p_r = rng.normal(size=(N, nr, 3))
    g_h, g_r = _unit(rng, (N, 3)), _unit(rng, (N, 3))
    w = HeuristicWeights()
    c_h = hander_cost(d, n_OC, n_OS, d_sorted, pairs, w)
    batch = receiver_cost(c_h, p_h, p_r, g_h, g_r, 2.0, w)
    single = [
        receiver_cost(
            hander_cost(
                d[i : i + 1], n_OC[i : i + 1], n_OS[i : i + 1], d_sorted[i : i + 1], pairs, w
            ),
            p_h[i],
            p_r[i : i + 1],
            g_h[i],
            g_r[i : i + 1],
            2.0,
            w,
        )[0]
        for i in range(N)
    ]
    np.testing.assert_allclose(batch, single, rtol=1e-12)
    for fn, args in [
        (distance_cost, (d,)),
        (angle_cost, (n_OC, n_OS)),
        (vertex_cost, (d_sorted,)),
        (opposition_cost, (n_OS, pairs)),
    ]:
        full = fn(*args)
        assert full.shape == (N,)
        parts = [fn(*(a if a is pairs else a[i : i + 1] for a in args))[0] for i in range(N)]
        np.testing.assert_allclose(full, parts, rtol=1e-12)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "1"])
def test_weights_validated(bad):
    with pytest.raises(PlanningError):
        HeuristicWeights(k_a=bad)


def test_default_weights_are_non_negative():
    w = HeuristicWeights()
    assert min(w.k_d, w.k_a, w.k_c, w.k_o, w.k_dg, w.k_ag) >= 0
    assert HeuristicWeights(k_d=0).k_d == 0
