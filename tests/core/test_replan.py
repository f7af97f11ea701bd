"""The receiver re-planned on the held object (thesis §6.3): warm start and receiver IK.

A cube turned by a quarter turn about its z axis is the same cube, so a hander grasp
displaced by that turn is the planned problem seen from a turned object frame: the
receivers planned before, moved by the displacement, must be its receivers exactly. A
general displacement (a large box slid and turned in the palm) has no such answer; there
the warm re-plan is checked against a cold search from scratch on the displaced grasp.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from handoff_core.arm import load_arm
from handoff_core.execution.receiver_port import (
    LocalReceivers,
    ReceiverRequest,
    displacement_in_palm,
    warm_seeds,
)
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.obstacles import HanderObstacle
from handoff_core.paths import config_path
from handoff_core.receiver_planner import (
    ReceiverIK,
    ReceiverParams,
    ReceiverPlanner,
    moved_receivers,
)
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose, rotvec_to_matrix

N = 6000
PARAMS = ReceiverParams(n_iterations=N, k=3, seed=2, pool=12)


@pytest.fixture(scope="module")
def gripper():
    return load_gripper(config_path("grippers/kg3.yaml"))


@pytest.fixture(scope="module")
def planner(gripper):
    return ReceiverPlanner(gripper)


def planned(gripper, planner, name: str):
    """(object, hander grasp, receivers evaluated for it) at small n."""
    obj = load_object(name)
    hander = HanderPlanner(gripper, None, None, np.eye(4))
    grasp = hander.plan(obj, np.eye(4), HanderParams(n_iterations=5000, k=1, seed=3))
    grasp = grasp.grasps[0].hander
    return obj, grasp, planner.evaluate(obj, grasp, gripper, PARAMS)


@pytest.fixture(scope="module")
def cube(gripper, planner):
    return planned(gripper, planner, "cube")


@pytest.fixture(scope="module")
def box(gripper, planner):
    return planned(gripper, planner, "large_box")


def held_by(grasp, D):
    """The hander grasp with the object displaced by D in the palm: X_GO' = X_GO D."""
    return dataclasses.replace(grasp, X_OG=invert_pose(invert_pose(grasp.X_OG) @ D))


QUARTER = make_pose(rotvec_to_matrix([0.0, 0.0, math.pi / 2]), [0.0, 0.0, 0.0])
SLID = make_pose(rotvec_to_matrix([0.0, 0.0, math.radians(12.0)]), [0.008, -0.005, 0.0])


def test_displacement_in_the_palm_is_measured_in_mm_and_deg(cube):
    _, grasp, _ = cube
    X_GO = invert_pose(grasp.X_OG)
    shift, turn = displacement_in_palm(X_GO, X_GO @ SLID)
    # the object origin moved by R_GO p_D: |p_D| = 9.4 mm; the frame turned 12 deg
    assert shift == pytest.approx(math.hypot(0.008, 0.005), abs=1e-12)
    assert turn == pytest.approx(math.radians(12.0), abs=1e-9)


def test_receivers_follow_the_object_turned_in_the_palm_by_a_symmetry(cube, gripper, planner):
    """The quarter-turned cube is the same problem: with no annealing budget beyond the
    starting states, the warm re-plan returns the planned receivers moved by D^-1,
    closed to the same fingers and the same quality, in the displaced frame."""
    obj, grasp, evaluation = cube
    held = held_by(grasp, QUARTER)
    receivers = [p.receiver for p in evaluation.pairs]
    seeds = moved_receivers(receivers, grasp.X_OG, held.X_OG)
    for g, s in zip(receivers, seeds, strict=True):
        assert np.allclose(s.X_OG, invert_pose(QUARTER) @ g.X_OG, atol=1e-12)
    chains = PARAMS.n_chains
    budget = ReceiverParams(n_iterations=chains, k=3, seed=2, pool=12)
    warm = planner.evaluate(obj, held, gripper, budget, warm_start=seeds)
    assert warm.stats["warm_seeds"] == len(seeds)
    by_quality = {round(p.receiver.quality, 9): p.receiver for p in warm.pairs}
    for g in receivers:
        match = by_quality.get(round(g.quality, 9))
        assert match is not None, "a planned receiver is missing from the re-plan"
        assert np.allclose(match.X_OG, invert_pose(QUARTER) @ g.X_OG, atol=1e-6)
        assert np.allclose(match.q_fingers, g.q_fingers, atol=1e-6)
    # planning from scratch on the turned cube finds receivers of that quality too, and
    # the plan's receivers left where they were (in O) no longer fit the held cube
    cold = planner.evaluate(obj, held, gripper, PARAMS)
    assert cold.pairs and cold.Q_r == pytest.approx(evaluation.Q_r, abs=0.35)
    stale = planner.evaluate(obj, held, gripper, budget, warm_start=receivers)
    assert stale.stats.get("best_cost", math.inf) > warm.stats["best_cost"] + 1e-6


