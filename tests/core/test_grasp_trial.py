"""The grasp trial in the simulator (`sim.grasp_trial`) and the hander's use of it.

Physical outcomes: how far the object rose with the hand, whether it stayed in it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.errors import SceneError
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import HanderParams, ParameterError
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.sim.grasp_trial import GraspTrial, GraspTrialParams
from handoff_core.sim.world import SimParams
from handoff_core.transforms import invert_pose, make_pose

LEAD = 11_340.0  # kg/m^3: the 73 mm cube weighs 4.4 kg, 43 N against 3 x 13.3 N of grip


@pytest.fixture(scope="module")
def setup():
    scene = load_scene()
    gripper = load_gripper(scene.arm("hander").gripper)
    cube = load_object("cube")
    return scene, gripper, cube, scene.object_pose_on_table(cube.vertices)


def top_grasp(gripper, height: float = 0.069):
    """The palm `height` [m] above the cube's centre, approaching straight down, the
    fingers half shaped: the thumb on one side face, index and pinkie on the other."""
    X_OG = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, height]))
    return X_OG, gripper.joint_positions(np.array([0.2, 0.2]))


def test_a_side_grasp_lifts_the_cube_with_the_hand(setup):
    _, gripper, cube, X_WO = setup
    X_OG, q_pre = top_grasp(gripper)
    params = GraspTrialParams()
    out = GraspTrial(gripper, cube, params).run(X_WO, X_OG, q_pre)
    assert out.held, out.message
    # the object rose with the hand (5 cm), at most settling a little in the fingers
    assert params.min_lift_fraction * params.lift_height <= out.lift <= params.lift_height + 0.005
    assert out.slip < params.max_slip
    assert {"kg3_thumb_distal", "kg3_index_distal"} <= set(out.contact_links)


def test_the_same_grasp_leaves_a_lead_cube_on_the_table(setup):
    _, gripper, cube, X_WO = setup
    X_OG, q_pre = top_grasp(gripper)
    lead = GraspTrialParams(sim=SimParams(density=LEAD))
    out = GraspTrial(gripper, cube, lead).run(X_WO, X_OG, q_pre)
    assert not out.held
    assert abs(out.lift) < 0.005  # the fingers slid up its sides; it never left the table
    assert "rose" in out.message


def test_fingers_that_close_in_the_air_hold_nothing(setup):
    _, gripper, cube, X_WO = setup
    X_OG, q_pre = top_grasp(gripper, height=0.25)
    out = GraspTrial(gripper, cube).run(X_WO, X_OG, q_pre)
    assert not out.held and out.contact_links == ()
    assert "without touching" in out.message


def test_a_pinned_object_is_held_once_the_pin_is_gone(setup):
    """The receiver's case: the object held in the air while the fingers close."""
    _, gripper, cube, X_WO = setup
    X_OG, q_pre = top_grasp(gripper)
    X_WO_air = X_WO.copy()
    X_WO_air[2, 3] += 0.3
    trial = GraspTrial(gripper, cube)
    held = trial.run(X_WO_air, X_OG, q_pre, support="pinned")
    assert held.held and held.lift == 0.0 and held.slip < 0.05
    dropped = GraspTrial(gripper, cube, GraspTrialParams(sim=SimParams(density=LEAD)))
    assert not dropped.run(X_WO_air, X_OG, q_pre, support="pinned").held


def test_a_trial_depends_on_its_arguments_alone(setup):
    _, gripper, cube, X_WO = setup
    trial = GraspTrial(gripper, cube)
    X_OG, q_pre = top_grasp(gripper)
    first = trial.run(X_WO, X_OG, q_pre)
    trial.run(X_WO, *top_grasp(gripper, height=0.25))
    again = trial.run(X_WO, X_OG, q_pre)
    assert (again.lift, again.slip, again.held) == (first.lift, first.slip, first.held)


@pytest.mark.parametrize(
    "field, value",
    [
        ("hold_time", 0.0),
        ("lift_height", -0.05),
        ("max_slip", float("nan")),
        ("settle_time", -1.0),
        ("min_lift_fraction", 1.5),
    ],
)
def test_bad_trial_settings_are_refused(setup, field, value):
    _, gripper, cube, _ = setup
    with pytest.raises(SceneError, match=field):
        GraspTrial(gripper, cube, replace(GraspTrialParams(), **{field: value}))


def test_an_unknown_support_is_refused(setup):
    _, gripper, cube, X_WO = setup
    with pytest.raises(SceneError, match="support"):
        GraspTrial(gripper, cube).run(X_WO, *top_grasp(gripper), support="floating")


def test_physics_trial_must_be_a_boolean():
    with pytest.raises(ParameterError, match="physics_trial"):
        HanderParams(physics_trial=1).validate()


def test_the_trial_is_off_by_default_and_on_in_its_method():
    from handoff_core.evaluation.methods import method

    assert HanderParams().physics_trial is False
    assert method("physics-trial").hander_params().physics_trial is True
    assert method("thesis").hander_params().physics_trial is False


@pytest.fixture(scope="module")
def cube_plan(setup):
    scene, _, _, X_WO = setup
    planner = HanderPlanner.from_scene(scene)
    X_BO = invert_pose(scene.arm("hander").X_WB) @ X_WO
    return planner, X_BO, HanderParams(n_iterations=6000, k=3, seed=0, physics_trial=True)


def test_the_handers_grasps_each_lift_the_object(setup, cube_plan):
    _, _, cube, X_WO = setup
    planner, X_BO, params = cube_plan
    plan = planner.plan(cube, X_BO, params)
    assert len(plan.grasps) == 3
    assert plan.stats["physics_trials"] >= 3
    assert plan.timing["physics_trial"] > 0
    trial = GraspTrial(planner.gripper, cube)
    for g in plan.grasps:  # tried again: each one rises with the hand
        q_pre = planner.gripper.joint_positions(g.hander.amplitudes)
        out = trial.run(X_WO, g.hander.X_OG, q_pre)
        assert out.held and out.lift >= 0.025, (g.rank, out.message)


def test_a_lead_cube_drops_in_simulation_when_the_weight_check_is_off(setup, cube_plan):
    _, _, cube, _ = setup
    planner, X_BO, params = cube_plan
    lead = replace(params, object_density=LEAD, hold_weight=False)
    plan = planner.plan(cube, X_BO, lead)
    assert plan.grasps == []
    codes = {g.rejection_code for g in plan.rejected}
    assert RejectionCode.DROPS_IN_SIMULATION in codes
    assert plan.stats["physics_dropped"] == plan.stats["physics_trials"] > 0
    assert "DROPS_IN_SIMULATION" in plan.shortfall
    off = planner.plan(cube, X_BO, replace(lead, physics_trial=False))
    assert len(off.grasps) == 3 and off.stats["physics_trials"] == 0
