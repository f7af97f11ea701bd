"""handoff_core.weight_load and `gws.grasp_quality(..., loads=)`: the total normal force a
grasp needs to hold the object's weight, against values computed by hand; and the hander
planner refusing the grasps its gripper's grip force cannot lift with (CANNOT_HOLD_WEIGHT).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.gws import GwsParams, grasp_quality
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import HanderParams, ParameterError, ReceiverParams
from handoff_core.receiver_planner import ReceiverPlanner
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, rotvec_to_matrix
from handoff_core.weight_load import GRAVITY, ObjectWeight, object_weight, weight_loads

HALF = 0.0365  # the Table 5.1 cube's half side [m]
SCALE = 0.05  # torque scale [m]
MU = 0.5


def side_pinch(x_offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Two contacts on each of the cube's +-y faces at x = x_offset +- 2 cm, z = +-1 cm,
    pressing inwards: a pinch from the sides, as a hand takes a box off a table."""
    p, n = [], []
    for side in (-1.0, 1.0):
        for dx, dz in ((-0.02, -0.01), (0.02, 0.01), (-0.02, 0.01), (0.02, -0.01)):
            p.append([x_offset + dx, side * HALF, dz])
            n.append([0.0, -side, 0.0])
    return np.array(p), np.array(n)


def test_the_weight_of_the_cube_at_its_centre():
    cube = load_object("cube")
    weight = object_weight(cube, 500.0)
    assert weight.mass == pytest.approx(500.0 * 0.073**3, rel=1e-6)  # 0.19 kg
    np.testing.assert_allclose(weight.p_OCom, 0.0, atol=1e-9)
    (upright,) = weight_loads(weight, np.eye(3)[None], SCALE)
    np.testing.assert_allclose(upright, [0, 0, weight.mass * GRAVITY, 0, 0, 0], atol=1e-12)
    # the object turned 90 degrees about x_W: its +y axis points up
    (turned,) = weight_loads(weight, rotvec_to_matrix(np.array([math.pi / 2, 0, 0]))[None], SCALE)
    np.testing.assert_allclose(turned, [0, weight.mass * GRAVITY, 0, 0, 0, 0], atol=1e-12)
    # a centre of mass 10 cm along x: the contacts must also cancel its torque about O
    (off,) = weight_loads(ObjectWeight(1.0, np.array([0.1, 0, 0])), np.eye(3)[None], SCALE)
    np.testing.assert_allclose(off, [0, 0, GRAVITY, 0, -0.1 * GRAVITY / SCALE, 0], atol=1e-12)
    with pytest.raises(PlanningError, match="density"):
        object_weight(cube, 0.0)


def test_a_side_pinch_needs_the_weight_over_the_friction():
    """Held from the sides, friction alone carries the weight W: the total normal force is
    W / mu if a cone edge points straight up, at most W / (mu cos(pi/8)) with 8 edges."""
    p, n = side_pinch()
    W = 0.2 * GRAVITY
    loads = weight_loads(ObjectWeight(0.2, np.zeros(3)), np.eye(3)[None], SCALE)
    quality = grasp_quality(p, n, GwsParams(mu=MU), SCALE, loads=loads)
    assert quality.epsilon > 0
    assert W / MU - 1e-9 <= quality.hold_force <= W / (MU * math.cos(math.pi / 8)) + 1e-9
    twice = grasp_quality(p, n, GwsParams(mu=MU), SCALE, loads=2 * loads)
    assert twice.hold_force == pytest.approx(2 * quality.hold_force)  # linear in the load
    grippier = grasp_quality(p, n, GwsParams(mu=2 * MU), SCALE, loads=loads)
    assert grippier.hold_force < quality.hold_force
    assert grasp_quality(p, n, GwsParams(mu=MU), SCALE).hold_force == 0.0  # no loads


def test_a_pinch_far_from_the_centre_of_mass_needs_more_force():
    """The same pinch moved along the box: the weight's torque about the contacts grows
    with the lever arm, and so does the grip it takes (the large box held near one end)."""
    loads = weight_loads(ObjectWeight(0.2, np.zeros(3)), np.eye(3)[None], SCALE)
    forces = [
        grasp_quality(*side_pinch(x), GwsParams(mu=MU), SCALE, loads=loads).hold_force
        for x in (0.0, 0.04, 0.08)
    ]
    assert forces[0] < forces[1] < forces[2]
    assert forces[2] > 2 * forces[0]


