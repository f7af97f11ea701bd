"""jaco_sim_driver node: joint states, trajectory tracking, refusals, gripper, scene reset."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from conftest import NodeProcess, call, wait_for_service
from handoff_core.arm import load_arm
from handoff_core.motion.limits import JointLimits
from handoff_core.motion.timing import time_parameterize
from handoff_core.scene import load_scene
from handoff_msgs.msg import ExecutionResult, ObjectDescription
from handoff_msgs.srv import GripperCommand, ResetScene
from handoff_ros.conversions import trajectory_to_msg

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "config" / "robots" / "jaco_kg3.urdf"
ARM_JOINTS = [f"jaco_joint_{i}" for i in range(1, 7)]
TRACKING_TOLERANCE = 0.01  # rad: the node's default tracking_tolerance
WAIT = 30.0  # s: longest wait for any answer
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


class Listener:
    """Latest joint states and all execution results of both arms."""

    def __init__(self, node) -> None:
        self.node = node
        self.states: dict[str, JointState] = {}
        self.state_count = {"hander": 0, "receiver": 0}
        self.results: list[ExecutionResult] = []
        for arm in ("hander", "receiver"):
            node.create_subscription(
                JointState, f"/{arm}/joint_states", lambda m, a=arm: self._state(a, m), 10
            )
            node.create_subscription(
                ExecutionResult, f"/{arm}/execution_result", self.results.append, RELIABLE
            )
        self.pub = node.create_publisher(JointTrajectory, "/hander/joint_trajectory", RELIABLE)

    def _state(self, arm: str, msg: JointState) -> None:
        self.states[arm] = msg
        self.state_count[arm] += 1

    def spin_until(self, condition, what: str, timeout: float = WAIT) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f"gave up waiting for {what}")
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def arm_positions(self) -> np.ndarray:
        msg = self.states["hander"]
        return np.array([msg.position[msg.name.index(n)] for n in ARM_JOINTS])

    def send(self, msg: JointTrajectory) -> ExecutionResult:
        """Publish a trajectory and wait for the next trajectory result of the hander."""
        n = len(self.results)
        self.spin_until(lambda: self.pub.get_subscription_count() > 0, "the driver's subscription")
        self.pub.publish(msg)
        self.spin_until(
            lambda: any(r.action == "trajectory" for r in self.results[n:]), "an execution result"
        )
        return next(r for r in self.results[n:] if r.action == "trajectory")


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    node = NodeProcess(
        "jaco_sim_driver",
        "jaco_sim_driver",
        ["--ros-args", "-p", "joint_state_rate:=60.0"],
        tmp_path_factory.mktemp("jaco_sim_driver"),
    )
    yield node
    code = node.stop()
    assert code == 0, node.log()


@pytest.fixture(scope="module")
def io(driver, ros_node):
    listener = Listener(ros_node)
    for arm in ("hander", "receiver"):
        client = ros_node.create_client(GripperCommand, f"/{arm}/gripper_command")
        wait_for_service(ros_node, client, WAIT, driver)
    listener.spin_until(lambda: len(listener.states) == 2, "joint states of both arms")
    return listener


@pytest.fixture(scope="module")
def limits():
    arm = load_arm(URDF, "kg3_palm")
    return JointLimits(ARM_JOINTS, arm.lower, arm.upper, arm.velocity_limit, np.full(6, 3.49))


def test_both_arms_publish_joint_states_of_all_their_joints(io):
    n0 = dict(io.state_count)
    io.spin_until(lambda: all(io.state_count[a] >= n0[a] + 5 for a in n0), "more joint states")
    home = load_scene().arm("hander").home
    for arm in ("hander", "receiver"):
        msg = io.states[arm]
        assert msg.name[:6] == ARM_JOINTS and len(msg.name) == 12
        assert msg.name[6] == "kg3_thumb_proximal_joint"
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 12
        assert np.allclose(msg.position[:6], home, atol=0.01)


def test_joint_states_at_rest_are_restamped_at_their_rate(io, ros_node):
    """At rest the driver republishes its kept snapshot: the same values, a fresh stamp."""
    stamps: list[float] = []
    positions: list[list[float]] = []

    def record(msg: JointState) -> None:
        stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        positions.append(list(msg.position))

    sub = ros_node.create_subscription(JointState, "/receiver/joint_states", record, 100)
    try:
        start = time.monotonic()
        io.spin_until(lambda: len(stamps) >= 60, "a second of receiver joint states")
        elapsed = time.monotonic() - start
    finally:
        ros_node.destroy_subscription(sub)
    assert all(b > a for a, b in itertools.pairwise(stamps)), "stamps must increase"
    assert abs(stamps[-1] - time.time()) < 1.0  # the system time: no override here
    assert np.allclose(positions, positions[0], atol=1e-4)  # the receiver stands still
    # 60 messages at 60 Hz; generous for a loaded machine, yet not a burst or a stall
    assert 0.3 < elapsed < 10.0
    assert 1.0 / 120 < (stamps[-1] - stamps[0]) / (len(stamps) - 1) < 1.0 / 20


def path_trajectory(names, waypoints, limits: JointLimits):
    """TOPP-RA rest to rest through the waypoints (the motion stack's timing)."""
    return time_parameterize(waypoints, names, limits.velocity, limits.acceleration)


def test_driver_tracks_a_planned_trajectory_within_tolerance(io, limits):
    scene = load_scene()
    arm = load_arm(URDF, "kg3_palm")
    q0 = io.arm_positions()
    X_BG = arm.fk(q0)
    X_BG[:3, 3] += np.array([0.25, 0.1, -0.15])  # a palm pose 30 cm away, same orientation
    ik = arm.ik(X_BG, q_seed=q0, restarts=10, rng=np.random.default_rng(1))
    assert ik.success, ik.reason
    traj = path_trajectory(ARM_JOINTS, np.array([q0, ik.q]), limits)
    result = io.send(trajectory_to_msg(traj))
    assert result.success, result.message
    assert result.arm == "hander" and result.final_tracking_error < TRACKING_TOLERANCE
    io.spin_until(lambda: io.state_count["hander"] > 0, "joint states")
    assert np.max(np.abs(io.arm_positions() - ik.q)) < TRACKING_TOLERANCE
    X_WG = scene.arm("hander").X_WB @ arm.fk(io.arm_positions())
    assert np.linalg.norm(X_WG[:3, 3] - (scene.arm("hander").X_WB @ X_BG)[:3, 3]) < 0.01
    back = io.send(trajectory_to_msg(path_trajectory(ARM_JOINTS, np.array([ik.q, q0]), limits)))
    assert back.success, back.message


def _point(t: float, q, v=None) -> JointTrajectoryPoint:
    sec = int(t)
    return JointTrajectoryPoint(
        positions=[float(x) for x in q],
        velocities=[] if v is None else [float(x) for x in v],
        time_from_start=Duration(sec=sec, nanosec=round((t - sec) * 1e9)),
    )


HOME = np.array([0.0, 3.40, 1.40, 0.0, 2.0, 0.0])


@pytest.mark.parametrize(
    ("names", "points", "reason"),
    [
        (["jaco_joint_1", "elbow"], [_point(1.0, [0.0, 0.0])], "unknown joint names ['elbow']"),
        (ARM_JOINTS, [_point(1.0, HOME), _point(1.0, HOME + 0.01)], "strictly increasing"),
        (ARM_JOINTS, [_point(2.0, HOME), _point(1.0, HOME + 0.01)], "does not come after"),
        (ARM_JOINTS, [_point(5.0, HOME + np.array([0, 2.5, 0, 0, 0, 0]))], "outside its limits"),
        (ARM_JOINTS, [_point(5.0, HOME, [0, 0, 0, 0, 0, 1.5])], "velocity 1.5 rad/s exceeds"),
        (ARM_JOINTS, [_point(0.2, HOME + np.array([0.5, 0, 0, 0, 0, 0]))], "beyond its limit"),
        (ARM_JOINTS, [_point(1.0, HOME[:3])], "3 positions for 6 joint names"),
    ],
)
def test_bad_trajectories_are_refused_and_nothing_moves(io, driver, names, points, reason):
    q_before = io.arm_positions()
    result = io.send(JointTrajectory(joint_names=names, points=points))
    assert not result.success
    assert "refused: " in result.message and reason in result.message
    n = io.state_count["hander"]
    io.spin_until(lambda: io.state_count["hander"] >= n + 10, "joint states after the refusal")
    assert np.max(np.abs(io.arm_positions() - q_before)) < 1e-3  # nothing was executed
    assert driver.alive()


def test_gripper_closes_until_stall_and_opens(io, ros_node):
    client = ros_node.create_client(GripperCommand, "/hander/gripper_command")
    wrong = call(ros_node, client, GripperCommand.Request(arm="receiver", command=1), WAIT)
    assert not wrong.success and "receiver" in wrong.message
    closed = call(ros_node, client, GripperCommand.Request(arm="hander", command=1), WAIT)
    assert closed.success, closed.message
    assert len(closed.joint_names) == 6 and closed.contact_count == 0  # nothing in the hand
    assert np.all(np.array(closed.joint_positions) > 1.4)  # closed in free air: to the limits
    opened = call(ros_node, client, GripperCommand.Request(command=0), WAIT)
    assert opened.success and np.allclose(opened.joint_positions, 0.0, atol=0.05)
    bad = call(ros_node, client, GripperCommand.Request(command=7), WAIT)
    assert not bad.success and "neither OPEN" in bad.message


def test_reset_scene_places_the_object_and_refuses_unknown_ones(io, ros_node, driver):
    client = ros_node.create_client(ResetScene, "/reset_scene")
    wait_for_service(ros_node, client, WAIT, driver)
    request = ResetScene.Request()
    request.object.source = ObjectDescription.SOURCE_KNOWN_ID
    request.object.id = "small_cylinder"
    request.object.pose.header.frame_id = "world"
    request.object.pose.pose.position.x = 0.45
    request.object.pose.pose.position.z = 0.70 + 0.0325 + 0.002  # on the table top
    request.object.pose.pose.orientation.w = 1.0
    done = call(ros_node, client, request, WAIT)
    assert done.success and "small_cylinder" in done.message and "0.45" in done.message
    request.object.id = "teapot"
    refused = call(ros_node, client, request, WAIT)
    assert not refused.success and "unknown object id 'teapot'" in refused.message
    assert driver.alive()
    n = io.state_count["hander"]
    io.spin_until(lambda: io.state_count["hander"] >= n + 5, "joint states after the reset")
