"""The approach parametrization: round trips, frames, coverage of the sphere."""

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.grasp_state import GraspStateSpace

# the 99 x 71 x 57 mm box of thesis Table 5.1 (a)
HALF = np.array([0.0495, 0.0355, 0.0285])
L_CHAR = float(np.linalg.norm(HALF))
CORNERS = np.array(list(itertools.product(*[(-h, h) for h in HALF])))


def space(**kw):
    return GraspStateSpace(HALF, L_CHAR, 2, 0.12, **kw)


def wrapped_diff(a, b, periodic):
    d = np.abs(a - b)
    d[:, periodic] = np.minimum(d[:, periodic], 2.0 - d[:, periodic])
    return d


def test_dimension_and_periodic_mask():
    sp = space()
    assert sp.dimension == 8
    assert sp.periodic.tolist() == [True, False, True, False, False, False, False, False]
    assert GraspStateSpace(HALF, L_CHAR, 0, 0.1).dimension == 6


def test_round_trip_state_grasp_state():
    sp = space(inset=0.01)
    s = sp.random(5000, np.random.default_rng(0))
    s[:, 1] = np.clip(s[:, 1], -0.999, 0.999)  # the azimuth is undefined at the poles
    X_OG, a = sp.to_grasps(s)
    back = sp.from_grasps(X_OG, a)
    assert wrapped_diff(back, s, sp.periodic).max() < 1e-9


def test_one_state_palm_pose_is_the_batch_pose():
    """The compiled one-state pose the IK checks take and `to_grasps` agree, and a
    state's pose does not depend on the batch it is in (both sum the support the same
    way; cos and sin are the platform's libm in both on these machines)."""
    sp = space(inset=0.01)
    s = sp.random(400, np.random.default_rng(3))
    s[:5, 1] = [-1.0, 1.0, 0.0, -0.999999, 0.999999]  # the poles and the equator
    X_batch = sp.to_grasps(s)[0]
    X_one = np.array([sp.palm_pose(x) for x in s])
    np.testing.assert_array_equal(X_one, X_batch)
    np.testing.assert_array_equal(sp.to_grasps(s[7:8])[0][0], X_batch[7])
    with pytest.raises(PlanningError, match=r"shape \(8,\)"):
        sp.palm_pose(s[:2])


def test_round_trip_grasp_state_grasp_including_poles():
    sp = space()
    s = sp.random(2000, np.random.default_rng(1))
    s[:10, 1] = 1.0
    s[10:20, 1] = -1.0
    X_OG, a = sp.to_grasps(s)
    X2, a2 = sp.to_grasps(sp.from_grasps(X_OG, a))
    np.testing.assert_allclose(X2, X_OG, atol=1e-12)
    np.testing.assert_allclose(a2, a, atol=1e-12)


