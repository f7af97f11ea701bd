"""`sim.trial.plan_from_closer`: a grasp motion whose pre-grasp collides or is out of
reach is planned again from half, then a quarter of the distance (the executive's and
the grasp trial's approach)."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.motion import MotionPlanner, MotionResult
from handoff_core.motion.approach import pre_grasp_pose
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.sim.trial import CLOSER_PRE_GRASP, plan_from_closer
from handoff_core.transforms import make_pose


def fails_beyond(limit: float, code: RejectionCode):
    """A planner that fails with `code` for a pre-grasp farther than `limit` [m]."""
    asked: list[float] = []

    def plan(d: float) -> MotionResult:
        asked.append(d)
        if d > limit:
            return MotionResult(False, code, f"pre-grasp {d} m back")
        return MotionResult(True, RejectionCode.NONE, "planned")

    return plan, asked


@pytest.mark.parametrize("code", CLOSER_PRE_GRASP)
def test_each_closer_reason_is_tried_from_half_and_a_quarter(code):
    plan, asked = fails_beyond(0.03, code)
    result, d = plan_from_closer(plan, 0.08)
    assert result.success and d == pytest.approx(0.02)
    assert asked == pytest.approx([0.08, 0.04, 0.02])


def test_other_failures_and_successes_are_not_tried_again():
    plan, asked = fails_beyond(0.03, RejectionCode.PLANNING_TIMEOUT)
    result, d = plan_from_closer(plan, 0.08)
    assert not result.success and d == 0.08 and asked == [0.08]
    plan, asked = fails_beyond(1.0, RejectionCode.NO_IK)
    result, d = plan_from_closer(plan, 0.08)
    assert result.success and asked == [0.08]
    plan, asked = fails_beyond(0.0, RejectionCode.NO_IK)  # never: the last failure
    result, d = plan_from_closer(plan, 0.08)
    assert result.code == RejectionCode.NO_IK and d == pytest.approx(0.02) and len(asked) == 3


def test_a_top_grasp_at_the_edge_of_the_reach_is_approached_from_nearer():
    """The JACO's palm pointing down 0.71 m out and 0.10 m up in its base frame: the IK
    reaches it and the pre-grasp 4 cm above it, not the one 8 cm above."""
    scene = load_scene()
    planner = MotionPlanner.from_scene(scene)
    cube = load_object("cube")
    world = planner.home_world(cube.mesh, scene.object_pose_on_table(cube.vertices))
    X_BG = make_pose(np.diag([1.0, -1.0, -1.0]), [0.71, 0.0, 0.10])
    far = planner.plan_to_pose("hander", X_BG, world, approach_distance=0.08)
    assert far.code == RejectionCode.NO_IK and "pre-grasp" in far.message
    result, d = plan_from_closer(
        lambda d: planner.plan_to_pose("hander", X_BG, world, approach_distance=d), 0.08
    )
    assert result.success, result.message
    assert d == pytest.approx(0.04)
    kin = planner.arm("hander").kinematics
    t0, _t1 = result.trajectory.segment_time("approach")
    start = kin.fk(result.trajectory.position_at(t0))[:3, 3]
    np.testing.assert_allclose(start, pre_grasp_pose(X_BG, 0.04)[:3, 3], atol=2e-3)
    np.testing.assert_allclose(kin.fk(result.q_goal)[:3, 3], X_BG[:3, 3], atol=2e-3)