def test_warm_start_reaches_the_cold_best_cost_in_fewer_iterations(box, gripper, planner):
    """Same seed, same displaced grasp: the warm search (seeded with the moved receivers)
    gets to the cold run's best cost in fewer cost evaluations than the cold run."""
    obj, grasp, evaluation = box
    held = held_by(grasp, SLID)
    hander = HanderObstacle(gripper, held.X_OG, held.q_fingers)
    seeds = warm_seeds(evaluation.pairs, grasp.X_OG, held.X_OG)
    _, cold = planner.search(obj, hander, PARAMS)
    _, warm = planner.search(obj, hander, PARAMS, warm_start=seeds)
    best = float(cold.costs[0])

    def evaluations_to(result) -> int:
        hit = np.flatnonzero(result.history_best <= best + 1e-12)
        return int(result.history_evaluations[hit[0]]) if hit.size else N + 1

    cold_n = evaluations_to(cold)
    assert evaluations_to(warm) < cold_n
    # a quarter of the budget, warm (the executive's re-plan): receivers, every one clear
    # of the hander where it now holds the box
    quarter = ReceiverParams(n_iterations=N // 4, k=3, seed=2, pool=12)
    replan = planner.evaluate(obj, held, gripper, quarter, warm_start=seeds)
    assert replan.pairs
    for pair in replan.pairs:
        depth = planner.grippers_penetration(
            hander, pair.receiver.X_OG, pair.receiver.q_fingers, PARAMS.dense_spacing
        )
        assert depth <= PARAMS.penetration_tolerance


def test_receiver_ik_inside_the_search_keeps_only_reachable_receivers(cube, gripper, planner):
    """With the object at the scene's handoff pose every receiver returned has arm joints
    that put the palm on its grasp; out of the arm's reach there is none, and the reply
    says why."""
    obj, grasp, evaluation = cube
    scene = load_scene()
    arm = load_arm(scene.arm("receiver").urdf, tip_frame=gripper.palm_link)
    X_WB = scene.arm("receiver").X_WB
    port = LocalReceivers(planner, gripper, arm, X_WB)
    seeds = warm_seeds(evaluation.pairs, grasp.X_OG, grasp.X_OG)
    reply = port.evaluate(ReceiverRequest(obj, grasp, PARAMS, seeds, scene.X_WO_handoff))
    assert reply.pairs and reply.stats["ik_checks"] > 0
    X_BO = invert_pose(X_WB) @ scene.X_WO_handoff
    for pair in reply.pairs:
        g = pair.receiver
        assert g.ik_feasible and g.q_arm is not None
        X_BG = arm.fk(g.q_arm)
        assert np.allclose(X_BG[:3, 3], (X_BO @ g.X_OG)[:3, 3], atol=2e-3)
    far = scene.X_WO_handoff.copy()
    far[:3, 3] = [-1.5, 0.0, 1.0]  # 2.6 m behind the receiver's base
    ik = ReceiverIK(arm, invert_pose(X_WB) @ far)
    none = planner.evaluate(obj, grasp, gripper, PARAMS, warm_start=seeds, ik=ik)
    assert not none.pairs
    assert none.rejection_code is RejectionCode.NO_CANDIDATE or all(
        r.rejection_code is RejectionCode.NO_IK for r in none.rejected
    )
