"""DriverWorldPort over a running jaco_sim_driver: a real pick (trajectories planned here by
MotionPlanner, executed by the driver's services), the object's pose topic, cancels, and
bad requests answered with success=false and a reason while the node serves on.

The test node spins on a MultiThreadedExecutor in a background thread, as the
executive's node does; the port is called from the test thread. Counts and simulated
quantities only, never wall-time assertions.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import MultiThreadedExecutor
from trajectory_msgs.msg import JointTrajectory

from conftest import NodeProcess
from handoff_core.errors import HandoffError
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.timing import time_parameterize
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose
from handoff_executive.driver_port import DriverWorldPort
from handoff_msgs.msg import ContactEvent, ObjectDescription
from handoff_msgs.srv import ExecuteTrajectory, GripperCommand, SimMonitor
from handoff_ros import graph
from handoff_ros.conversions import trajectory_to_msg

WAIT = 60.0  # s: longest wait for the driver to come up
TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])
"""A top grasp of the cube: palm 25 mm above its top face, pointing down (X_OG)."""
LIFT = 0.10
"""Height of the lift [m]."""


class Topics:
    """Every /handoff/object_pose and /handoff/contact_events message (callback threads)."""

    def __init__(self, node) -> None:
        self.poses: list[PoseStamped] = []
        self.contacts: list[ContactEvent] = []
        node.create_subscription(PoseStamped, graph.OBJECT_POSE, self.poses.append, 100)
        node.create_subscription(
            ContactEvent, graph.CONTACT_EVENTS, self.contacts.append, graph.COMMAND_QOS
        )


@pytest.fixture(scope="module")
def world(tmp_path_factory, ros_node):
    driver = NodeProcess(
        "jaco_sim_driver",
        "jaco_sim_driver",
        ["--ros-args", "-p", "real_time:=false", "-p", "object_pose_rate:=50.0"],
        tmp_path_factory.mktemp("driver_port"),
    )
    ghost = rclpy.create_node(f"ghost_{id(driver)}", namespace="/nowhere")
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(ros_node)
    executor.add_node(ghost)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    topics = Topics(ros_node)
    port = DriverWorldPort(ros_node, timeout=WAIT)
    spinner.start()
    deadline = time.monotonic() + WAIT
    while True:  # up when the monitor answers
        try:
            port.refresh()
            port.time  # noqa: B018 - a read: one SimMonitor round trip
            break
        except HandoffError:
            if not driver.alive() or time.monotonic() > deadline:
                pytest.fail(f"the driver did not come up:\n{driver.log()[-3000:]}")
    yield {"port": port, "driver": driver, "topics": topics, "node": ros_node, "ghost": ghost}
    executor.shutdown(timeout_sec=5.0)
    ghost.destroy_node()
    code = driver.stop()
    assert code == 0, driver.log()[-3000:]


@pytest.fixture(scope="module")
def planner():
    return MotionPlanner.from_scene(load_scene())


def _cube() -> ObjectDescription:
    """The cube at rest on the table (an all-zero orientation)."""
    msg = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="cube")
    msg.pose.pose.orientation.w = 0.0
    return msg


def ask(client, request, timeout: float = 30.0):
    """One service call answered on the background executor."""
    assert client.wait_for_service(timeout_sec=timeout), client.srv_name
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), f"{client.srv_name}: no answer"
    return future.result()


def test_object_pose_is_published_at_its_rate(world):
    topics = world["topics"]
    n = len(topics.poses)
    deadline = time.monotonic() + 30.0
    while len(topics.poses) < n + 80 and time.monotonic() < deadline:
        time.sleep(0.05)
    stamps = np.array(
        [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in topics.poses[n:]]
    )
    assert stamps.size >= 80, f"{stamps.size} messages in 30 s"
    # messages stamped within one second (the publisher's clock, not this test's speed)
    in_one_second = int(np.sum((stamps >= stamps[0]) & (stamps < stamps[0] + 1.0)))
    assert in_one_second >= 30


def test_a_pick_through_the_port_lifts_the_cube(world, planner):
    port, topics = world["port"], world["topics"]
    scene = planner.scene
    assert "cube" in port.reset(_cube())
    port.begin_phase("setup")
    port.hold(None)
    port.set_airborne(False)
    t0 = port.time
    port.wait(0.5)
    assert port.time >= t0 + 0.5 - 1e-9  # a wait answers after the simulated time passed
    X_WO = port.object_pose()
    z_rest = X_WO[2, 3]
    assert port.object_on_table() and port.object_mass == pytest.approx(500 * 0.073**3, rel=0.01)
    X_BW = invert_pose(scene.arm("hander").X_WB)
    state = planner.home_world(load_object("cube").mesh, X_WO)
    state.arm_positions["hander"] = port.arm_positions("hander")
    grasp = planner.plan_to_pose("hander", X_BW @ X_WO @ TOP, state, approach_distance=0.1)
    assert grasp.success, grasp.message
    moved = port.move("hander", grasp.trajectory)
    assert moved.completed and moved.success and not moved.stopped, moved.message
    np.testing.assert_allclose(port.arm_positions("hander"), grasp.q_goal, atol=0.01)
    closed = port.fingers("hander")
    assert not closed.timed_out and len(closed.contacts) >= 3, closed
    assert port.object_contacts("hander") == closed.contacts
    assert port.finger_force("hander") == pytest.approx(40.0 / 3)  # rated / 3 fingers
    port.begin_phase("lift")
    port.hold("hander")
    held = planner.home_world()
    held.arm_positions["hander"] = port.arm_positions("hander")
    held.finger_positions["hander"] = port.finger_positions("hander")
    X_BU = X_BW @ port.palm_pose("hander")
    X_BU[:3, 3] += LIFT * (X_BW[:3, :3] @ np.array([0.0, 0.0, 1.0]))
    lift = planner.plan_cartesian("hander", X_BU, held, speed=0.05, segment="lift")
    assert lift.success, lift.message
    n_before = len(topics.poses)
    lifted = port.move("hander", lift.trajectory)
    assert lifted.completed and lifted.success, lifted.message
    port.wait(0.3)
    # the object's height rose, read from the port ...
    rise = port.object_pose()[2, 3] - z_rest
    assert 0.6 * LIFT < rise < LIFT + 0.01
    assert not port.object_on_table() and port.object_contacts("hander")
    stats = port.stats()
    assert stats.holder == "hander" and stats.steps > 0 and not stats.robots_touched
    assert 0.0 < stats.max_object_displacement < 0.05  # measured in the hand: it stayed there
    # ... and from the topic: on the table before, above it after
    heights = np.array([m.pose.position.z for m in topics.poses])
    assert all(m.header.frame_id == "world" for m in topics.poses)
    assert abs(heights[:n_before].min() - z_rest) < 0.005
    assert heights[n_before:].max() - z_rest > 0.6 * LIFT
    assert world["topics"].contacts == []  # the robots never touched


def test_cancel_stops_a_running_move_where_it_is(world, planner):
    port = world["port"]
    watcher = DriverWorldPort(world["node"], timeout=WAIT)
    home = planner.arm("receiver").home
    goal = home + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    lim = planner.arm("receiver").limits
    slow = time_parameterize(
        np.array([home, goal]), lim.names, lim.velocity, lim.acceleration, min_duration=60.0
    )
    outcome = {}
    mover = threading.Thread(target=lambda: outcome.update(o=port.move("receiver", slow)))
    mover.start()
    deadline = time.monotonic() + WAIT
    while True:
        watcher.refresh()
        if np.max(np.abs(watcher.arm_positions("receiver") - home)) > 0.01:
            break
        assert time.monotonic() < deadline, "the slow move never started"
        time.sleep(0.05)
    port.cancel()
    mover.join(WAIT)
    stopped = outcome["o"]
    assert stopped.stopped and not stopped.completed and not stopped.success, stopped
    assert "empty trajectory" in stopped.message
    watcher.refresh()
    q_stop = watcher.arm_positions("receiver")
    assert 0.01 < q_stop[0] - home[0] < 0.25  # stopped on the way, not at the goal
    back = time_parameterize(np.array([q_stop, home]), lim.names, lim.velocity, lim.acceleration)
    assert port.move("receiver", back).success


def test_bad_requests_are_refused_with_a_reason_and_the_node_serves_on(world):
    port, node, driver = world["port"], world["node"], world["driver"]
    gripper = node.create_client(GripperCommand, graph.gripper_command("hander"))
    monitor = node.create_client(SimMonitor, graph.SIM_MONITOR)
    execute = node.create_client(ExecuteTrajectory, graph.execute_trajectory("hander"))
    shape = GripperCommand.Request.SHAPE
    release = GripperCommand.Request.RELEASE
    bad_gripper = [
        (GripperCommand.Request(command=shape, joint_positions=[0.1] * 5), "5 values for the 6"),
        (GripperCommand.Request(command=shape), "0 values"),
        (GripperCommand.Request(command=shape, joint_positions=[math.nan] * 6), "NaN"),
        (GripperCommand.Request(command=shape, joint_positions=[3.0] * 6), "finger limits"),
        (GripperCommand.Request(command=shape, joint_positions=[-1.0] * 6), "finger limits"),
        (
            GripperCommand.Request(command=release, joint_positions=[0.0] * 6, free_time=math.inf),
            "free_time",
        ),
        (GripperCommand.Request(arm="elbow", command=shape), "'elbow'"),
        (GripperCommand.Request(command=9), "neither OPEN"),
    ]
    for request, reason in bad_gripper:
        response = ask(gripper, request)
        assert not response.success and reason in response.message, response.message
    for request, reason in [
        (SimMonitor.Request(set_holder=True, holder="elbow"), "holder 'elbow'"),
        (SimMonitor.Request(wait=math.nan), "wait must be"),
        (SimMonitor.Request(wait=-1.0), "wait must be"),
    ]:
        response = ask(monitor, request)
        assert not response.success and reason in response.message, response.message
    empty = ask(execute, ExecuteTrajectory.Request())
    assert empty.refused and not empty.success and "no points" in empty.message
    away = trajectory_to_msg(
        time_parameterize(
            np.array([np.zeros(6), np.full(6, 0.1)]),
            [f"jaco_joint_{i}" for i in range(1, 7)],
            np.full(6, 0.5),
            np.full(6, 1.0),
        )
    )
    refused = ask(execute, ExecuteTrajectory.Request(trajectory=away))
    assert refused.refused and not refused.completed and "refused" in refused.message
    with pytest.raises(HandoffError, match="no arm 'elbow'"):
        port.fingers("elbow")
    good = ask(
        gripper,
        GripperCommand.Request(command=shape, joint_positions=port.finger_positions("hander")),
    )
    assert good.success and len(good.joint_positions) == 6 and good.timed_out is False
    assert driver.alive()
    port.refresh()
    assert port.time > 0.0  # still answering
    ghost = DriverWorldPort(world["ghost"], timeout=0.5)
    with pytest.raises(HandoffError, match=r"/nowhere/handoff/sim_monitor.*not available"):
        ghost.object_pose()
    # an empty trajectory with nothing running is harmless
    cancel = node.create_publisher(JointTrajectory, graph.joint_trajectory("hander"), 10)
    cancel.publish(JointTrajectory())
    port.refresh()
    assert driver.alive() and port.time > 0.0
