"""Tests for handoff_core.gws: Ferrari-Canny L1 epsilon and GWS volume."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.gws import (
    GwsParams,
    GwsQuality,
    contact_wrenches,
    convex_hull,
    grasp_quality,
)
from handoff_core.transforms import rotvec_to_matrix

RADIUS = 0.038  # Table 5.1 sphere


def sphere_contacts(directions) -> tuple[np.ndarray, np.ndarray]:
    """Contacts on the sphere at `directions` with inward normals."""
    d = np.asarray(directions, dtype=float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return RADIUS * d, -d


def thumb_and_two_fingers():
    # a thumb opposing two fingers, as on a three-finger gripper
    return sphere_contacts([[-1.0, 0.0, 0.0], [1.0, 0.5, 0.0], [1.0, -0.5, 0.0]])


def test_three_finger_frictional_grasp_on_sphere_is_force_closure():
    p, n = thumb_and_two_fingers()
    q = grasp_quality(p, n, GwsParams(mu=0.5, cone_edges=8), RADIUS)
    assert isinstance(q, GwsQuality)
    assert q.epsilon > 0.01
    assert q.volume > 0
    # the L1 grasp uses a total normal force of 1: no wrench component can exceed 1 + mu
    assert q.epsilon < 1.5


def test_antipodal_two_contacts_cannot_resist_torque_about_their_axis():
    p, n = sphere_contacts([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    assert grasp_quality(p, n, GwsParams(mu=1.0), RADIUS).epsilon == 0.0


def test_contacts_on_one_box_face_give_zero_epsilon():
    h = 0.0285  # top face of the small box
    p = np.array([[0.01, 0.01, h], [-0.03, 0.0, h], [0.0, -0.02, h], [0.04, -0.03, h]])
    n = np.tile([0.0, 0.0, -1.0], (4, 1))
    q = grasp_quality(p, n, GwsParams(mu=0.8), 0.07)
    assert q.epsilon == 0.0


def test_quality_is_invariant_to_rotating_the_grasp():
    p, n = thumb_and_two_fingers()
    p = np.concatenate([p, [[0.0, 0.0, RADIUS]]])
    n = np.concatenate([n, [[0.0, 0.0, -1.0]]])
    params = GwsParams(mu=0.4, cone_edges=6)
    ref = grasp_quality(p, n, params, RADIUS)
    assert ref.epsilon > 0
    for rotvec in ([0.3, -1.2, 0.7], [np.pi, 0.0, 0.0], [0.0, 2.0, -0.4]):
        R = rotvec_to_matrix(np.array(rotvec))
        q = grasp_quality(p @ R.T, n @ R.T, params, RADIUS)
        assert q.epsilon == pytest.approx(ref.epsilon, rel=1e-9)
        assert q.volume == pytest.approx(ref.volume, rel=1e-9)


def test_rotation_about_an_off_origin_centre():
    p, n = thumb_and_two_fingers()
    center = np.array([0.2, -0.1, 0.05])
    params = GwsParams()
    ref = grasp_quality(p + center, n, params, RADIUS, p_OCenter=center)
    same = grasp_quality(p, n, params, RADIUS)  # the same grasp in a shifted frame
    assert same.epsilon == pytest.approx(ref.epsilon, rel=1e-9)
    assert same.volume == pytest.approx(ref.volume, rel=1e-9)
    R = rotvec_to_matrix(np.array([0.5, 0.5, -1.0]))
    q = grasp_quality(p @ R.T + center, n @ R.T, params, RADIUS, p_OCenter=center)
    assert q.epsilon == pytest.approx(ref.epsilon, rel=1e-9)
    assert q.volume == pytest.approx(ref.volume, rel=1e-9)


def test_more_friction_never_decreases_quality():
    p, n = thumb_and_two_fingers()
    previous = GwsQuality(0.0, 0.0)
    for mu in (0.0, 0.1, 0.3, 0.5, 0.8, 1.2):
        q = grasp_quality(p, n, GwsParams(mu=mu), RADIUS)
        assert q.epsilon >= previous.epsilon - 1e-12
        assert q.volume >= previous.volume * (1 - 1e-9)
        previous = q
    assert previous.epsilon > 0


def test_frictionless_three_contacts_have_zero_quality():
    p, n = thumb_and_two_fingers()
    assert grasp_quality(p, n, GwsParams(mu=0.0), RADIUS) == GwsQuality(0.0, 0.0)


def test_frictionless_force_closure_needs_contacts_that_resist_torque():
    d = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    p, n = sphere_contacts(d)
    assert grasp_quality(p, n, GwsParams(mu=0.0), RADIUS).epsilon == 0.0  # torques all zero
    # two contacts per cube face, offset so that their normal forces give opposite torques
    h, a = 0.0365, 0.01
    p = np.array(
        [
            [h, a, 0], [h, -a, 0], [-h, 0, a], [-h, 0, -a],
            [0, h, a], [0, h, -a], [a, -h, 0], [-a, -h, 0],
            [a, 0, h], [-a, 0, h], [0, a, -h], [0, -a, -h],
        ]
    )  # fmt: skip
    n = -np.repeat(
        np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]), 2, 0
    )
    q = grasp_quality(p, n, GwsParams(mu=0.0), 0.063)
    assert q.epsilon > 0 and q.volume > 0
    # without the bottom face nothing pushes up
    assert grasp_quality(p[:-2], n[:-2], GwsParams(mu=0.0), 0.063).epsilon == 0.0


def test_degenerate_inputs_give_zero_without_raising():
    params = GwsParams()
    assert grasp_quality(np.zeros((0, 3)), np.zeros((0, 3)), params, RADIUS) == GwsQuality(0, 0)
    p, n = sphere_contacts([[0.0, 0.0, 1.0]])
    assert grasp_quality(p, n, params, RADIUS) == GwsQuality(0.0, 0.0)
    p, n = sphere_contacts([[0.0, 0.0, 1.0]] * 4)  # coincident contacts
    assert grasp_quality(p, n, params, RADIUS) == GwsQuality(0.0, 0.0)


def test_edge_wrenches_have_unit_normal_force_and_scaled_torque():
    p, n = thumb_and_two_fingers()
    w = contact_wrenches(p, n, mu=0.5, cone_edges=8, torque_scale=RADIUS)
    assert w.shape == (24, 6)
    normal_part = np.einsum("ij,ij->i", w[:, :3], np.repeat(n, 8, axis=0))
    np.testing.assert_allclose(normal_part, 1.0, atol=1e-12)
    tangential = w[:, :3] - normal_part[:, None] * np.repeat(n, 8, axis=0)
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), 0.5, atol=1e-12)
    expected_tau = np.cross(np.repeat(p, 8, axis=0), w[:, :3]) / RADIUS
    np.testing.assert_allclose(w[:, 3:], expected_tau, atol=1e-12)


def test_torque_scale_from_params_or_argument():
    p, n = thumb_and_two_fingers()
    a = grasp_quality(p, n, GwsParams(torque_scale=RADIUS))
    b = grasp_quality(p, n, GwsParams(), RADIUS)
    assert a == b
    assert grasp_quality(p, n, GwsParams(), 2 * RADIUS).epsilon != b.epsilon


def test_bad_input_raises_value_error():
    p, n = thumb_and_two_fingers()
    params = GwsParams()
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        grasp_quality(p[:, :2], n[:, :2], params, RADIUS)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        grasp_quality(p, n[:2], params, RADIUS)
    bad = p.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        grasp_quality(bad, n, params, RADIUS)
    with pytest.raises(ValueError, match="non-zero"):
        grasp_quality(p, np.zeros_like(n), params, RADIUS)
    with pytest.raises(ValueError, match="torque_scale"):
        grasp_quality(p, n, params)
    with pytest.raises(ValueError, match="torque_scale"):
        grasp_quality(p, n, params, -1.0)
    with pytest.raises(ValueError, match="p_OCenter"):
        grasp_quality(p, n, params, RADIUS, p_OCenter=np.zeros(2))
    with pytest.raises(ValueError, match="mu"):
        GwsParams(mu=-0.1)
    with pytest.raises(ValueError, match="cone_edges"):
        GwsParams(cone_edges=2)
    with pytest.raises(ValueError, match="cone_edges"):
        GwsParams(cone_edges=4.5)
    with pytest.raises(ValueError, match="torque_scale"):
        GwsParams(torque_scale=0.0)


def _default_hull_quality(p, n, params, scale):
    """epsilon and volume by qhull's default options (with pre-merging)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(contact_wrenches(p, n, params.mu, params.cone_edges, scale))
    return -hull.equations[:, -1].max(), hull.volume


