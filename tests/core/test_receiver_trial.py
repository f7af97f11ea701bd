"""ReceiverParams.physics_trial: receiving grasps tried in the simulator, the object pinned
at the handoff orientation, before they are accepted (`sim.grasp_trial`, "pinned").

Physical outcomes: whether the object stays in the receiver's hand once the pin is gone.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.evaluation.methods import method
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import ParameterError
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.sim.grasp_trial import GraspTrial, GraspTrialParams
from handoff_core.sim.world import SimParams
from handoff_core.transforms import make_pose

LEAD = 11_340.0  # kg/m^3: the 73 mm cube weighs 4.4 kg, 43 N against 3 x 13.3 N of grip


@pytest.fixture(scope="module")
def handoff():
    """(scene, cube, the KG-3's grasp of the cube, the scene's receiver planner)."""
    scene = load_scene()
    kg3 = load_gripper(scene.arm("hander").gripper)
    cube = load_object("cube")
    plan = HanderPlanner(kg3, None, None, np.eye(4)).plan(
        cube, np.eye(4), HanderParams(n_iterations=3000, k=1, seed=3)
    )
    return scene, cube, plan.grasps[0].hander, ReceiverPlanner.from_scene(scene)


def _params(**changes) -> ReceiverParams:
    return replace(ReceiverParams(n_iterations=3000, k=2, pool=24, seed=0), **changes)


def test_physics_trial_must_be_a_boolean():
    with pytest.raises(ParameterError, match="physics_trial") as refused:
        ReceiverParams(physics_trial=1).validate()
    assert refused.value.name == "physics_trial"


def test_the_trial_is_off_by_default_and_on_in_its_method():
    assert ReceiverParams().physics_trial is False
    assert method("receiver-trial").receiver_params().physics_trial is True
    assert method("receiver-trial").hander_params().physics_trial is False
    assert method("thesis").receiver_params().physics_trial is False


def test_each_accepted_receiver_holds_the_object_once_the_pin_is_gone(handoff):
    scene, cube, hander, planner = handoff
    ev = planner.evaluate(
        cube, hander, load_gripper(scene.arm("hander").gripper), _params(physics_trial=True)
    )
    assert len(ev.pairs) == 2
    assert ev.stats["physics_trials"] >= 2 and ev.timing["physics_trial"] > 0
    trial = GraspTrial(planner.gripper, cube)
    X_WO = make_pose(scene.X_WO_handoff[:3, :3], np.array([0.0, 0.0, 1.0]))
    for pair in ev.pairs:  # tried again, somewhere else in space: each one holds
        g = pair.receiver
        out = trial.run(X_WO, g.X_OG, planner.gripper.joint_positions(g.amplitudes), "pinned")
        assert out.held and out.slip < GraspTrialParams().max_slip, out.message


def test_a_lead_cube_slips_out_of_every_receiver_when_the_weight_check_is_off(handoff):
    scene, cube, hander, planner = handoff
    kg3 = load_gripper(scene.arm("hander").gripper)
    lead = _params(physics_trial=True, object_density=LEAD, hold_weight=False)
    ev = planner.evaluate(cube, hander, kg3, lead)
    assert ev.pairs == []
    assert RejectionCode.DROPS_IN_SIMULATION in {g.rejection_code for g in ev.rejected}
    assert ev.stats["physics_dropped"] == ev.stats["physics_trials"] > 0
    # the trial, not another check, refused them: without it the same search pairs
    off = planner.evaluate(cube, hander, kg3, replace(lead, physics_trial=False))
    assert len(off.pairs) == 2 and off.stats["physics_trials"] == 0
    # and in the simulator the lead cube leaves the hand of such a receiver
    g = off.pairs[0].receiver
    heavy = GraspTrial(planner.gripper, cube, GraspTrialParams(sim=SimParams(density=LEAD)))
    q_pre = planner.gripper.joint_positions(g.amplitudes)
    assert not heavy.run(scene.X_WO_handoff, g.X_OG, q_pre, "pinned").held


def test_no_trial_without_a_handoff_orientation(handoff):
    scene, cube, hander, planner = handoff
    blind = ReceiverPlanner(planner.gripper)  # R_WO_handoff unknown
    ev = blind.evaluate(
        cube, hander, load_gripper(scene.arm("hander").gripper), _params(physics_trial=True)
    )
    assert len(ev.pairs) == 2 and ev.stats["physics_trials"] == 0
