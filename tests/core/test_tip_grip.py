"""max_tip_fingers: closed grasps in which more under-actuated fingers than allowed touch
the object with their tips alone are refused, TIP_GRIP (`handoff_core.tip_grip`), by the
hander and the receiver planners; rigid fingers never count."""

from __future__ import annotations

import json

import numpy as np
import pytest

from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import TIP_FINGERS_ANY, ParameterError
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.results import Contact, GraspResult, RejectionCode
from handoff_core.tip_grip import TipGripCheck, proximal_links, tip_only_fingers

OFF = TIP_FINGERS_ANY


@pytest.fixture(scope="module")
def kg3():
    return load_gripper(config_path("grippers/kg3.yaml"))


def _contacts(*links: str) -> list[Contact]:
    return [Contact(np.zeros(3), np.array([0.0, 0.0, 1.0]), link) for link in links]


def _grasp(gripper, *links: str) -> GraspResult:
    q = gripper.q_open
    names = list(gripper.joint_names)
    return GraspResult(gripper.name, np.eye(4), np.zeros(2), names, q, contacts=_contacts(*links))


def _n_tips(gripper, grasp: GraspResult) -> int:
    return len(tip_only_fingers(gripper, grasp.contacts))


def test_the_kg3_fingers_proximal_phalanges_come_from_its_description(kg3):
    assert proximal_links(kg3) == {
        "thumb": "kg3_thumb_proximal",
        "index": "kg3_index_proximal",
        "pinkie": "kg3_pinkie_proximal",
    }


def test_a_finger_counts_when_it_touches_with_its_distal_phalanx_alone(kg3):
    assert tip_only_fingers(kg3, _contacts("kg3_thumb_distal", "kg3_index_distal")) == [
        "thumb",
        "index",
    ]
    # a proximal contact beside the distal one, a proximal one alone, none, the palm
    both = _contacts("kg3_thumb_proximal", "kg3_thumb_distal", "kg3_pinkie_proximal")
    assert tip_only_fingers(kg3, both) == []
    assert tip_only_fingers(kg3, _contacts("kg3_palm")) == []
    assert tip_only_fingers(kg3, []) == []


def test_a_rigid_jaw_never_counts():
    panda = load_gripper(config_path("grippers/panda_hand.yaml"))
    assert proximal_links(panda) == {}
    links = [link for link in panda.link_names if link != panda.palm_link]
    assert tip_only_fingers(panda, _contacts(*links)) == []
    assert not TipGripCheck(panda, 0).active


def test_the_check_refuses_more_tip_fingers_than_allowed_and_counts_them(kg3):
    check = TipGripCheck(kg3, 1)
    assert check.active and not TipGripCheck(kg3, 3).active
    assert check(0, _grasp(kg3, "kg3_thumb_distal", "kg3_index_proximal"), 0.0) is None
    refused = check(1, _grasp(kg3, "kg3_thumb_distal", "kg3_pinkie_distal"), 0.0)
    assert refused.code is RejectionCode.TIP_GRIP
    assert "2 under-actuated fingers (thumb, pinkie)" in refused.text
    assert check.rejected == 1


@pytest.mark.parametrize("value", [-1, 65, 1.5, "1", True, None])
def test_bad_max_tip_fingers_is_refused_with_a_reason(value):
    for params in (HanderParams, ReceiverParams):
        with pytest.raises(ParameterError, match="max_tip_fingers must be") as refused:
            params(max_tip_fingers=value).validate()
        assert refused.value.name == "max_tip_fingers"


def test_the_check_is_off_by_default_and_its_bounds_are_accepted(kg3):
    for params in (HanderParams, ReceiverParams):
        assert params().max_tip_fingers == OFF
        for value in (0, 1, OFF):
            params(max_tip_fingers=value).validate()
    assert not TipGripCheck(kg3, OFF).active


@pytest.fixture(scope="module")
def cylinder_plans(kg3):
    """Hander plans of the large cylinder (seed 1, small n) with the check at 1 and off."""
    cylinder = load_object("large_cylinder")
    planner = HanderPlanner(kg3, None, None, np.eye(4))
    budget = {"n_iterations": 4000, "k": 4, "seed": 1}
    plans = {
        m: planner.plan(cylinder, np.eye(4), HanderParams(**budget, max_tip_fingers=m))
        for m in (1, OFF)
    }
    return cylinder, plans


def test_no_hander_grasp_keeps_more_tip_fingers_than_allowed(kg3, cylinder_plans):
    _, plans = cylinder_plans
    off, on = plans[OFF], plans[1]
    # without the check fingertip pinches of the long cylinder are kept; with it, none
    assert off.stats["tip_grip_rejected"] == 0
    assert any(_n_tips(kg3, r.hander) > 1 for r in off.grasps)
    assert on.grasps and all(_n_tips(kg3, r.hander) <= 1 for r in on.grasps)
    refused = [g for g in on.rejected if g.rejection_code is RejectionCode.TIP_GRIP]
    assert on.stats["tip_grip_rejected"] == len(refused) > 0
    assert all(_n_tips(kg3, g) > 1 for g in refused)
    assert not any(g.rejection_code is RejectionCode.TIP_GRIP for g in off.rejected)


def test_no_receiver_keeps_more_tip_fingers_than_allowed(kg3, cylinder_plans):
    cylinder, plans = cylinder_plans
    hander = plans[OFF].grasps[0].hander
    receiver = ReceiverPlanner(kg3)
    budget = {"n_iterations": 3000, "k": 3, "pool": 12, "seed": 0}
    got = {
        m: receiver.evaluate(cylinder, hander, kg3, ReceiverParams(**budget, max_tip_fingers=m))
        for m in (0, OFF)
    }
    assert got[OFF].stats["tip_grip_rejected"] == 0
    assert any(_n_tips(kg3, p.receiver) > 0 for p in got[OFF].pairs)
    assert all(_n_tips(kg3, p.receiver) == 0 for p in got[0].pairs)
    refused = [g for g in got[0].rejected if g.rejection_code is RejectionCode.TIP_GRIP]
    assert got[0].stats["tip_grip_rejected"] == len(refused) > 0


def test_cli_refuses_a_bad_max_tip_fingers_and_reports_the_refused(capsys):
    from handoff_core.cli import main

    argv = ["plan", "--object", "large_cylinder", "--n-hander", "4000", "--k-hander", "2"]
    assert main([*argv, "--seed", "1", "--max-tip-fingers", "-1", "--quiet"]) == 2
    assert "max_tip_fingers must be in [0, 64], got -1" in capsys.readouterr().err
    assert main([*argv, "--seed", "1", "--max-tip-fingers", "1", "--quiet", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["stats"]["tip_grip_rejected"] > 0
    assert any(r["rejection_code"] == "TIP_GRIP" for r in doc["rejected"])