def test_without_force_closure_nothing_is_held():
    p, n = side_pinch()
    one_side = p[:, 1] > 0
    loads = weight_loads(ObjectWeight(0.2, np.zeros(3)), np.eye(3)[None], SCALE)
    q = grasp_quality(p[one_side], n[one_side], GwsParams(mu=MU), SCALE, loads=loads)
    assert q.epsilon == 0.0 and q.hold_force == math.inf
    with pytest.raises(ValueError, match="loads"):
        grasp_quality(p, n, GwsParams(mu=MU), SCALE, loads=np.zeros((1, 5)))


def test_the_planner_refuses_grasps_that_cannot_lift_the_object():
    """A cube of lead (11,340 kg/m^3, 4.4 kg) is beyond the KG-3's 40 N of grip with
    mu = 0.5 from the sides; at 500 kg/m^3 (0.19 kg) every grasp returned holds it."""
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene, "hander")
    cube = load_object("cube")
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(cube.vertices)
    params = HanderParams(n_iterations=3000, k=3, seed=1)
    light = planner.plan(cube, X_BO, params)
    grip = planner.gripper.grip_force
    assert len(light.grasps) == 3
    assert all(0 < g.hander.hold_force <= grip for g in light.grasps)
    lead = planner.plan(cube, X_BO, replace(params, object_density=11_340.0))
    assert lead.grasps == []
    refused = [r for r in lead.rejected if r.rejection_code is RejectionCode.CANNOT_HOLD_WEIGHT]
    assert refused and all(r.hold_force > grip for r in refused)
    assert "CANNOT_HOLD_WEIGHT" in lead.shortfall
    assert f"the gripper gives {grip:.0f} N" in refused[0].rejection_reason
    off = planner.plan(cube, X_BO, replace(params, object_density=11_340.0, hold_weight=False))
    assert len(off.grasps) == 3 and all(g.hander.hold_force == 0.0 for g in off.grasps)


def test_receivers_must_carry_the_weight_alone():
    """Once the hander lets go the receiver holds the object by itself, at the scene's
    handoff and final orientations: no receiving grasp of the lead cube holds it, every
    one of the light cube does, and without the check the lead cube gets receivers."""
    scene = load_scene()
    hander = HanderPlanner.from_scene(scene, "hander")
    receiver = ReceiverPlanner.from_scene(scene)
    assert len(receiver.R_WOs) == 2
    cube = load_object("cube")
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(cube.vertices)
    grasp = hander.plan(cube, X_BO, HanderParams(n_iterations=3000, k=1, seed=1)).grasps[0]
    params = ReceiverParams(n_iterations=3000, k=3, seed=1, target_angle=scene.target_angle())
    grip = receiver.gripper.grip_force
    light = receiver.evaluate(cube, grasp.hander, hander.gripper, params)
    assert light.pairs and all(0 < p.receiver.hold_force <= grip for p in light.pairs)
    lead = receiver.evaluate(
        cube, grasp.hander, hander.gripper, replace(params, object_density=11_340.0)
    )
    refused = [r for r in lead.rejected if r.rejection_code is RejectionCode.CANNOT_HOLD_WEIGHT]
    assert lead.pairs == [] and refused and all(r.hold_force > grip for r in refused)
    off = receiver.evaluate(
        cube,
        grasp.hander,
        hander.gripper,
        replace(params, object_density=11_340.0, hold_weight=False),
    )
    assert off.pairs and all(p.receiver.hold_force == 0.0 for p in off.pairs)
    # a planner that knows no orientation checks nothing
    blind = ReceiverPlanner(receiver.gripper)
    assert blind.held_load(cube, params) is None


@pytest.mark.parametrize("role", [HanderParams, ReceiverParams])
@pytest.mark.parametrize(
    "fields, name",
    [
        ({"object_density": 0.0}, "object_density"),
        ({"object_density": float("nan")}, "object_density"),
        ({"object_density": "dense"}, "object_density"),
        ({"hold_weight": 1}, "hold_weight"),
    ],
)
def test_bad_weight_parameters(role, fields, name):
    with pytest.raises(ParameterError, match=name):
        role(**fields).validate()
