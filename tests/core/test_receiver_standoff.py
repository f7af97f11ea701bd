"""ExecutionParams.receiver_standoff: the receiver's palm closes short of its planned grasp
along its approach axis (`ReceiverPhase._palm_target`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.execution import ExecutionParams
from handoff_core.execution.receiver_phase import ReceiverPhase
from handoff_core.transforms import make_pose


def _pair(X_OG: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(receiver=SimpleNamespace(X_OG=X_OG))


def _target(standoff: float, X_OG: np.ndarray) -> np.ndarray:
    phase = SimpleNamespace(params=ExecutionParams(receiver_standoff=standoff))
    return ReceiverPhase._palm_target(phase, _pair(X_OG))


def test_the_palm_stops_short_along_its_approach_axis():
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # z_G = (0, -s, c)
    X_OG = make_pose(R, np.array([0.01, 0.02, -0.08]))
    target = _target(0.005, X_OG)
    np.testing.assert_allclose(target[:3, :3], R)
    np.testing.assert_allclose(target[:3, 3], X_OG[:3, 3] - 0.005 * R[:, 2])
    assert np.linalg.norm(target[:3, 3] - X_OG[:3, 3]) == pytest.approx(0.005)
    np.testing.assert_array_equal(X_OG[:3, 3], [0.01, 0.02, -0.08])  # the grasp unchanged


def test_no_standoff_by_default_is_the_planned_grasp():
    X_OG = make_pose(np.eye(3), np.array([0.0, 0.0, 0.07]))
    assert ExecutionParams().receiver_standoff == 0.0
    np.testing.assert_array_equal(_target(ExecutionParams().receiver_standoff, X_OG), X_OG)


@pytest.mark.parametrize("value", [-0.001, float("nan")])
def test_a_bad_standoff_is_refused(value):
    with pytest.raises(PlanningError, match="receiver_standoff"):
        ExecutionParams(receiver_standoff=value).validate()
