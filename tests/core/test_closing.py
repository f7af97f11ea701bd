"""Fingers closed to contact (thesis §3.2.3) end on the surface without penetrating it."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.closing import FingerCloser, dense_link_samples
from handoff_core.gripper import load_gripper
from handoff_core.objects import load_object
from handoff_core.paths import config_path
from handoff_core.transforms import make_pose, transform_points


@pytest.fixture(scope="module")
def gripper():
    return load_gripper(config_path("grippers/kg3.yaml"))


def palm_facing_down(height: float) -> np.ndarray:
    """X_OG with the palm `height` m above O, approach (+z_G) pointing down (-z_O)."""
    R = np.diag([1.0, -1.0, -1.0])
    return make_pose(R, [0.0, 0.0, height])


@pytest.mark.parametrize("object_id", ["cube", "sphere", "small_cylinder"])
def test_fingers_end_on_the_surface(gripper, object_id):
    obj = load_object(object_id)
    closer = FingerCloser(gripper)
    X_OG = palm_facing_down(obj.half_extents[2] + 0.03)[None]
    result = closer.close(obj, X_OG, gripper.q_open[None])
    assert result.penetration[0] < 1e-3
    links = {c.link for c in result.contacts[0]}
    # every finger touches: the thumb opposes the index and the pinkie
    for finger in gripper.fingers:
        assert links & set(finger.link_names), f"{finger.name} did not touch {object_id}"
    assert np.all(result.q[0] >= gripper.joint_lower - 1e-12)
    assert np.all(result.q[0] <= gripper.joint_upper + 1e-12)
    # independent check of the final posture on dense samples of every link
    X_GL = gripper.link_poses(result.q[0])
    for link, p_L in enumerate(dense_link_samples(gripper, 0.002)):
        if len(p_L):
            d = obj.closest_points(transform_points(X_OG[0] @ X_GL[link], p_L)).distances
            assert d.min() > -1e-3, gripper.link_names[link]
    for contact in result.contacts[0]:
        assert abs(obj.closest_points(contact.p_OC[None]).distances[0]) < 1e-6
        # inward normal: pushing along it goes into the object
        assert obj.closest_points((contact.p_OC + 0.002 * contact.n_OC)[None]).distances[0] < 0


def test_distal_goes_on_after_the_proximal_stops(gripper):
    obj = load_object("cube")
    closer = FingerCloser(gripper)
    X_OG = palm_facing_down(obj.half_extents[2] + 0.03)[None]
    q = closer.close(obj, X_OG, gripper.q_open[None]).q[0]
    ua = gripper.underactuation
    ratio = q[ua.distal] / np.maximum(q[ua.proximal], 1e-9)
    # a free finger keeps the coupling ratio; one stopped on its proximal link curls further
    assert np.any(ratio > ua.free_coupling + 0.05)


def test_table_stops_fingers(gripper):
    obj = load_object("cube")
    closer = FingerCloser(gripper)
    X_OG = palm_facing_down(obj.half_extents[2] + 0.03)[None]
    table = (np.array([0.0, 0.0, 1.0]), 0.0)  # a table top through the middle of the cube
    result = closer.close(obj, X_OG, gripper.q_open[None], table_O=table)
    X_GL = gripper.link_poses(result.q[0])
    for link, p_L in enumerate(dense_link_samples(gripper, 0.004)):
        if len(p_L) and link > 0:
            p_O = transform_points(X_OG[0] @ X_GL[link], p_L)
            assert (p_O @ table[0]).min() >= table[1] - 1e-3


def test_one_query_for_many_postures_is_each_posture_s_own_test(gripper):
    """`close` checks a finger's next motor steps in one closest-point query: each sample's
    answer is its own, so the verdicts are those of one posture and one link at a time."""
    obj = load_object("cube")
    closer = FingerCloser(gripper)
    X_OG = palm_facing_down(obj.half_extents[2] + 0.02)
    table = (np.array([0.0, 0.0, 1.0]), -obj.half_extents[2])
    rng = np.random.default_rng(3)
    postures = list(
        rng.uniform(gripper.joint_lower, gripper.joint_upper, (12, len(gripper.q_open)))
    )
    links = [i for i, p in enumerate(closer._samples) if len(p) and i != 0]
    together = closer._blocked_at(obj, X_OG, postures, links, table)
    alone = np.array(
        [
            [closer._blocked_at(obj, X_OG, [q], [link], table)[0, 0] for link in links]
            for q in postures
        ]
    )

    def by_hand(q, link):
        p_O = transform_points(X_OG @ gripper.link_poses(q)[link], closer._samples[link])
        return obj.closest_points(p_O).distances.min() < 0 or (p_O @ table[0]).min() < table[1]

    reference = np.array([[by_hand(q, link) for link in links] for q in postures])
    assert together.any() and not together.all()  # the postures test both verdicts
    np.testing.assert_array_equal(together, alone)
    np.testing.assert_array_equal(together, reference)


def test_retreat_backs_out_to_the_first_clear_millimetre(gripper):
    """A pre-grasp sunk into the cube moves back along -z_G in 1 mm steps to the first pose
    whose dense samples are clear (within the tolerance): the one before it is not."""
    obj = load_object("cube")
    closer = FingerCloser(gripper)
    X_sunk = palm_facing_down(0.05)  # the open fingers 3 mm deep in the 73 mm cube
    X, moved = closer.retreat(obj, X_sunk, gripper.q_open)
    tol = closer.params.tolerance
    assert 0.0 < moved < 0.02
    assert closer.contacts(obj, X, gripper.q_open)[1] <= tol
    X_before = X.copy()
    X_before[:3, 3] += 0.001 * X[:3, 2]
    assert closer.contacts(obj, X_before, gripper.q_open)[1] > tol
    np.testing.assert_allclose(X[:3, 3], X_sunk[:3, 3] - moved * X_sunk[:3, 2], atol=1e-12)
