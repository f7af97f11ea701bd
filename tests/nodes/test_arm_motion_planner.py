"""arm_motion_planner over real DDS: the service (palm pose, joints, Cartesian moves), ranked
grasps and their published attempts with codes, joint states, bad input."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from conftest import call, wait_for_service
from handoff_core.arm import load_arm
from handoff_core.errors import TrajectoryError
from handoff_core.motion.limits import JointLimits
from handoff_core.motion.trajectory import Trajectory
from handoff_core.objects import load_object
from handoff_core.robot_description import load_arm_description
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose, matrix_to_quat
from handoff_msgs.msg import (
    GraspAttempts,
    GraspCandidate,
    ObjectDescription,
    RankedGrasp,
    RankedGrasps,
    RejectionCode,
)
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros.conversions import trajectory_from_msg, trajectory_to_msg

WAIT = 30.0  # s: a condition not met by then fails the test
TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # palm 25 mm above
BELOW = make_pose(np.eye(3), [0.0, 0.0, -0.0365 - 0.004])  # palm inside the table
RANKED_QOS = QoSProfile(
    depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def arm(scene):
    return load_arm(scene.arm("hander").urdf, "kg3_palm")


@pytest.fixture(scope="module")
def planner(tmp_path_factory, ros_node):
    from conftest import NodeProcess

    node = NodeProcess(
        "arm_motion_planner",
        "arm_motion_planner",
        ["--ros-args", "--params-file", "config/arm_motion_planner.yaml"],
        tmp_path_factory.mktemp("arm_motion_planner"),
    )
    client = ros_node.create_client(PlanArmTrajectory, "/plan_arm_trajectory")
    wait_for_service(ros_node, client, 60.0, node)
    yield node, client
    node.stop()


@pytest.fixture(scope="module")
def published(ros_node):
    """Trajectories received on /hander/joint_trajectory and /receiver/joint_trajectory."""
    got: dict[str, list[JointTrajectory]] = {"hander": [], "receiver": []}
    subs = [
        ros_node.create_subscription(
            JointTrajectory, f"/{name}/joint_trajectory", got[name].append, RELIABLE
        )
        for name in got
    ]
    yield got
    for sub in subs:
        ros_node.destroy_subscription(sub)


def spin_until(ros_node, condition, what: str) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"gave up waiting for {what}")
        rclpy.spin_once(ros_node, timeout_sec=0.05)


def spin_for(ros_node, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(ros_node, timeout_sec=0.05)


def X_BO_cube(scene) -> np.ndarray:
    cube = load_object("cube")
    return invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(cube.vertices)


def set_pose(pose, X: np.ndarray) -> None:
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in X[:3, 3])
    q = matrix_to_quat(X[:3, :3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
        float(v) for v in q
    )


def joints_request(q, arm: str = "hander", execute: bool = True) -> PlanArmTrajectory.Request:
    request = PlanArmTrajectory.Request()
    request.arm = arm
    request.goal_type = PlanArmTrajectory.Request.GOAL_JOINTS
    request.joint_positions = [float(v) for v in q]
    request.execute = execute
    return request


def pose_request(X_BG, approach: float = 0.0, execute: bool = False) -> PlanArmTrajectory.Request:
    request = PlanArmTrajectory.Request()
    request.arm = "hander"
    request.goal_type = PlanArmTrajectory.Request.GOAL_PALM_POSE
    set_pose(request.palm_pose.pose, X_BG)
    request.approach_distance = approach
    request.execute = execute
    return request


def check_limits(scene, arm, traj: Trajectory) -> None:
    desc = load_arm_description(scene.arm("hander").robot)
    limits = JointLimits(
        arm.joint_names, arm.lower, arm.upper, desc.velocity_limits, desc.acceleration_limits
    )
    limits.check(traj)  # raises naming the first violation


GOAL = np.array([0.6, 3.2, 1.9, 0.3, 2.4, -0.5])


def test_joint_goal_is_planned_and_published(planner, ros_node, published, scene, arm):
    node, client = planner
    before = len(published["hander"])
    response = call(ros_node, client, joints_request(GOAL), timeout=60.0)
    assert response.success, response.message
    traj = trajectory_from_msg(response.trajectory, arm.joint_names)
    np.testing.assert_allclose(traj.positions[0], scene.arm("hander").home, atol=1e-9)
    np.testing.assert_allclose(traj.positions[-1], GOAL, atol=1e-9)
    check_limits(scene, arm, traj)
    assert response.planning_seconds > 0.0
    spin_until(ros_node, lambda: len(published["hander"]) > before, "the published trajectory")
    sent = trajectory_from_msg(published["hander"][-1], arm.joint_names)
    np.testing.assert_allclose(sent.positions, traj.positions)
    assert not published["receiver"]
    assert node.alive()


def test_palm_pose_with_approach_reaches_the_grasp(planner, ros_node, published, scene, arm):
    _, client = planner
    X_BG = X_BO_cube(scene) @ TOP
    before = len(published["hander"])
    response = call(ros_node, client, pose_request(X_BG, approach=0.1), timeout=60.0)
    assert response.success, response.message
    traj = trajectory_from_msg(response.trajectory, arm.joint_names)
    X_end = arm.fk(traj.positions[-1])
    assert np.linalg.norm(X_end[:3, 3] - X_BG[:3, 3]) < 1e-3
    check_limits(scene, arm, traj)
    # the last 10 cm run along the palm's approach axis
    p = np.array([arm.fk(q)[:3, 3] for q in traj.positions[-40:]])
    off = p - X_BG[:3, 3]
    lateral = off - np.outer(off @ X_BG[:3, 2], X_BG[:3, 2])
    assert np.max(np.linalg.norm(lateral, axis=1)) < 2e-3
    spin_for(ros_node, 0.5)
    assert len(published["hander"]) == before  # execute=false: nothing published


def _refused(planner, ros_node, published, request, *needles: str) -> None:
    node, client = planner
    before = {k: len(v) for k, v in published.items()}
    response = call(ros_node, client, request, timeout=60.0)
    assert not response.success
    assert not response.trajectory.points
    for needle in needles:
        assert needle.lower() in response.message.lower(), response.message
    spin_for(ros_node, 0.3)
    assert {k: len(v) for k, v in published.items()} == before
    assert node.alive()
    return response


def test_unknown_arm(planner, ros_node, published):
    _refused(planner, ros_node, published, joints_request(GOAL, arm="left"), "left", "hander")


def test_nan_palm_pose(planner, ros_node, published, scene):
    request = pose_request(X_BO_cube(scene) @ TOP)
    request.palm_pose.pose.position.y = math.nan
    request.execute = True
    _refused(planner, ros_node, published, request, "nan")


def test_unreachable_palm_pose(planner, ros_node, published):
    request = pose_request(make_pose(np.eye(3), [2.5, 0.0, 0.3]), approach=0.1)
    request.execute = True
    response = _refused(planner, ros_node, published, request, "no_ik", "reach")
    assert response.rejection_code == RejectionCode.NO_IK


def test_goal_joints_of_wrong_length(planner, ros_node, published):
    _refused(planner, ros_node, published, joints_request(GOAL[:5]), "5 joint positions")


def test_goal_joints_outside_limits(planner, ros_node, published):
    q = GOAL.copy()
    q[2] = 6.5
    _refused(planner, ros_node, published, joints_request(q), "jaco_joint_3", "outside")


def test_bad_goal_type_and_frame(planner, ros_node, published, scene):
    request = joints_request(GOAL)
    request.goal_type = 7
    _refused(planner, ros_node, published, request, "goal_type", "2 (cartesian)")
    request = pose_request(X_BO_cube(scene) @ TOP)
    request.palm_pose.header.frame_id = "camera"
    _refused(planner, ros_node, published, request, "camera")


def _measured(ros_node, client, arm, q0: np.ndarray):
    """Publish q0 on /hander/joint_states until the node plans from it; the publisher."""
    state_pub = ros_node.create_publisher(JointState, "/hander/joint_states", RELIABLE)
    state = JointState(name=[*arm.joint_names, "kg3_thumb_proximal_joint"])
    state.position = [*(float(v) for v in q0), 0.0]

    def start_of_plan() -> np.ndarray:
        state.header.stamp = ros_node.get_clock().now().to_msg()
        state_pub.publish(state)
        spin_for(ros_node, 0.1)
        response = call(ros_node, client, joints_request(GOAL, execute=False), timeout=60.0)
        assert response.success, response.message
        return trajectory_from_msg(response.trajectory, arm.joint_names).positions[0]

    deadline = time.monotonic() + WAIT
    while not np.allclose(start_of_plan(), q0, atol=1e-9):
        assert time.monotonic() < deadline, "the node never used /hander/joint_states"
    return state_pub


def test_ranked_grasps_from_the_measured_state(planner, ros_node, published, scene, arm):
    """Joint states set the start; the first feasible ranked grasp is published, and every
    attempt with its rejection code on hander/grasp_attempts (transient local)."""
    node, client = planner
    q0 = np.array([0.3, 3.3, 1.6, 0.1, 2.1, 0.2])
    state_pub = _measured(ros_node, client, arm, q0)

    X_BO = X_BO_cube(scene)
    msg = RankedGrasps(hander_arm="hander", request_id="test-ranked")
    msg.object.source = ObjectDescription.SOURCE_KNOWN_ID
    msg.object.id = "cube"
    set_pose(msg.object.pose.pose, X_BO)
    for rank, X_OG in enumerate([BELOW, TOP], start=1):
        grasp = GraspCandidate(gripper="kg3")
        set_pose(grasp.pose, X_OG)
        msg.grasps.append(RankedGrasp(rank=rank, hander=grasp))
    before = len(published["hander"])
    ranked_pub = ros_node.create_publisher(RankedGrasps, "/handoff/ranked_grasps", RANKED_QOS)
    ranked_pub.publish(msg)
    spin_until(ros_node, lambda: len(published["hander"]) > before, "a ranked-grasp trajectory")
    traj = trajectory_from_msg(published["hander"][-1], arm.joint_names)
    np.testing.assert_allclose(traj.positions[0], q0, atol=1e-9)
    X_end = arm.fk(traj.positions[-1])
    assert np.linalg.norm(X_end[:3, 3] - (X_BO @ TOP)[:3, 3]) < 1e-3  # rank 2, not rank 1
    check_limits(scene, arm, traj)
    log = node.log()
    assert "rank 1:" in log and "rank 2:" in log, log
    # a late subscriber still gets the attempts (reliable, transient local, depth 1)
    attempts: list[GraspAttempts] = []
    sub = ros_node.create_subscription(
        GraspAttempts, "/hander/grasp_attempts", attempts.append, RANKED_QOS
    )
    spin_until(ros_node, lambda: attempts, "the grasp attempts")
    (report,) = attempts
    assert report.request_id == "test-ranked" and report.arm == "hander"
    assert report.chosen == 1 and [a.rank for a in report.attempts] == [1, 2]
    below, top = report.attempts
    assert not below.success and below.rejection_reason
    assert below.rejection_code in (
        RejectionCode.NO_IK,
        RejectionCode.GOAL_COLLISION,
        RejectionCode.APPROACH_COLLISION,
    )
    assert top.success and top.rejection_code == RejectionCode.NONE and not top.rejection_reason
    assert top.planning_seconds > 0.0
    p = top.palm_pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], (X_BO @ TOP)[:3, 3], atol=1e-9)
    ros_node.destroy_subscription(sub)
    ros_node.destroy_publisher(ranked_pub)
    ros_node.destroy_publisher(state_pub)
    assert node.alive()


def cartesian_request(X_BG, speed: float = 0.0, holding: bool = True) -> PlanArmTrajectory.Request:
    request = pose_request(X_BG)
    request.goal_type = PlanArmTrajectory.Request.GOAL_CARTESIAN
    request.max_palm_speed = speed
    request.holding_object = holding
    return request


def test_cartesian_lift_from_the_measured_state(planner, ros_node, published, scene, arm):
    """GOAL_CARTESIAN: a straight palm line up from where the arm is, at the speed cap,
    executed; a line out of reach is refused with CARTESIAN_IK."""
    node, client = planner
    X_BG = X_BO_cube(scene) @ TOP  # the palm on the cube, as after a grasp
    ik = arm.ik(X_BG, q_seed=scene.arm("hander").home, restarts=20, rng=np.random.default_rng(0))
    assert ik.success, ik.reason
    state_pub = _measured(ros_node, client, arm, ik.q)
    up_B = invert_pose(scene.arm("hander").X_WB)[:3, :3] @ np.array([0.0, 0.0, 1.0])
    X_BU = arm.fk(ik.q)
    X_BU[:3, 3] += 0.08 * up_B
    before = len(published["hander"])
    request = cartesian_request(X_BU, speed=0.04)
    request.execute = True
    response = call(ros_node, client, request, timeout=60.0)
    assert response.success and response.rejection_code == RejectionCode.NONE, response.message
    traj = trajectory_from_msg(response.trajectory, arm.joint_names)
    np.testing.assert_allclose(traj.positions[0], ik.q, atol=1e-9)
    assert traj.duration >= 0.08 / 0.04 - 1e-6
    p = np.array([arm.fk(q)[:3, 3] for q in traj.positions])
    off = p - p[0]
    assert np.max(np.linalg.norm(off - np.outer(off @ up_B, up_B), axis=1)) < 2e-3
    np.testing.assert_allclose(p[-1], X_BU[:3, 3], atol=1e-3)
    check_limits(scene, arm, traj)
    spin_until(ros_node, lambda: len(published["hander"]) > before, "the published lift")
    far = arm.fk(ik.q)
    far[:3, 3] += np.array([1.5, 0.0, 0.0])
    refused = _refused(planner, ros_node, published, cartesian_request(far), "cartesian_ik")
    assert refused.rejection_code == RejectionCode.CARTESIAN_IK
    ros_node.destroy_publisher(state_pub)
    assert node.alive()


def test_trajectory_message_round_trip(arm):
    """The one pair of converters (handoff_ros.conversions): with and without derivatives."""
    times = np.array([0.0, 0.5, 1.25])
    q = np.arange(18, dtype=float).reshape(3, 6) / 10
    traj = Trajectory(list(arm.joint_names), times, q, q * 2, q * 3)
    msg = trajectory_to_msg(traj)
    assert msg.points[2].time_from_start.sec == 1
    assert msg.points[2].time_from_start.nanosec == 250_000_000
    back = trajectory_from_msg(msg, list(reversed(arm.joint_names)))
    np.testing.assert_allclose(back.positions, q[:, ::-1])
    np.testing.assert_allclose(back.velocities, 2 * q[:, ::-1])
    np.testing.assert_allclose(back.accelerations, 3 * q[:, ::-1])
    np.testing.assert_allclose(back.times, times)
    bare = trajectory_from_msg(trajectory_to_msg(Trajectory(list(arm.joint_names), times, q)))
    assert bare.velocities is None and bare.accelerations is None
    np.testing.assert_allclose(bare.positions, q)
    msg.points[1].velocities = []
    with pytest.raises(TrajectoryError, match="velocities must be given on every point"):
        trajectory_from_msg(msg)
    with pytest.raises(TrajectoryError, match="lacks joints"):
        trajectory_from_msg(trajectory_to_msg(traj), ["elbow"])
