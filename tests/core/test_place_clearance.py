"""handoff_core.place_clearance: the table planes of an object set down at its final pose
(up to its symmetries), and the receiver planner keeping only receiving grasps whose hand
is above the table there (CANNOT_PLACE otherwise), where without the check every one of
them has a finger under the object."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import ParameterError
from handoff_core.paths import config_path
from handoff_core.place_clearance import place_planes, placeable, placeable_postures
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import rotvec_to_matrix, transform_points


def test_planes_of_the_final_orientations():
    # a cube lands on any of its 6 faces, 3.65 cm below its centre
    cube = place_planes(load_object("cube"), np.eye(3))
    assert cube.shape == (6, 4)
    np.testing.assert_allclose(np.abs(cube[:, :3]).sum(axis=0), [2, 2, 2])
    np.testing.assert_allclose(cube[:, 3], -0.0365)
    # a box of three different sides on its bottom face or, turned over, its top
    box = place_planes(load_object("small_box"), np.eye(3))
    np.testing.assert_allclose(box, [[0, 0, -1, -0.0285], [0, 0, 1, -0.0285]], atol=1e-9)
    # set down on its side (turned 90 degrees about x_W): O's -y or +y faces down
    turned = place_planes(load_object("small_box"), rotvec_to_matrix(np.array([np.pi / 2, 0, 0])))
    np.testing.assert_allclose(np.abs(turned[:, 1]), [1, 1], atol=1e-9)
    np.testing.assert_allclose(turned[:, 3], -0.071 / 2, atol=1e-9)


def test_one_plane_must_take_every_sample():
    planes = np.array([[0, 0, 1, -0.03], [0, 0, -1, -0.03]])  # bottom or top down
    above_bottom = np.array([[[0, 0, -0.02], [0, 0, 0.05]]])  # above the bottom plane
    under_both = np.array([[[0, 0, -0.04], [0, 0, 0.04]]])  # one under each
    assert placeable(np.concatenate([above_bottom, under_both]), planes).tolist() == [
        True,
        False,
    ]
    assert not placeable(above_bottom, planes, margin=0.02)  # 1 cm above it, not 2
    assert placeable_postures([above_bottom[0], np.array([[0, 0, 0.0]])], planes)
    assert not placeable_postures([above_bottom[0], np.array([[0, 0, -0.05]])], planes)


@pytest.fixture(scope="module")
def kg3():
    return load_gripper(config_path("grippers/kg3.yaml"))


@pytest.mark.parametrize("name", ["small_box", "small_cylinder"])
def test_receivers_leave_the_object_placeable(kg3, name):
    """The evaluation's PLACE_FAILED objects: at these settings all three receivers found
    without the check have a finger under the object (measured); with it, none."""
    obj = load_object(name)
    hander = (
        HanderPlanner(kg3, None, None, np.eye(4))
        .plan(obj, np.eye(4), HanderParams(n_iterations=5000, k=1, seed=3))
        .grasps[0]
        .hander
    )
    planes = place_planes(obj, np.eye(3))
    params = ReceiverParams(n_iterations=6000, k=3, seed=2, pool=12)

    def placeable_pairs(evaluation) -> list[bool]:
        return [
            placeable_postures(
                [transform_points(p.receiver.X_OG, kg3.surface_points(p.receiver.q_fingers))],
                planes,
            )
            for p in evaluation.pairs
        ]

    blind = ReceiverPlanner(kg3).evaluate(obj, hander, kg3, params)
    assert len(blind.pairs) == 3 and not any(placeable_pairs(blind))
    checked = ReceiverPlanner(kg3, R_WO_final=np.eye(3))
    on = checked.evaluate(obj, hander, kg3, params)
    assert len(on.pairs) == 3 and all(placeable_pairs(on))
    off = checked.evaluate(obj, hander, kg3, replace(params, place_clear=False))
    assert [p.receiver.cost for p in off.pairs] == [p.receiver.cost for p in blind.pairs]
    assert all(
        r.rejection_reason.startswith("the hand is under the object")
        for r in on.rejected
        if r.rejection_code is RejectionCode.CANNOT_PLACE
    )


def test_the_scene_gives_the_final_orientation(kg3):
    scene = load_scene()
    planner = ReceiverPlanner.from_scene(scene)
    np.testing.assert_allclose(planner.R_WO_final, scene.X_WO_final[:3, :3])
    assert planner.place_planes(load_object("cube"), ReceiverParams(place_clear=False)) is None
    with pytest.raises(ParameterError, match="place_clear"):
        ReceiverParams(place_clear="yes").validate()
