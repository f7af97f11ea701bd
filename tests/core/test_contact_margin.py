"""execution.contact_margin: how far a grasp's pads sit from the edges of the face they
press on (the Franka hand on the 73 mm cube, from above, fingers sliding along x)."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.execution.contact_margin import RADII, SAFE_MARGIN, rim_margin
from handoff_core.gripper import load_gripper
from handoff_core.objects import load_object
from handoff_core.paths import config_path
from handoff_core.transforms import make_pose

HALF = 0.0365  # the cube's half edge [m]
FROM_ABOVE = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # z_G = -z_O


@pytest.fixture(scope="module")
def hand_and_cube():
    return load_gripper(config_path("grippers/panda_hand.yaml")), load_object("cube")


def _closed_on_the_cube(hand, y: float, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """The hand above the cube, palm axis down, pads `depth` below the top face, the
    jaw's centre `y` [m] off the cube's centre across the fingers' width; fingers closed
    onto the x faces."""
    p_GC, _ = hand.virtual_contacts(hand.q_open)
    X_OG = make_pose(FROM_ABOVE, [0.0, y, HALF - depth + p_GC[0, 2]])
    # each pad's contact reaches |x| = HALF at q = q_open - (|p_x at q_open| - HALF)
    q = hand.q_open - (np.abs(p_GC[:, 1]) - HALF)
    return X_OG, q


def test_pads_in_the_middle_of_their_faces_have_the_full_margin(hand_and_cube):
    hand, cube = hand_and_cube
    X_OG, q = _closed_on_the_cube(hand, 0.0, 0.02)
    assert rim_margin(cube.mesh, hand, X_OG, q) == max(RADII)


@pytest.mark.parametrize("y", [HALF, HALF - 0.002, -HALF + 0.001])
def test_pads_at_an_edge_of_their_faces_have_none(hand_and_cube, y):
    hand, cube = hand_and_cube
    X_OG, q = _closed_on_the_cube(hand, y, 0.02)
    assert rim_margin(cube.mesh, hand, X_OG, q) < SAFE_MARGIN


def test_the_margin_is_the_distance_to_the_nearest_edge(hand_and_cube):
    hand, cube = hand_and_cube
    X_OG, q = _closed_on_the_cube(hand, HALF - 0.007, 0.02)  # 7 mm from the y edge
    assert rim_margin(cube.mesh, hand, X_OG, q) == pytest.approx(0.006)
    X_OG, q = _closed_on_the_cube(hand, 0.0, 0.0045)  # 4.5 mm below the top edge
    assert rim_margin(cube.mesh, hand, X_OG, q) == pytest.approx(0.004)


def test_a_hand_that_touches_nothing_has_no_margin(hand_and_cube):
    hand, cube = hand_and_cube
    X_OG, q = _closed_on_the_cube(hand, 0.0, -0.01)  # the pads 1 cm above the top face
    assert rim_margin(cube.mesh, hand, X_OG, q) == 0.0
