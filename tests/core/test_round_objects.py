"""A ball is the same ball at any orientation (`object_symmetry.is_round`): its final pose
is reached at any rotation, it may rest on any point of its surface when set down
(`place_clearance.place_planes` over `round_directions`), and the executive releases it
with the palm straight above it (`GraspChecks.round_targets`)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from handoff_core.execution.final_pose import pose_error
from handoff_core.object_symmetry import (
    is_round,
    rotation_taking,
    round_directions,
    symmetries,
)
from handoff_core.objects import load_object, object_from_mesh
from handoff_core.place_clearance import place_planes, placeable
from handoff_core.transforms import make_pose, rotvec_to_matrix

R_SPHERE = 0.038


def _ball(subdivisions: int, radius: float = R_SPHERE):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return object_from_mesh(mesh.vertices, mesh.faces, "ball")


def test_the_sphere_alone_of_table_5_1_is_round():
    names = ("small_box", "large_box", "small_cylinder", "large_cylinder", "cube", "sphere")
    assert [is_round(load_object(n)) for n in names] == [False] * 5 + [True]


def test_a_ball_needs_its_vertices_on_one_sphere_and_fine_faces():
    assert is_round(_ball(3))
    # a box's eight corners lie on one sphere, its faces far inside it
    assert not is_round(object_from_mesh(*_box_arrays(), "box"))
    # a coarse ball's face centroids lie 6.4 % (level 1) or 1.7 % (level 2) of R inside
    assert not is_round(_ball(1)) and not is_round(_ball(2))
    # one vertex 1 mm out of the sphere
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=R_SPHERE)
    V = mesh.vertices.copy()
    V[0] *= (R_SPHERE + 0.001) / R_SPHERE
    assert not is_round(object_from_mesh(V, mesh.faces, "dented"))


def _box_arrays():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    return box.vertices, box.faces


def test_round_directions_cover_the_sphere():
    d = round_directions(64)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    cos = d @ d.T
    np.fill_diagonal(cos, -1.0)
    assert np.degrees(np.arccos(cos.max(axis=1))).max() < 26.0
    # every direction of a dense random set within 20 deg of one of them
    rng = np.random.default_rng(0)
    u = rng.normal(size=(2000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert np.degrees(np.arccos((u @ d.T).max(axis=1))).max() < 20.0


@pytest.mark.parametrize("seed", range(5))
def test_rotation_taking_one_direction_to_another(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(2, 3))
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    for target in (b, -a, a):
        R = rotation_taking(a, target)
        np.testing.assert_allclose(R @ a, target, atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_a_ball_reaches_its_final_pose_at_any_rotation():
    X = make_pose(np.eye(3), [0.5, 0.1, 0.77])
    turned = make_pose(rotvec_to_matrix(np.array([0.3, -0.9, 0.4])), [0.51, 0.1, 0.77])
    e_p, e_r = pose_error(turned, X, symmetries(load_object("sphere")))
    assert e_r > 0.5  # the icosphere's own 12 turns do not hold this one
    assert pose_error(turned, X, any_rotation=True) == pytest.approx((0.01, 0.0))
    assert e_p == pytest.approx(0.01)


def test_a_ball_may_rest_on_any_point():
    ball = load_object("sphere")
    planes = place_planes(ball, np.eye(3))
    assert planes.shape == (64, 4)
    np.testing.assert_allclose(planes[:, 3], -R_SPHERE, atol=5e-4)  # faceting
    # a hand wrapping 120 deg about u, 5 mm off the surface: under the ball at the six
    # axis directions the mesh's own symmetries give, clear of the table with u up
    u = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)
    rng = np.random.default_rng(1)
    s = rng.normal(size=(4000, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    cap = (R_SPHERE + 0.005) * s[s @ u >= np.cos(np.radians(120.0))]
    V = np.asarray(ball.vertices)
    axis_planes = np.array(
        [np.concatenate([S.T[:, 2], [np.min(V @ S.T[:, 2])]]) for S in symmetries(ball)]
    )
    assert not placeable(cap[None], axis_planes)[0]
    assert placeable(cap[None], planes)[0]
    assert place_planes(load_object("cube"), np.eye(3)).shape == (6, 4)  # unchanged


@pytest.fixture(scope="module")
def ball_checks(scene_checks):
    return scene_checks("sphere")


def _side_grasp() -> np.ndarray:
    """X_OG of a palm 3 cm from the ball on its +x side, its approach axis z_G = -x_O."""
    R_OG = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    return make_pose(R_OG, [R_SPHERE + 0.03, 0.0, 0.0])


def test_round_targets_put_the_palm_above_the_ball(ball_checks):
    X_OG = _side_grasp()
    targets = ball_checks.round_targets(X_OG)
    assert ball_checks.round and len(targets) == 18
    for k, X_WO in enumerate(targets):
        np.testing.assert_allclose(X_WO[:3, 3], ball_checks.X_WO_target[:3, 3])
        z_G = (X_WO @ X_OG)[:3, 2]
        if k < 3:  # palm straight down, at three turns about z_W
            np.testing.assert_allclose(z_G, [0.0, 0.0, -1.0], atol=1e-12)
        else:  # the nearest resting directions of the lattice
            assert np.degrees(np.arccos(-z_G[2])) < 40.0


def test_a_ball_held_from_the_side_is_released_palm_down(ball_checks):
    gripper = ball_checks.hands.grippers["receiver"]
    hand = ball_checks.held(gripper.joint_positions(np.array([0.3, 0.3])), _side_grasp())
    release = ball_checks.release_height(hand, gripper.q_open)
    assert release is not None
    z_G = (release.X_WO_final @ _side_grasp())[:3, 2]
    assert np.degrees(np.arccos(-z_G[2])) < 30.0
    np.testing.assert_allclose(release.X_WO_final[:3, 3], ball_checks.X_WO_target[:3, 3])
