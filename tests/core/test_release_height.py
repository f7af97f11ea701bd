"""`GraspChecks.release_height` builds the collision checker of a finger posture only when an
IK solution needs it, and finds the release the eager build finds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.execution.attached import HandState
from handoff_core.execution.choice import RELEASE_STEP, GraspChecks, Release
from handoff_core.finger_sweep import sweep_postures
from handoff_core.motion import CheckMode
from handoff_core.transforms import invert_pose, make_pose

TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.03])  # palm 3 cm above


@pytest.fixture(scope="module")
def checks(scene_checks):
    return scene_checks("cube")


def _counting(checks: GraspChecks, monkeypatch) -> list[int]:
    builds = [0]
    with_hands = checks.hands.with_hands

    def counted(*args, **kwargs):
        builds[0] += 1
        return with_hands(*args, **kwargs)

    monkeypatch.setattr(checks.hands, "with_hands", counted)
    return builds


def _eager(checks: GraspChecks, hand: HandState, q_release: np.ndarray) -> Release | None:
    """release_height as it was: every posture's checker built before the first IK."""
    p = checks.params
    kin = checks.motion.arm("receiver").kinematics
    q0 = np.asarray(hand.q_fingers, dtype=float)
    q1 = checks.hands.grippers["receiver"].more_open(q0, q_release)
    world = checks.motion.home_world()
    checkers = [
        checks.hands.with_hands({"receiver": replace(hand, q_fingers=q)}).checker("receiver", world)
        for q in sweep_postures(q0, q1, p.sweep_samples)
    ]
    rng = np.random.default_rng(0)
    X_OG = invert_pose(hand.X_GO)
    for h in np.arange(p.release_height, p.max_release_height + 1e-9, RELEASE_STEP):
        for X_WO_final in checks.targets:
            X_WO = X_WO_final.copy()
            X_WO[2, 3] += h + p.release_clearance
            ik = kin.ik(checks._X_B("receiver", X_WO @ X_OG), restarts=4, rng=rng)
            if ik.success and all(c.is_valid(ik.q, CheckMode.EXACT) for c in checkers):
                return Release(float(h), ik.q, X_WO_final)
    return None


def test_the_release_is_the_eager_builds(checks, monkeypatch):
    gripper = checks.hands.grippers["receiver"]
    q_closed = gripper.joint_positions(np.array([0.3, 0.3]))
    hand = checks.held(q_closed, TOP)
    expected = _eager(checks, hand, gripper.q_open)
    builds = _counting(checks, monkeypatch)
    got = checks.release_height(hand, gripper.q_open)
    assert expected is not None and got is not None
    assert got.height == expected.height and np.array_equal(got.q, expected.q)
    assert 1 <= builds[0] <= checks.params.sweep_samples


def test_no_checker_is_built_when_no_height_has_an_ik_solution(checks, monkeypatch):
    gripper = checks.hands.grippers["receiver"]
    far = TOP.copy()
    far[:3, 3] = [0.0, 0.0, 2.0]  # the palm 2 m above the object: out of the arm's reach
    builds = _counting(checks, monkeypatch)
    assert checks.release_height(checks.held(gripper.q_open, far), gripper.q_open) is None
    assert builds[0] == 0
