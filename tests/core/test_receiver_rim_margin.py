"""ReceiverParams.min_rim_margin: receiving grasps whose pads sit near an edge of the
object are refused at the closing stage (the KG-3 holds the 73 mm cube, the Franka hand
receives it, as in scenes/jaco_to_panda.yaml)."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.algorithm1 import ReceiverJob, local_evaluator
from handoff_core.contact_margin import rim_margin
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import ParameterError
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner, RimMarginCheck
from handoff_core.results import GraspResult, RejectionCode
from handoff_core.transforms import make_pose

MIN = 0.005  # [m], contact_margin.SAFE_MARGIN
HALF = 0.0365  # the cube's half edge [m]
FROM_ABOVE = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # z_G = -z_O


@pytest.fixture(scope="module")
def handoff():
    """(cube, KG-3, KG-3 grasp of the cube, Franka hand receiver planner), small n."""
    kg3 = load_gripper(config_path("grippers/kg3.yaml"))
    cube = load_object("cube")
    plan = HanderPlanner(kg3, None, None, np.eye(4)).plan(
        cube, np.eye(4), HanderParams(n_iterations=3000, k=1, seed=3)
    )
    panda = ReceiverPlanner(load_gripper(config_path("grippers/panda_hand.yaml")))
    return cube, kg3, plan.grasps[0].hander, panda


def _evaluate(handoff, min_rim_margin: float):
    cube, kg3, grasp, panda = handoff
    params = ReceiverParams(n_iterations=3000, k=3, pool=12, seed=0, min_rim_margin=min_rim_margin)
    return panda.evaluate(cube, grasp, kg3, params)


@pytest.mark.parametrize("value", [-0.001, 0.011, float("nan"), float("inf"), "5 mm", True])
def test_bad_min_rim_margin_is_refused_with_a_reason(value):
    with pytest.raises(ParameterError, match="min_rim_margin must be") as refused:
        ReceiverParams(min_rim_margin=value).validate()
    assert refused.value.name == "min_rim_margin"


def test_min_rim_margin_bounds_are_accepted():
    for value in (0.0, MIN, 0.01):
        ReceiverParams(min_rim_margin=value).validate()
    assert ReceiverParams().min_rim_margin == 0.0  # off by default


def test_no_receiver_below_the_margin_and_the_refused_are_counted(handoff):
    cube, _, _, panda = handoff
    off, on = _evaluate(handoff, 0.0), _evaluate(handoff, MIN)

    def margin(g: GraspResult) -> float:
        return rim_margin(cube.mesh, panda.gripper, g.X_OG, g.q_fingers)

    # the same search: without the margin the Franka hand's pads land on the cube's edges
    assert off.stats["rim_margin_rejected"] == 0
    assert any(margin(p.receiver) < MIN for p in off.pairs)
    assert all(margin(p.receiver) >= MIN for p in on.pairs)
    # the rim check runs after the hander-collision check and before the GWS: every
    # candidate it refused is NO_FORCE_CLOSURE with a margin below MIN, and no other is
    refused = [
        g
        for g in on.rejected
        if g.rejection_code is RejectionCode.NO_FORCE_CLOSURE and margin(g) < MIN
    ]
    assert on.stats["rim_margin_rejected"] == len(refused) > 0
    assert all("rim margin" in g.rejection_reason for g in refused)
    # the search went on past the refused ones: more candidates closed than without
    assert on.stats["candidates_closed"] >= off.stats["candidates_closed"]
    assert on.stats["candidates_closed"] == len(on.pairs) + len(on.rejected)


def test_the_check_passes_a_grasp_mid_face_and_refuses_one_on_an_edge(handoff):
    """RimMarginCheck on two Franka hand grasps of the cube from above (as in
    test_contact_margin): pads mid-face (10 mm of face around them) and pads 1 mm from
    an edge of their faces."""
    cube, _, _, panda = handoff
    hand = panda.gripper
    check = RimMarginCheck(cube, hand, MIN)
    p_GC, _ = hand.virtual_contacts(hand.q_open)
    q = hand.q_open - (np.abs(p_GC[:, 1]) - HALF)  # each pad's contact on an x face

    def grasp(depth: float) -> GraspResult:  # pads `depth` [m] below the top face
        X_OG = make_pose(FROM_ABOVE, [0.0, 0.0, HALF - depth + p_GC[0, 2]])
        return GraspResult(hand.name, X_OG, np.zeros(1), list(hand.joint_names), q)

    assert check(0, grasp(0.03), 0.0) is None
    assert check.rejected == 0
    refused = check(1, grasp(0.001), 0.0)
    assert refused.code is RejectionCode.NO_FORCE_CLOSURE
    assert "rim margin 0 mm below min_rim_margin 5.0 mm" in refused.text
    assert check.rejected == 1


def test_the_check_runs_in_forked_receiver_workers_after_the_parent(handoff):
    """trimesh's triangle index built in the parent (here by a first evaluation) finds
    nothing in a forked worker (an IndexError in its closest-point query): the margin
    uses a copy of the mesh per process, so Algorithm 1's forked receiver evaluations
    (`algorithm1.local_evaluator`, workers > 1) count the same as one in this process."""
    cube, kg3, grasp, panda = handoff
    params = ReceiverParams(n_iterations=3000, k=3, pool=12, seed=0, min_rim_margin=MIN)
    here = panda.evaluate(cube, grasp, kg3, params)
    jobs = [ReceiverJob(index=i, hander=grasp, seed=0, gws=params.gws) for i in range(2)]
    forked = local_evaluator(panda, cube, kg3, params, None, 2)(jobs)
    counts = [e.stats["rim_margin_rejected"] for e in forked]
    assert counts == [here.stats["rim_margin_rejected"]] * 2
