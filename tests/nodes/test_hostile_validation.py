"""The boundary validations the hostile-input fuzzing asked for, checked without DDS (each
test runs in milliseconds): the driver's longest trajectory, warm-start grasps of the
receiver, parameters with choices or a NaN-allowed range, and start-only parameters."""

from __future__ import annotations

import math

import pytest
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from handoff_core.errors import HandoffError
from handoff_msgs.msg import GraspCandidate
from handoff_ros.parameters import ParameterSpec, refused_value, start_only
from handoff_ros.receiver_conversions import warm_start_grasps
from handoff_ros.sim_conversions import MAX_TRAJECTORY_DURATION, driver_trajectory


def trajectory(seconds: float) -> JointTrajectory:
    points = [
        JointTrajectoryPoint(positions=[0.0, 0.0], time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=[0.0, 0.1], time_from_start=Duration(sec=int(seconds))),
    ]
    return JointTrajectory(joint_names=["a", "b"], points=points)


def test_the_driver_refuses_a_trajectory_longer_than_its_limit():
    assert driver_trajectory(trajectory(MAX_TRAJECTORY_DURATION)).duration == 600.0
    with pytest.raises(HandoffError, match="lasts 601 s; the driver executes at most 600 s"):
        driver_trajectory(trajectory(MAX_TRAJECTORY_DURATION + 1))


def grasp(amplitudes: list[float]) -> GraspCandidate:
    msg = GraspCandidate(gripper="kg3", eigengrasp_amplitudes=amplitudes)
    msg.pose.orientation.w = 1.0
    return msg


def test_warm_start_grasps_need_the_grippers_number_of_finite_amplitudes():
    assert len(warm_start_grasps([grasp([0.1, 0.2]), grasp([0.0, 0.0])], 2)) == 2
    assert len(warm_start_grasps([grasp([0.1, 0.2, 0.3])] * 2)) == 2  # None: as the first
    with pytest.raises(HandoffError, match=r"warm_start\[1\].* 3 values; .* 2 eigengrasps"):
        warm_start_grasps([grasp([0.1, 0.2]), grasp([0.1, 0.2, 0.3])])  # ragged
    with pytest.raises(HandoffError, match=r"warm_start\[0\].* 0 values"):
        warm_start_grasps([grasp([])], 2)
    with pytest.raises(HandoffError, match=r"warm_start\[0\].*NaN or infinite"):
        warm_start_grasps([grasp([math.nan, 0.0])], 2)


def test_choices_and_nan_allowed_ranges_refuse_with_a_reason():
    planner = ParameterSpec("planner", "RRT", "", choices=("RRT", "PRM"))
    assert refused_value(planner, "PRM") == ""
    assert refused_value(planner, "ten") == "planner must be one of ['RRT', 'PRM'], got 'ten'"
    angle = ParameterSpec("target_angle", math.nan, "", 0.0, math.pi, nan_allowed=True)
    assert refused_value(angle, math.nan) == refused_value(angle, 1.0) == ""
    for bad in (-1e308, math.inf, 4.0):
        assert refused_value(angle, bad).startswith("target_angle must be NaN or in [0, 3.14159]")


def test_start_only_parameters_are_read_only_but_the_live_ones():
    specs = [ParameterSpec("scene", "a", ""), ParameterSpec("mesh_roots", ["x"], "")]
    out = {s.name: s.read_only for s in start_only(specs, live=["mesh_roots"])}
    assert out == {"scene": True, "mesh_roots": False}
