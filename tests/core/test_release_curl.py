"""`GraspChecks.curl_conflict`: the receiver's under-actuated fingers close on once the hander
lets go (the object sinks into their grip), and a receiver grasp whose fingers would then
touch the hander's opened hand is refused before the receiver moves.

The pair below is the evaluation's sphere trial (seed 1, rank 2, thesis method) as the
executive found it: its closing and the hander's opening sweeps are clear, and without
the curl check it was executed, and the receiver's fingers closed on and touched the
hander's thumb during the release (HANDER_RETREAT_COLLISION)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handoff_core.execution import ExecutionParams
from handoff_core.execution.attached import HandState
from handoff_core.gripper import load_gripper
from handoff_core.paths import config_path

POSITIONS = {
    "hander": np.array([-2.660129, 3.547244, 2.106600, -1.492795, 2.304555, -2.193925]),
    "receiver": np.array([0.176744, 2.207492, 4.515268, -0.003830, 2.252566, -0.314707]),
}
# the receiver's pre-shape and planned closed posture; the hander's fingers holding the
# ball, and opened to its pre-shape
Q_PRE = np.array([0.717672, 0.358836, 0.717672, 0.358836, 0.431996, 0.215998])
Q_CLOSED = np.array([0.755152, 0.377576, 0.733883, 0.366941, 0.431996, 0.405236])
Q_HANDER = np.array([0.210297, 0.967202, 0.885615, 0.463228, 0.714185, 0.643050])
Q_OPENED = np.array([0.210297, 0.337759, 0.675517, 0.337759, 0.540321, 0.270160])


@pytest.fixture(scope="module")
def checks(scene_checks):
    return scene_checks("sphere")


def test_curled_closes_the_distal_joints_only():
    kg3 = load_gripper(config_path("grippers/kg3.yaml"))
    q = np.array([0.7, 0.4, 0.7, 1.8, 0.4, 0.2])
    np.testing.assert_allclose(kg3.curled(q, 0.5), [0.7, 0.9, 0.7, 2.0, 0.4, 0.7])  # limit 2
    np.testing.assert_array_equal(kg3.curled(q, 0.0), q)
    panda = load_gripper(config_path("grippers/panda_hand.yaml"))  # one-joint jaws
    q_jaw = np.array([0.02, 0.02])
    np.testing.assert_array_equal(panda.curled(q_jaw, 0.5), q_jaw)


def test_the_sweeps_clear_but_the_curl_touches(checks):
    hander = HandState(Q_HANDER)
    closed = HandState(Q_CLOSED)
    assert checks.sweep_conflict("receiver", Q_PRE, Q_CLOSED, {"hander": hander}, POSITIONS) == ""
    assert (
        checks.sweep_conflict("hander", Q_HANDER, Q_OPENED, {"receiver": closed}, POSITIONS) == ""
    )
    # the closed receiver is clear of the opened hander; closing on it is not
    opened = {"hander": HandState(Q_OPENED)}
    assert checks.sweep_conflict("receiver", Q_CLOSED, Q_CLOSED, opened, POSITIONS) == ""
    assert "vs hander/kg3_thumb" in checks.curl_conflict(Q_CLOSED, Q_OPENED, POSITIONS)
    saved = checks.params
    try:
        checks.params = replace(saved, release_curl=0.0)  # off
        assert checks.curl_conflict(Q_CLOSED, Q_OPENED, POSITIONS) == ""
    finally:
        checks.params = saved


def test_release_curl_must_not_be_negative():
    with pytest.raises(Exception, match="release_curl"):
        ExecutionParams(release_curl=-0.1).validate()
