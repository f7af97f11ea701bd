"""Choosing the handoff pose for the receiver (thesis §6.3, execution.placement)."""

from __future__ import annotations

import argparse
import math
import re

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.execution.attached import HandModels
from handoff_core.execution.cli import register
from handoff_core.execution.params import ExecutionParams
from handoff_core.execution.placement import (
    PlacementChooser,
    PlacementParams,
    joint_margin,
    rot_z,
)
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.markers import placement_markers
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.objects import load_object
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose

OUT_OF_REACH = [0.30, 0.45, 1.0]
"""0.92 m from the receiver's shoulder (reach 0.86 m), 0.54 m from the hander's."""


def scene_with_handoff_at(tmp_path, position: list[float]) -> str:
    """A copy of the default scene whose handoff pose is at `position` [m]."""
    text = config_path("scenes/handoff.yaml").read_text()
    moved, n = re.subn(
        r"(handoff:\n(?:  #.*\n)*  X_WO: \{position: )\[[^\]]*\]", rf"\g<1>{position}", text
    )
    assert n == 1
    path = tmp_path / "scene.yaml"
    path.write_text(moved)
    return str(path)


@pytest.fixture(scope="module")
def far_scene(tmp_path_factory):
    return load_scene(scene_with_handoff_at(tmp_path_factory.mktemp("scene"), OUT_OF_REACH))


@pytest.fixture(scope="module")
def held(far_scene):
    """The cube grasped by the hander (IK-feasible at the fixed handoff pose) and its
    receivers, planned at small n: the third of the hander's grasps, one that, once
    turned or moved, both presents the cube to some receivers and can retreat (the
    first two are held where the hander cannot retreat from any receivable pose)."""
    obj = load_object("cube")
    hander = HanderPlanner.from_scene(far_scene, "hander")
    X_BO = invert_pose(far_scene.arm("hander").X_WB) @ far_scene.X_WO_handoff
    grasp = hander.plan(obj, X_BO, HanderParams(n_iterations=6000, k=4, seed=1)).grasps[2]
    receiver = ReceiverPlanner.from_scene(far_scene, "receiver")
    params = ReceiverParams(n_iterations=6000, k=6, seed=1, pool=12)
    evaluation = receiver.evaluate(obj, grasp.hander, hander.gripper, params)
    return obj, grasp.hander, evaluation.pairs


def test_placement_finds_a_pose_the_receiver_reaches_where_the_fixed_one_is_out(far_scene, held):
    obj, grasp, pairs = held
    assert pairs
    motion = MotionPlanner.from_scene(far_scene)
    chooser = PlacementChooser(HandModels(motion), 0.08, retreat_distance=0.08)
    placement = chooser.choose(grasp.q_fingers, invert_pose(grasp.X_OG), pairs, obj.mesh, seed=1)
    fixed, best = placement.fixed, placement.best
    # the fixed pose is the scene's, and no receiver reaches it
    assert np.allclose(fixed.X_WO, far_scene.X_WO_handoff, atol=1e-9)
    assert fixed.reachable == [] and fixed.score == 0.0
    # the chosen pose: some receivers take the cube there, checked again here by IK
    assert best.score > 0.0 and best.reachable
    assert best.q_hander is not None and 0.0 <= best.hander_margin <= 0.5
    kin = motion.arm("receiver").kinematics
    X_BW = invert_pose(far_scene.arm("receiver").X_WB)
    rng = np.random.default_rng(0)
    i = best.reachable[0]
    X_OG = pairs[i].receiver.X_OG
    assert kin.ik(X_BW @ best.X_WO @ X_OG, restarts=8, rng=rng).success
    assert not kin.ik(X_BW @ fixed.X_WO @ X_OG, restarts=8, rng=rng).success
    # the hander reaches the chosen pose and can retreat 8 cm from it along its palm axis
    hander = motion.arm("hander").kinematics
    X_BG = invert_pose(far_scene.arm("hander").X_WB) @ best.X_WO @ grasp.X_OG
    X_fk = hander.fk(best.q_hander)  # IK tolerances: 1 mm, 0.01 rad
    assert np.allclose(X_fk[:3, 3], X_BG[:3, 3], atol=2e-3)
    assert np.allclose(X_fk[:3, :3], X_BG[:3, :3], atol=2e-2)
    X_BG[:3, 3] -= 0.08 * X_BG[:3, 2]
    assert hander.ik(X_BG, best.q_hander, restarts=8, rng=rng).success
    # the object is still held the same way: only the pose of the hand changed
    X_GO = invert_pose(grasp.X_OG)
    X_WG = best.X_WO @ grasp.X_OG
    assert np.allclose(X_WG @ X_GO, best.X_WO, atol=1e-12)
    R_turn = (fixed.X_WO @ grasp.X_OG)[:3, :3].T @ X_WG[:3, :3]
    assert np.allclose(R_turn, rot_z(best.angle)[:3, :3], atol=1e-9)
    # its markers: the object at the chosen pose, one bar per scored candidate
    mesh, bars = placement_markers(obj, placement)
    assert np.allclose(mesh.X_FM, best.X_WO)
    scored = {tuple(np.round(c.X_WO[:3, 3], 6)) for c in placement.candidates if c.score > 0}
    assert len(bars) == len(scored)
    assert all(b.scale[2] > 0 for b in bars)


def test_candidates_lie_in_both_arms_reach_and_keep_the_fixed_pose_first(far_scene):
    motion = MotionPlanner.from_scene(far_scene)
    chooser = PlacementChooser(HandModels(motion), 0.08, PlacementParams(angles=(0.0, 1.0)))
    points = chooser.positions()
    assert np.allclose(points[0], OUT_OF_REACH)
    for arm in ("hander", "receiver"):
        X_BW = invert_pose(far_scene.arm(arm).X_WB)
        p_B = points[1:] @ X_BW[:3, :3].T + X_BW[:3, 3]
        assert np.all(motion.arm(arm).kinematics.reachable(p_B))
    assert 1 < len(points) < 27
    X_GO = np.eye(4)
    X_GO[:3, 3] = [0.0, 0.0, 0.05]
    candidates = chooser.candidates(X_GO, invert_pose(X_GO))
    assert len(candidates) == 2 * len(points)
    assert all(np.allclose(c.X_WO[:3, 3], p) for c, p in zip(candidates[::2], points, strict=True))


def test_joint_margin():
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 4.0])
    assert joint_margin(np.array([0.0, 2.0]), lo, hi) == pytest.approx(0.5)
    assert joint_margin(np.array([0.9, 2.0]), lo, hi) == pytest.approx(0.05)
    assert rot_z(math.pi / 2)[:3, :3] @ np.array([1.0, 0.0, 0.0]) == pytest.approx([0, 1, 0])


def _execute(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="handoff")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["execute", *argv])
    return args.func(args)


def test_cli_refuses_contradictory_replan_flags_and_bad_placements(capfd):
    assert _execute(["--object", "cube", "--replan", "on", "--plan-receivers"]) == 2
    out, err = capfd.readouterr()
    assert out == "" and "--replan on" in err
    with pytest.raises(PlanningError, match="placement"):
        ExecutionParams(placement="anywhere").validate()
    with pytest.raises(PlanningError, match="replan_fraction"):
        ExecutionParams(replan_fraction=0.0).validate()