def test_hulls_without_pre_merging_are_those_of_the_default_options():
    """Random grasps of 3-6 contacts: the fast hull (qhull "Q0") gives the default
    options' epsilon and volume within 1e-9 relative."""
    rng = np.random.default_rng(4)
    params, n_fast = GwsParams(), 0
    for _ in range(30):
        k = int(rng.integers(3, 7))
        p = rng.normal(size=(k, 3))
        p *= 0.04 / np.linalg.norm(p, axis=1)[:, None]
        n = -p + rng.normal(scale=0.01, size=(k, 3))
        q = grasp_quality(p, n, params, torque_scale=0.04)
        eps, vol = _default_hull_quality(p, n / np.linalg.norm(n, axis=1)[:, None], params, 0.04)
        assert q.volume == pytest.approx(vol, rel=1e-9)
        assert q.epsilon == pytest.approx(max(eps, 0.0), rel=1e-9, abs=1e-12)
        n_fast += q.epsilon > 0
    assert n_fast >= 10  # force closure, often


def test_a_precision_error_without_pre_merging_falls_back_to_the_default():
    """Two patches of three contacts on opposite faces (one normal per patch) make
    qhull's "Q0" report concave facets; the quality is then the default options'."""
    from scipy.spatial import ConvexHull, QhullError

    rng = np.random.default_rng(0)
    p = np.vstack(
        [
            np.c_[np.full(3, 0.03), rng.uniform(-0.02, 0.02, (3, 2))],
            np.c_[np.full(3, -0.03), rng.uniform(-0.02, 0.02, (3, 2))],
        ]
    )
    n = np.repeat([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], 3, axis=0)
    params = GwsParams()
    w = contact_wrenches(p, n, params.mu, params.cone_edges, 0.05)
    with pytest.raises(QhullError):
        ConvexHull(w, qhull_options="Q0")
    hull = convex_hull(w)
    eps, vol = _default_hull_quality(p, n, params, 0.05)
    assert hull.volume == vol and -hull.equations[:, -1].max() == eps
    q = grasp_quality(p, n, params, torque_scale=0.05)
    assert (q.epsilon, q.volume) == (max(eps, 0.0), vol) and q.volume > 0
