"""Receiver synthesis for one hander grasp (thesis §3.3-3.4): obstacle, hulls, quality, ranking.

c_dg and c_ag themselves (eqs 3.7, 3.8) are checked against hand computations
in test_heuristics.py; here they are checked as the receiver planner composes
them from the hander grasp.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from handoff_core.closing import dense_link_samples
from handoff_core.cost_models import ReceiverCostModel
from handoff_core.errors import PlanningError
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import load_gripper
from handoff_core.gws import GwsParams, grasp_quality
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.heuristics import HeuristicWeights
from handoff_core.hull import hull_signed_distance, hulls_intersect
from handoff_core.objects import load_object
from handoff_core.obstacles import HanderObstacle, ObjectWithObstacle
from handoff_core.params import ParameterError
from handoff_core.paths import config_path
from handoff_core.quality import normalized_quality, octahedron_contacts, receiver_pair_quality
from handoff_core.ranking import final_quality_Qp, mean_receiver_quality, rank_handoff, rank_pairs
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.results import GraspResult, ReceiverEvaluation, ReceiverPair, RejectionCode
from handoff_core.transforms import make_pose, rotvec_to_matrix

GWS = GwsParams(mu=0.5, cone_edges=8)


@pytest.fixture(scope="module")
def gripper():
    return load_gripper(config_path("grippers/kg3.yaml"))


@pytest.fixture(scope="module")
def planner(gripper):
    return ReceiverPlanner(gripper)


def hander_grasp(gripper, obj, seed=3):
    planner = HanderPlanner(gripper, None, None, np.eye(4))
    plan = planner.plan(obj, np.eye(4), HanderParams(n_iterations=5000, k=1, seed=seed))
    return plan.grasps[0].hander


@pytest.fixture(scope="module")
def evaluations(gripper, planner):
    """{object id: (object, hander grasp, evaluation)} at small n."""
    out = {}
    for name in ("cube", "large_box"):
        obj = load_object(name)
        grasp = hander_grasp(gripper, obj)
        params = ReceiverParams(n_iterations=6000, k=3, seed=2, pool=12)
        out[name] = (obj, grasp, planner.evaluate(obj, grasp, gripper, params))
    # without the pair terms (eqs 3.7, 3.8) nothing but the obstacle keeps the
    # receiver off the hander: without it these grasps penetrate it by ~5 mm
    obj, grasp, _ = out["cube"]
    params = ReceiverParams(
        n_iterations=6000, k=3, seed=2, pool=12, weights=HeuristicWeights(k_dg=0.0, k_ag=0.0)
    )
    out["cube_obstacle_only"] = (obj, grasp, planner.evaluate(obj, grasp, gripper, params))
    return out


def to_O(X, p):
    return p @ X[:3, :3].T + X[:3, 3]


def dense_O(gripper, X_OG, q, spacing=0.003):
    X_GL = gripper.link_poses(q)
    parts = [to_O(X_OG @ X_GL[i], p) for i, p in enumerate(dense_link_samples(gripper, spacing))]
    return np.concatenate([p for p in parts if p.size])


def sdf_O(gripper, X_OG, q, p_O):
    return gripper.signed_distance(q, to_O(np.linalg.inv(X_OG), p_O))


# --------------------------------------------------------------------------- quality scale


def test_ideal_grasp_is_one_and_no_force_closure_is_zero():
    # the octahedral reference grasp, rotated, on a sphere of radius 5 cm with the
    # radius as torque scale: the same dimensionless wrench space -> q = 1
    p, n = octahedron_contacts()
    R = rotvec_to_matrix(np.array([0.3, -0.7, 0.2]))
    ideal = grasp_quality(0.05 * p @ R.T, n @ R.T, GWS, 0.05)
    assert normalized_quality(ideal.epsilon, ideal.volume, GWS) == pytest.approx(1.0, abs=1e-6)
    # two antipodal contacts cannot resist torque about their axis: epsilon = 0 -> q = 0
    pinch = grasp_quality(p[[0, 3]], n[[0, 3]], GWS, 1.0)
    assert pinch.epsilon == 0.0
    assert normalized_quality(pinch.epsilon, pinch.volume, GWS) == 0.0
    # three contacts on the equator resist less: strictly between
    a = 2 * np.pi * np.arange(3) / 3
    p3 = np.c_[np.cos(a), np.sin(a), np.zeros(3)]
    tri = grasp_quality(p3, -p3, GWS, 1.0)
    assert 0.05 < normalized_quality(tri.epsilon, tri.volume, GWS) < 0.9


def test_pair_quality_penalty_and_means():
    # intersecting pairs drop by H_q = 1 below every non-intersecting one, keep order
    q = np.array([0.9, 0.5, 0.1, 0.05])
    hit = np.array([True, True, False, False])
    qr = receiver_pair_quality(q, hit)
    np.testing.assert_allclose(qr, [-0.1, -0.5, 0.1, 0.05])
    assert qr[~hit].min() > qr[hit].max() and qr[0] > qr[1]
    with pytest.raises(PlanningError):
        receiver_pair_quality(0.5, True, hull_penalty=0.5)
    # eq 3.9: the K_r best only; a missing one counts -H_q
    assert mean_receiver_quality([0.2, 0.6, 0.4, 0.1], 3) == pytest.approx((0.6 + 0.4 + 0.2) / 3)
    assert mean_receiver_quality([0.6, 0.3], 3) == pytest.approx((0.6 + 0.3 - 1.0) / 3)
    # eq 3.10
    assert final_quality_Qp(0.3, 0.5) == pytest.approx(0.4)


# --------------------------------------------------------------------------- geometry


def test_primitive_test_matches_signed_distance(gripper):
    rng = np.random.default_rng(0)
    prims = gripper.primitives
    X = make_pose(rotvec_to_matrix(rng.normal(size=(3, 3))), rng.normal(scale=0.02, size=(3, 3)))
    q = gripper.joint_positions(rng.uniform(0, 1, (3, 2)))
    p = rng.uniform(-0.15, 0.15, (20000, 3))
    exact = prims.near(gripper.placed_shape_poses(X, q), p, 0.0)
    grown = prims.near(gripper.placed_shape_poses(X, q), p, 0.005)
    for b in range(3):
        d = sdf_O(gripper, X[b], q[b], p)
        assert (d < 0).sum() > 50
        np.testing.assert_array_equal(exact[b], d < 0)
        assert grown[b][d < 0.005].all()  # conservative clearance test
        assert not grown[b][d > 0.005 * math.sqrt(3) + 1e-9].any()


def test_hulls_same_pose_intersect_far_apart_do_not(gripper):
    q = gripper.joint_positions(np.array([0.3, 0.6]))
    X = make_pose(rotvec_to_matrix(np.array([0.1, 0.2, 0.3])), np.array([0.01, 0.0, 0.02]))
    assert hulls_intersect((gripper, X, q), (gripper, X, q))
    assert hull_signed_distance((gripper, X, q), (gripper, X, q)) < -0.01
    far = X.copy()
    far[:3, 3] += [1.0, 0.0, 0.0]
    assert not hulls_intersect((gripper, X, q), (gripper, far, q))
    # the separation along x is at least 1 m minus the hull's extent along x
    hull = to_O(X, gripper.convex_hull_points(q))
    width = np.ptp(hull[:, 0])
    d = hull_signed_distance((gripper, X, q), (gripper, far, q))
    assert 1.0 - width - 1e-6 <= d <= 1.0


def test_blocking_union_is_min_of_object_and_hander(gripper):
    obj = load_object("cube")
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.06]))
    q_h = gripper.joint_positions(np.array([0.0, 0.8]))
    hander = HanderObstacle(gripper, X_OGh, q_h)
    union = ObjectWithObstacle(obj, hander, near=0.01)
    p = np.random.default_rng(1).uniform(-0.12, 0.12, (5000, 3))
    truth = np.minimum(obj.closest_points(p).distances, sdf_O(gripper, X_OGh, q_h, p))
    got = union.closest_points(p).distances
    exact = truth <= 0.01
    assert (sdf_O(gripper, X_OGh, q_h, p) < 0).sum() > 20
    np.testing.assert_allclose(got[exact], truth[exact], atol=1e-12)
    assert np.all(got[~exact] >= truth[~exact] - 1e-12)


def test_cost_composes_pair_terms_from_the_hander_grasp(gripper):
    # only k_dg: C_r = -sum_ij |p_h,i - p_r,j| over the virtual contacts (eq 3.7);
    # only k_ag: C_r = |angle(z_Gh, z_Gr) - G| (eq 3.8)
    obj = load_object("cube")
    rng = np.random.default_rng(4)
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.07]))
    q_h = gripper.joint_positions(np.array([0.2, 0.7]))
    hander = HanderObstacle(gripper, X_OGh, q_h)
    space = GraspStateSpace.for_grasp(obj, gripper)
    X, a = space.to_grasps(space.random(5, rng))
    q = gripper.joint_positions(a)
    p_h = to_O(X_OGh, gripper.virtual_contacts(q_h)[0])
    zero = dict(k_d=0.0, k_a=0.0, k_c=0.0, k_o=0.0)
    fixed = dict(vertex_k=8, target_angle=2.0, clearance=0.0)
    only_dg = HeuristicWeights(**zero, k_dg=1.0, k_ag=0.0)
    dg = ReceiverCostModel(obj, gripper, space, hander, weights=only_dg, **fixed)
    only_ag = HeuristicWeights(**zero, k_dg=0.0, k_ag=1.0)
    ag = ReceiverCostModel(obj, gripper, space, hander, weights=only_ag, **fixed)
    for b in range(5):
        p_r = to_O(X[b], gripper.virtual_contacts(q[b])[0])
        expected = -np.linalg.norm(p_h[:, None] - p_r[None], axis=-1).sum()
        assert dg.heuristic_cost(X[b : b + 1], q[b : b + 1])[0] == pytest.approx(expected)
        cos = float(X_OGh[:3, 2] @ X[b, :3, 2])
        angle = math.acos(max(-1.0, min(1.0, cos)))
        assert ag.heuristic_cost(X[b : b + 1], q[b : b + 1])[0] == pytest.approx(abs(angle - 2.0))


def test_states_inside_the_hander_are_infeasible(gripper):
    obj = load_object("large_box")
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.03]))
    q_h = gripper.joint_positions(np.array([0.0, 0.5]))
    hander = HanderObstacle(gripper, X_OGh, q_h)
    space = GraspStateSpace.for_grasp(obj, gripper)
    cost = ReceiverCostModel(
        obj,
        gripper,
        space,
        hander,
        weights=HeuristicWeights(),
        vertex_k=8,
        target_angle=math.pi,
        clearance=0.005,
    )
    s = space.random(400, np.random.default_rng(5))
    X, _, q = cost.grasps(s)
    c = cost.cost_or_inf(s)
    assert np.isfinite(c).any() and np.isinf(c).any()
    for b in range(len(s)):
        p_O = to_O(X[b], gripper.surface_points(q[b]))
        in_hander = (sdf_O(gripper, X_OGh, q_h, p_O) < 0).any()
        in_object = (obj.closest_points(p_O).distances < 0).any()
        if in_hander or in_object:
            assert c[b] == np.inf
    # the receiver at the hander's own pose is infeasible even if it misses the object
    same = space.from_grasps(X_OGh[None], np.array([[0.0, 0.5]]))
    assert not cost.feasible(same)[0] and cost.cost_or_inf(same)[0] == np.inf


# --------------------------------------------------------------------------- evaluation


@pytest.mark.parametrize("name", ["cube", "large_box", "cube_obstacle_only"])
def test_receivers_do_not_penetrate_the_hander(gripper, evaluations, name):
    obj, grasp, ev = evaluations[name]
    assert len(ev.pairs) >= 1
    p_h = dense_O(gripper, grasp.X_OG, grasp.q_fingers)
    for pair in ev.pairs:
        r = pair.receiver
        p_r = dense_O(gripper, r.X_OG, r.q_fingers)
        assert sdf_O(gripper, grasp.X_OG, grasp.q_fingers, p_r).min() >= -1e-3
        assert sdf_O(gripper, r.X_OG, r.q_fingers, p_h).min() >= -1e-3
        assert obj.closest_points(p_r).distances.min() >= -1e-3  # nor the object
        assert r.epsilon > 0 and len(r.contacts) >= 2
        assert r.ik_feasible and not r.rejected and r.rejection_code == RejectionCode.NONE
    for r in ev.rejected:
        assert r.rejection_code in (
            RejectionCode.COLLISION_WITH_HANDER,
            RejectionCode.NO_FORCE_CLOSURE,
        )
        assert r.rejection_reason


@pytest.mark.parametrize("name", ["cube", "large_box"])
def test_pairs_ranked_and_Qr_is_the_mean(gripper, evaluations, name):
    _obj, grasp, ev = evaluations[name]
    assert ev.k == 3 and len(ev.pairs) <= 3
    pq = [p.pair_quality for p in ev.pairs]
    assert pq == sorted(pq, reverse=True)
    for p in ev.pairs:
        r = p.receiver
        assert p.hull_intersects == hulls_intersect(
            (gripper, r.X_OG, r.q_fingers), (gripper, grasp.X_OG, grasp.q_fingers)
        )
        q = normalized_quality(r.epsilon, r.volume, GWS)
        assert r.quality == pytest.approx(q)
        assert p.pair_quality == pytest.approx(q - (1.0 if p.hull_intersects else 0.0))
        assert p.final_cost == pytest.approx(r.cost + (1e3 if p.hull_intersects else 0.0))
    if any(not p.hull_intersects for p in ev.pairs):
        assert not ev.pairs[0].hull_intersects
    missing = ev.k - len(ev.pairs)
    assert ev.Q_r == pytest.approx((sum(pq) - missing) / ev.k)
    assert ev.timing["total"] >= ev.timing["annealing"] > 0


def test_receiver_inside_the_hander_is_rejected(gripper, planner):
    # a pre-grasp overlapping the hander (its pose shifted by 1 cm) is rejected
    obj = load_object("large_box")
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.04]))
    q_h = gripper.joint_positions(np.array([0.0, 0.6]))
    hander = HanderObstacle(gripper, X_OGh, q_h)
    overlap = X_OGh.copy()
    overlap[:3, 3] += [0.01, 0.005, 0.0]
    assert planner.grippers_penetration(hander, overlap, q_h, 0.004) > 0.005
    far = X_OGh.copy()
    far[:3, 3] += [0.0, 0.5, 0.0]
    assert planner.grippers_penetration(hander, far, q_h, 0.004) == 0.0
    # closing: the overlapping pre-grasp is rejected, one at the far end of the box is not
    R_end = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # z_G = -x_O
    end = make_pose(R_end, np.array([0.1225, 0.0, 0.0]))
    assert planner.grippers_penetration(hander, end, gripper.joint_upper, 0.004) == 0.0
    space = GraspStateSpace.for_grasp(obj, gripper)
    states = space.from_grasps(np.stack([overlap, end]), np.array([[0.0, 0.6], [0.0, 0.0]]))
    result = SimpleNamespace(states=states, costs=np.array([1.0, 2.0]))
    scored = planner.close_and_score(obj, hander, space, result, ReceiverParams(k=2))
    accepted, rejected = scored.accepted, scored.rejected
    assert scored.n_closed == 2
    assert rejected[0].rejection_code == RejectionCode.COLLISION_WITH_HANDER
    assert "collision with the hander gripper" in rejected[0].rejection_reason
    assert rejected[0].cost == 1.0
    assert len(accepted) + len(rejected) == 2
    assert all(r.cost == 2.0 for r in accepted)
    assert all(r.rejection_code != RejectionCode.COLLISION_WITH_HANDER for r in rejected[1:])


def test_no_room_for_the_receiver_ranks_last(gripper, planner, evaluations):
    # a 1 m clearance makes every receiver state infeasible
    obj, grasp, _ = evaluations["large_box"]
    params = ReceiverParams(n_iterations=256, k=3, clearance=1.0)
    ev = planner.evaluate(obj, grasp, gripper, params)
    assert ev.pairs == [] and ev.Q_r == -1.0 and "no collision-free" in ev.reason
    assert ev.rejection_code == RejectionCode.NO_CANDIDATE
    ok = evaluations["large_box"][2]
    ranked = rank_handoff([grasp, grasp], [ev, ok])
    assert ranked[0].Q_r == ok.Q_r and ranked[1].Q_r == -1.0
    assert ranked[1].receivers_code == RejectionCode.NO_CANDIDATE
    assert ranked[0].receivers_code == RejectionCode.NONE
    assert ranked[0].rejected_receivers == ok.rejected


def test_top_pair_avoids_intersection_when_possible():
    def pair(q, hit, cost=0.0):
        g = GraspResult("kg3", np.eye(4), np.zeros(2), [], np.zeros(6), cost=cost, quality=q)
        return ReceiverPair(g, hit, cost, receiver_pair_quality(q, hit))

    pairs = [pair(0.9, True), pair(0.2, False), pair(0.6, True), pair(0.05, False)]
    ranked = rank_pairs(pairs)
    assert [p.receiver.quality for p in ranked] == [0.2, 0.05, 0.9, 0.6]


def test_rank_handoff_orders_by_Qp(evaluations):
    rng = np.random.default_rng(6)
    hander, evs = [], []
    for _ in range(5):
        g = GraspResult("kg3", np.eye(4), np.zeros(2), [], np.zeros(6))
        g.epsilon, g.volume = rng.uniform(0.0, 0.3), rng.uniform(0.0, 0.4)
        hander.append(g)
        evs.append(ReceiverEvaluation([], float(rng.uniform(-1, 1)), [], {}, GWS, 3))
    ranked = rank_handoff(hander, evs)
    assert [r.rank for r in ranked] == [1, 2, 3, 4, 5]
    qp = [r.Q_p for r in ranked]
    assert qp == sorted(qp, reverse=True)
    for r in ranked:
        i = next(j for j, g in enumerate(hander) if g is r.hander)
        assert r.q_h == pytest.approx(normalized_quality(r.hander.epsilon, r.hander.volume, GWS))
        assert r.Q_r == evs[i].Q_r
        assert r.Q_p == pytest.approx((evs[i].Q_r + r.q_h) / 2)
    # real evaluations rank too, with their receivers attached
    real = [evaluations[n] for n in ("cube", "large_box")]
    out = rank_handoff([g for _, g, _ in real], [e for _, _, e in real])
    assert out[0].Q_p >= out[1].Q_p and all(r.receivers for r in out)
    with pytest.raises(PlanningError, match="one receiver evaluation per hander grasp"):
        rank_handoff(hander, evs[:-1])


# --------------------------------------------------------------------------- bad input


def test_bad_hander_grasp_is_refused(gripper, planner):
    obj = load_object("cube")
    bad = GraspResult("kg3", np.eye(4), np.zeros(2), [], gripper.q_open.copy())
    bad.X_OG = np.full((4, 4), np.nan)
    with pytest.raises(PlanningError, match="NaN"):
        planner.evaluate(obj, bad, gripper, ReceiverParams(n_iterations=100))
    bad.X_OG = np.eye(4)
    bad.q_fingers = np.zeros(2)
    with pytest.raises(PlanningError, match="finger joint"):
        planner.evaluate(obj, bad, gripper, ReceiverParams(n_iterations=100))


@pytest.mark.parametrize(
    ("changes", "name", "needle"),
    [
        ({"k": 10, "n_iterations": 5}, "k", "must not exceed"),
        ({"k": 0}, "k", "k must be in"),
        ({"n_iterations": 0}, "n_iterations", "n_iterations must be in"),
        ({"target_angle": 4.0}, "target_angle", "target_angle"),
        ({"hull_penalty": 0.5}, "hull_penalty", "hull_penalty"),
        ({"gws_mu": 0.0}, "gws_mu", "gws_mu"),
        ({"clearance": float("nan")}, "clearance", "clearance"),
        ({"seed": 1.5}, "seed", "must be an integer"),
    ],
)
def test_bad_parameters(gripper, planner, changes, name, needle):
    obj = load_object("cube")
    good = GraspResult("kg3", np.eye(4), np.zeros(2), [], gripper.q_open.copy())
    params = dataclasses.replace(ReceiverParams(), **changes)
    with pytest.raises(ParameterError, match=needle) as refused:
        planner.evaluate(obj, good, gripper, params)
    assert refused.value.name == name


def test_negative_weights_are_refused():
    with pytest.raises(PlanningError, match="k_dg"):
        ReceiverParams(weights=HeuristicWeights(k_dg=-1.0))
    weights = HeuristicWeights()
    object.__setattr__(weights, "k_ag", -2.0)  # smuggled past the constructor
    with pytest.raises(PlanningError, match="k_ag"):
        ReceiverParams(weights=weights).validate()
