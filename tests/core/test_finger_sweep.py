"""handoff_core.finger_sweep: the fingers' path from one posture to another, how near it
comes to a second gripper, and the receiver planner refusing receiving grasps whose
closing (or the hander's opening) comes nearer than `sweep_clearance`, which the
executive's sweep check would refuse at the handoff."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.closing import dense_link_samples
from handoff_core.finger_sweep import sweep_gap, sweep_postures
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.obstacles import HanderObstacle
from handoff_core.params import ParameterError
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner, hander_release
from handoff_core.results import RejectionCode
from handoff_core.transforms import make_pose, transform_points


@pytest.fixture(scope="module")
def kg3():
    return load_gripper(config_path("grippers/kg3.yaml"))


def test_every_joint_moves_at_one_speed_and_stops_when_it_arrives():
    postures = sweep_postures(np.array([0.0, 0.0, 0.2]), np.array([0.3, -0.1, 0.2]), 4)
    np.testing.assert_allclose(
        postures, [[0, 0, 0.2], [0.1, -0.1, 0.2], [0.2, -0.1, 0.2], [0.3, -0.1, 0.2]]
    )


def _finger_distance(gripper, X_OG, q, other, spacing=0.002) -> float:
    """Brute force: every finger sample of `gripper` at 2 mm, its exact distance to `other`."""
    X_GL = gripper.link_poses(q)
    samples = dense_link_samples(gripper, spacing)
    p_O = np.concatenate(
        [transform_points(X_OG @ X_GL[i], p) for i, p in enumerate(samples) if i > 0 and len(p)]
    )
    return float(other.signed_distance(p_O).min())


def test_the_gap_is_the_fingers_distance_to_the_other_gripper(kg3):
    samples = dense_link_samples(kg3, 0.004)
    q = kg3.q_open
    # a second KG-3 facing this one, its palm 25 cm away along the approach axis
    other = HanderObstacle(kg3, make_pose(np.diag([1.0, -1.0, -1.0]), [0, 0, 0.25]), q)
    exact = _finger_distance(kg3, np.eye(4), q, other)
    assert 0.0 < exact < 0.2
    gap = sweep_gap(kg3, np.eye(4), samples, [q], other, limit=0.5)
    assert gap == pytest.approx(exact, abs=0.003)  # the 4 mm samples against 2 mm ones
    assert sweep_gap(kg3, np.eye(4), samples, [q], other, limit=0.5 * exact) == 0.5 * exact
    # along a sweep the nearest posture counts (the curling fingers reach forward)
    closed = kg3.joint_positions(np.ones(kg3.eigengrasps.shape[0]))
    postures = sweep_postures(q, closed, 5)
    each = [sweep_gap(kg3, np.eye(4), samples, [p], other, limit=0.5) for p in postures]
    assert sweep_gap(kg3, np.eye(4), samples, postures, other, limit=0.5) == min(each)
    assert min(each) < each[0] - 0.005


def test_the_palm_does_not_count(kg3):
    """The palm does not move in a sweep: a gripper just behind it is far from the fingers."""
    samples = dense_link_samples(kg3, 0.004)
    q = kg3.q_open
    behind = HanderObstacle(kg3, make_pose(np.eye(3), [0, 0, -0.16]), q)
    palm = transform_points(np.eye(4), samples[kg3.link_names.index(kg3.palm_link)])
    palm_gap = float(behind.signed_distance(palm).min())
    assert sweep_gap(kg3, np.eye(4), samples, [q], behind, limit=0.5) > palm_gap + 0.01


def test_the_hander_opens_to_the_more_open_of_closed_and_pre_shape(kg3):
    hander = (
        HanderPlanner(kg3, None, None, np.eye(4))
        .plan(load_object("cube"), np.eye(4), HanderParams(n_iterations=3000, k=1, seed=1))
        .grasps[0]
        .hander
    )
    q = hander.q_fingers
    pre = kg3.joint_positions(hander.amplitudes)
    np.testing.assert_allclose(hander_release(hander, kg3, q), kg3.more_open(q, pre))
    for bad in ([], [np.nan] * len(hander.amplitudes), [0.1] * 9):
        np.testing.assert_array_equal(hander_release(replace(hander, amplitudes=bad), kg3, q), q)


def test_receivers_close_clear_of_the_hander(kg3):
    """On the sphere, which the hander's three fingers wrap (the evaluation's
    RECEIVER_APPROACH_COLLISION object): without the check an accepted receiver's
    closing passes within `sweep_clearance` of the hander gripper (measured); with it,
    none does on a finer check, and the refused say why."""
    obj = load_object("sphere")
    hander = (
        HanderPlanner(kg3, None, None, np.eye(4))
        .plan(obj, np.eye(4), HanderParams(n_iterations=5000, k=1, seed=2))
        .grasps[0]
        .hander
    )
    held = HanderObstacle(kg3, hander.X_OG, hander.q_fingers)
    c = 0.005
    params = ReceiverParams(n_iterations=6000, k=3, seed=3, pool=24, sweep_clearance=c)

    def closing_gaps(evaluation) -> list[float]:
        return [
            _finger_distance_along(
                kg3, p.receiver.X_OG, kg3.joint_positions(p.receiver.amplitudes), p, held
            )
            for p in evaluation.pairs
        ]

    planner = ReceiverPlanner(kg3)
    blind = planner.evaluate(obj, hander, kg3, replace(params, sweep_clearance=0.0))
    assert len(blind.pairs) == 3 and max(closing_gaps(blind)) < c  # 0.6-1.7 mm measured
    on = planner.evaluate(obj, hander, kg3, params)
    assert len(on.pairs) == 3 and min(closing_gaps(on)) > c - 0.002  # 5.3-7.3 mm
    swept = [r for r in on.rejected if "sweep_clearance" in r.rejection_reason]
    assert swept and all(r.rejection_code is RejectionCode.COLLISION_WITH_HANDER for r in swept)


def _finger_distance_along(gripper, X_OG, q_pre, pair, other) -> float:
    """The brute-force distance over 15 postures of the closing from q_pre."""
    postures = sweep_postures(q_pre, pair.receiver.q_fingers, 15)
    return min(_finger_distance(gripper, X_OG, q, other) for q in postures)


def test_the_clearance_is_a_checked_parameter():
    for bad in (-0.001, 0.06, float("nan")):
        with pytest.raises(ParameterError, match="sweep_clearance"):
            ReceiverParams(sweep_clearance=bad).validate()