def test_rotations_orthonormal_right_handed():
    X_OG, _ = space().to_grasps(space().random(3000, np.random.default_rng(2)))
    R = X_OG[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(X_OG[:, 3], np.broadcast_to([0, 0, 0, 1.0], (3000, 4)))


def test_palm_faces_object_centre_at_zero_lateral_offset():
    sp = space()
    s = sp.random(1000, np.random.default_rng(3))
    s[:, 4:6] = 0.0
    X_OG, _ = sp.to_grasps(s)
    z_G = X_OG[:, :3, 2]
    to_centre = -X_OG[:, :3, 3] / np.linalg.norm(X_OG[:, :3, 3], axis=1, keepdims=True)
    np.testing.assert_allclose(np.sum(z_G * to_centre, axis=1), 1.0, atol=1e-12)


def test_axis_aligned_standoff_by_hand():
    sp = space(inset=0.02)
    # phi = 0, cos(theta) = 0: approach from +x, u = (1, 0, 0), palm z = -x.
    # s3 = -1: delta = -inset = -0.02 -> palm at x = 0.0495 - 0.02 = 0.0295
    # s3 = +1: delta = reach = 0.12  -> palm at x = 0.1695
    s = np.zeros((2, 8))
    s[:, 3] = [-1.0, 1.0]
    X_OG, _ = sp.to_grasps(s)
    np.testing.assert_allclose(X_OG[:, :3, 3], [[0.0295, 0, 0], [0.1695, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(X_OG[:, :3, 2], [[-1.0, 0, 0]] * 2, atol=1e-12)
    # from the top (cos(theta) = 1), lateral s4 = 1 moves along x_G by the
    # bounding half width along x_G; with roll 0, x_G = e_phi = +y -> 0.0355
    s = np.zeros((1, 8))
    s[0, 1], s[0, 3], s[0, 4] = 1.0, -1.0, 1.0
    X_OG, _ = sp.to_grasps(s)
    np.testing.assert_allclose(X_OG[0, :3, 0], [0, 1.0, 0], atol=1e-12)
    np.testing.assert_allclose(X_OG[0, :3, 3], [0, 0.0355, 0.0285 - 0.02], atol=1e-12)


def test_palm_plane_never_cuts_bounding_box_without_inset():
    sp = space()
    X_OG, _ = sp.to_grasps(sp.random(5000, np.random.default_rng(4)))
    # every box corner lies on the object side (+z_G) of the palm plane
    rel = CORNERS[None] - X_OG[:, None, :3, 3]
    height = np.einsum("nkj,nj->nk", rel, X_OG[:, :3, 2])
    assert height.min() > -1e-12
    # and the palm touches the bounding volume when delta = 0 (s3 = -1)
    s = sp.random(500, np.random.default_rng(5))
    s[:, 3] = -1.0
    X_OG, _ = sp.to_grasps(s)
    rel = CORNERS[None] - X_OG[:, None, :3, 3]
    height = np.einsum("nkj,nj->nk", rel, X_OG[:, :3, 2])
    gap = height.min(axis=1)
    # box support h = |u|.half <= L_char: the palm plane touches a corner
    assert np.abs(gap).max() < 1e-12


def test_sphere_standoff_is_exact():
    # a sphere of radius r: h(u) = min(r |u|_1, r) = r in every direction, so at
    # zero offsets the palm sits at r + delta from the centre
    r = 0.038
    sp = GraspStateSpace([r, r, r], r, 0, 0.1)
    s = sp.random(500, np.random.default_rng(7))
    s[:, 4:6] = 0.0
    X_OG, _ = sp.to_grasps(s)
    delta = 0.5 * (s[:, 3] + 1.0) * 0.1
    np.testing.assert_allclose(np.linalg.norm(X_OG[:, :3, 3], axis=1), r + delta, atol=1e-12)


def test_approach_directions_cover_sphere_uniformly():
    n = 40000
    X_OG, _ = space().to_grasps(space().random(n, np.random.default_rng(6)))
    u = -X_OG[:, :3, 2]
    assert np.abs(u.mean(axis=0)).max() < 0.02
    octant = (u > 0).astype(int) @ np.array([1, 2, 4])
    counts = np.bincount(octant, minlength=8)
    np.testing.assert_allclose(counts / n, 1 / 8, atol=0.01)
    # equal-area bands: the polar cap beyond 60 deg from the equator holds 1 - sin 60 of it
    cap = np.mean(u[:, 2] > math.sin(math.radians(60)))
    assert cap == pytest.approx((1 - math.sin(math.radians(60))) / 2, abs=0.01)


def test_amplitudes_map_to_unit_interval():
    s = np.zeros((3, 8))
    s[:, 6] = [-1.0, 0.0, 1.0]
    s[:, 7] = [1.0, -0.5, -1.0]
    _, a = space().to_grasps(s)
    np.testing.assert_allclose(a, [[0, 1.0], [0.5, 0.25], [1.0, 0]])


def test_from_grasps_clips_out_of_range():
    sp = space()
    s = np.zeros((1, 8))
    X_OG, a = sp.to_grasps(s)
    X_OG[0, 0, 3] = 1.0  # 1 m away along +x, far beyond the reach
    assert sp.from_grasps(X_OG, a)[0, 3] == 1.0


def test_for_object_and_errors():
    obj = SimpleNamespace(half_extents=HALF, characteristic_length=L_CHAR)
    sp = GraspStateSpace.for_object(obj, 2, 0.12)
    assert sp.dimension == 8
    with pytest.raises(PlanningError):
        sp.to_grasps(np.zeros((2, 7)))
    with pytest.raises(PlanningError):
        sp.from_grasps(np.eye(4)[None], np.zeros((1, 3)))
    with pytest.raises(PlanningError):
        GraspStateSpace([0.1, 0.0, 0.1], 0.2, 2, 0.1)
    with pytest.raises(PlanningError):
        GraspStateSpace(HALF, L_CHAR, 2, -0.1)
