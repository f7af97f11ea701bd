"""The executive's motion port over real DDS: `RosMotionPort` against arm_motion_planner
plans what `LocalMotion` plans in process, for the requests the executive makes (a carry
with the cube attached, a lift leaving the table out, a joint goal blind to the other
arm), the held object counts as an obstacle, and bad requests are refused while the node
keeps serving; an absent or silent service is a failed result, not a hang.

Both planners are built from config/arm_motion_planner.yaml with one goal candidate, so
the final configuration does not depend on which goal OMPL reaches first (OMPL's own
random state differs between the two processes; IK is seeded per request).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor

from conftest import REPO, NodeProcess, wait_for_service
from handoff_core.execution.attached import HandModels, HandState
from handoff_core.execution.ports import LocalMotion, MotionRequest
from handoff_core.motion import CheckMode, MotionPlanner
from handoff_core.motion.types import WorldState
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose
from handoff_msgs.msg import ArmSnapshot, ObjectDescription
from handoff_msgs.msg import HandState as HandStateMsg
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros.calls import CallCancelledError

TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # palm 25 mm above
CUBE_MSG = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="cube")
OVERRIDES = {"max_goal_candidates": 1}
ANSWER = 60.0  # s: the port's timeout for real plans


def node_parameters() -> dict:
    """The node's parameter values: its defaults, the config file, the overrides."""
    from arm_motion_planner.node import PARAMETERS

    p = {spec.name: spec.default for spec in PARAMETERS}
    config = yaml.safe_load((REPO / "config" / "arm_motion_planner.yaml").read_text())
    p.update(config["/**"]["ros__parameters"])
    p.update(OVERRIDES)
    return p


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def cube():
    return load_object("cube")


@pytest.fixture(scope="module")
def local(scene):
    from arm_motion_planner.node import motion_params

    planner = MotionPlanner.from_scene(scene, motion_params(node_parameters()))
    return LocalMotion(HandModels(planner))


@pytest.fixture(scope="module")
def client_node(ros_node):
    """A node of the test process spinning on a MultiThreadedExecutor in its own thread,
    as the executive's node does."""
    node = rclpy.create_node(f"motion_port_test_{id(ros_node)}")
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    yield node
    executor.shutdown()
    spinner.join(timeout=10.0)
    node.destroy_node()


@pytest.fixture(scope="module")
def planner(tmp_path_factory, client_node):
    args = ["--ros-args", "--params-file", "config/arm_motion_planner.yaml"]
    for name, value in OVERRIDES.items():
        args += ["-p", f"{name}:={value}"]
    process = NodeProcess(
        "arm_motion_planner", "arm_motion_planner", args, tmp_path_factory.mktemp("motion_port")
    )
    yield process
    process.stop()


@pytest.fixture(scope="module")
def port(planner, client_node, scene):
    from handoff_executive.motion_port import RosMotionPort

    port = RosMotionPort(client_node, CUBE_MSG, ANSWER, scene=scene)
    wait_for_service(client_node, port.client, 60.0, planner)
    # the server may not yet have matched this client's response reader, and an answer
    # sent before it has is lost (README, "Concurrency"): let discovery settle
    time.sleep(2.0)
    yield port
    port.close()


def home(local) -> dict[str, np.ndarray]:
    return {n: a.home.copy() for n, a in local.hands.planner.arms.items()}


def X_B(scene, arm: str, X_W: np.ndarray) -> np.ndarray:
    return invert_pose(scene.arm(arm).X_WB) @ X_W


def q_open(local) -> np.ndarray:
    return local.hands.grippers["hander"].q_open


def both(local, port, request: MotionRequest):
    """(in process, over DDS): the same success, code and final configuration."""
    here, there = local.plan(request), port.plan(request)
    assert there.success == here.success, (here.message, there.message)
    assert there.code is here.code, (here.message, there.message)
    if here.success:
        np.testing.assert_allclose(there.q_goal, here.q_goal, atol=1e-6)
        np.testing.assert_allclose(there.trajectory.positions[-1], here.q_goal, atol=1e-6)
        assert there.trajectory.joint_names == here.trajectory.joint_names
    return here, there


def assert_serving(local, port, planner) -> None:
    """The node is alive and still plans a valid request."""
    assert planner.alive(), planner.log()[-3000:]
    q = home(local)
    goal = MotionRequest("hander", "joints", q["hander"] + 0.1, WorldState(q))
    result = port.plan(goal)
    assert result.success, result.message


def test_carry_with_the_cube_attached_avoids_the_table(scene, cube, local, port):
    """A pose goal 10 cm above the cube's rest pose, the cube held below the palm: both
    plan it to the same configuration, and every sample of the DDS trajectory keeps the
    held cube off the table."""
    X_up = scene.object_pose_on_table(cube.vertices)
    X_up[2, 3] += 0.10
    held = HandState(q_open(local), cube.mesh, invert_pose(TOP), cube.name)
    request = MotionRequest(
        "hander",
        "pose",
        X_B(scene, "hander", X_up @ TOP),
        WorldState(home(local)),
        hands={"hander": held},
        velocity_scale=0.5,
        acceleration_scale=0.5,
    )
    here, there = both(local, port, request)
    assert here.success, here.message
    checker = local.planner(request).checker("hander", request.state)
    for q in there.trajectory.positions:
        assert checker.is_valid(q, CheckMode.EXACT), checker.describe(q)


def test_the_held_object_is_an_obstacle(scene, cube, local, port):
    """The palm where it grasped the cube: free for the empty hand, but with the cube held
    1 cm lower in the hand it is pushed into the table: refused by both."""
    X_WO = scene.object_pose_on_table(cube.vertices)
    X_low = X_WO.copy()
    X_low[2, 3] -= 0.01
    X_BG = X_B(scene, "hander", X_WO @ TOP)
    state = WorldState(home(local))
    low = HandState(q_open(local), cube.mesh, invert_pose(X_WO @ TOP) @ X_low, cube.name)
    empty = MotionRequest("hander", "pose", X_BG, state, hands={"hander": HandState(q_open(local))})
    held = MotionRequest("hander", "pose", X_BG, state, hands={"hander": low})
    here, there = both(local, port, empty)
    assert here.success, here.message
    here, there = both(local, port, held)
    assert not there.success and there.code is RejectionCode.GOAL_COLLISION
    assert "cube vs table" in there.message and there.trajectory is None


def test_cartesian_lift_leaving_the_table_out(scene, cube, local, port):
    """From the grasp (the `start` of the request, not the node's joint states), 10 cm
    straight up with the cube attached: the same line; with ignore=("table",) the table
    is not checked at all, without it the cube's contact with it is left out at the start."""
    X_BG = X_B(scene, "hander", scene.object_pose_on_table(cube.vertices) @ TOP)
    kin = local.hands.planner.arm("hander").kinematics
    q = home(local)
    ik = kin.ik(X_BG, q_seed=q["hander"], restarts=20, rng=np.random.default_rng(0))
    assert ik.success, ik.reason
    q["hander"] = ik.q
    X_BU = kin.fk(ik.q)
    X_BU[:3, 3] += invert_pose(scene.arm("hander").X_WB)[:3, :3] @ np.array([0.0, 0.0, 0.1])
    held = HandState(q_open(local), cube.mesh, invert_pose(TOP), cube.name)
    for ignore in (("table",), ()):
        request = MotionRequest(
            "hander",
            "cartesian",
            X_BU,
            WorldState(dict(q)),
            hands={"hander": held},
            segment="lift",
            ignore=ignore,
        )
        here, there = both(local, port, request)
        assert there.success, there.message
        assert there.message == here.message  # no OMPL time in a straight line's message
        assert ("cube vs table" in there.message) == (not ignore)
        np.testing.assert_allclose(there.trajectory.positions[0], ik.q, atol=1e-9)


def test_joint_goal_blind_to_the_other_arm(scene, local, port):
    """The receiver's palm where the hander's palm is: a collision with the hander arm,
    unless the plan is blind to it."""
    X_WG = scene.X_WO_handoff @ TOP
    q = home(local)
    iks = {}
    for arm in ("hander", "receiver"):
        kin = local.hands.planner.arm(arm).kinematics
        ik = kin.ik(X_B(scene, arm, X_WG), q_seed=q[arm], restarts=20, rng=np.random.default_rng(0))
        assert ik.success, ik.reason
        iks[arm] = ik.q
    state = WorldState({"hander": iks["hander"], "receiver": q["receiver"]})
    seen = MotionRequest("receiver", "joints", iks["receiver"], state)
    _, there = both(local, port, seen)
    assert there.code is RejectionCode.GOAL_COLLISION and "hander/" in there.message
    blind = MotionRequest("receiver", "joints", iks["receiver"], state, blind_to=("hander",))
    _, there = both(local, port, blind)
    assert there.success, there.message
    np.testing.assert_allclose(there.q_goal, iks["receiver"], atol=1e-9)


def test_bad_scales_are_refused_by_both(local, port, planner):
    q = home(local)
    for scale in (math.nan, -1.0, 11.0):
        request = MotionRequest(
            "hander", "joints", q["hander"] + 0.1, WorldState(q), velocity_scale=scale
        )
        _, there = both(local, port, request)
        assert there.code is RejectionCode.INVALID_GOAL and "velocity_scale" in there.message
    assert_serving(local, port, planner)


def _raw(client_node, port, msg: PlanArmTrajectory.Request) -> PlanArmTrajectory.Response:
    done = threading.Event()
    future = port.client.call_async(msg)
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(ANSWER), "no answer"
    return future.result()


def _valid_request(scene, cube, local) -> PlanArmTrajectory.Request:
    from handoff_ros.motion_conversions import motion_request_to_msg

    q = home(local)
    X_WO = scene.object_pose_on_table(cube.vertices)
    request = MotionRequest(
        "hander",
        "pose",
        X_B(scene, "hander", X_WO @ TOP),
        WorldState(q, cube.mesh, X_WO, cube.name),
        approach_distance=0.1,
    )
    return motion_request_to_msg(request, scene, CUBE_MSG)


FINGERS = [0.0] * 6


def _hand(msg, arm="hander", q=FINGERS, holds=False):
    msg.hands = [HandStateMsg(arm=arm, finger_positions=list(q), holds_object=holds)]
    msg.hands[0].object_in_palm.orientation.w = 1.0


BAD = {
    "nan velocity scale": (lambda m: setattr(m, "velocity_scale", math.nan), "velocity_scale"),
    "nan acceleration scale": (
        lambda m: setattr(m, "acceleration_scale", math.nan),
        "acceleration_scale",
    ),
    "seeds of 7": (lambda m: setattr(m, "seed_positions", [0.1] * 7), "not a multiple"),
    "unknown hand": (lambda m: _hand(m, arm="left"), "hands[0].arm: unknown arm"),
    "unknown start": (
        lambda m: setattr(m, "start", [ArmSnapshot(arm="left", positions=[0.0] * 6)]),
        "start[0].arm: unknown arm",
    ),
    "unknown blind": (lambda m: setattr(m, "blind_to", ["left"]), "blind_to[0]: unknown arm"),
    "fingers of 2": (lambda m: _hand(m, q=[0.0, 0.0]), "hands[0].finger_positions has 2"),
    "start fingers of 4": (
        lambda m: setattr(
            m,
            "start",
            [ArmSnapshot(arm="receiver", positions=[3.0] * 6, finger_positions=[0.0] * 4)],
        ),
        "start[0].finger_positions has 4",
    ),
    "unknown ignore": (lambda m: setattr(m, "ignore", ["floor"]), "no obstacle kinds"),
    "holds nothing": (
        lambda m: (
            _hand(m, holds=True),
            setattr(m, "object_mode", PlanArmTrajectory.Request.OBJECT_NONE),
            setattr(m, "object", ObjectDescription()),
        ),
        "gives no object",
    ),
    "unknown object": (
        lambda m: setattr(m.object, "id", "anvil"),
        "unknown object id",
    ),
    "mesh file outside the roots": (
        lambda m: (
            setattr(m.object, "source", ObjectDescription.SOURCE_MESH_FILE),
            setattr(m.object, "mesh_path", "/etc/passwd"),
        ),
        "outside the node's mesh_roots",
    ),
}


def test_bad_requests_are_refused_and_the_node_keeps_serving(
    scene, cube, local, port, planner, client_node
):
    valid = _raw(client_node, port, _valid_request(scene, cube, local))
    assert valid.success, valid.message
    for case, (mutate, needle) in BAD.items():
        msg = _valid_request(scene, cube, local)
        mutate(msg)
        response = _raw(client_node, port, msg)
        assert not response.success, case
        assert response.rejection_code == RejectionCode.INVALID_GOAL, (case, response.message)
        assert needle in response.message, (case, response.message)
        assert not response.trajectory.points
        assert planner.alive(), planner.log()[-3000:]
    assert_serving(local, port, planner)


def test_absent_or_silent_service_is_a_failed_result(client_node, local):
    """No service: PLANNING_TIMEOUT after the timeout; a service that never answers:
    the same; with `stop` set, CallCancelledError."""
    from handoff_executive.motion_port import RosMotionPort

    q = home(local)
    request = MotionRequest("hander", "joints", q["hander"] + 0.1, WorldState(q))
    absent = RosMotionPort(client_node, CUBE_MSG, 0.5, service="/motion_port_test/absent")
    result = absent.plan(request)
    assert not result.success and result.code is RejectionCode.PLANNING_TIMEOUT
    assert "not available" in result.message
    absent.close()

    release = threading.Event()

    def never(_request, response):
        release.wait(30.0)
        return response

    name = "/motion_port_test/silent"
    client_node.create_service(
        PlanArmTrajectory, name, never, callback_group=ReentrantCallbackGroup()
    )
    silent = RosMotionPort(client_node, CUBE_MSG, 1.0, service=name)
    try:
        result = silent.plan(request)
        assert not result.success and result.code is RejectionCode.PLANNING_TIMEOUT
        assert "no answer within 1 s" in result.message
        # a cancelled goal: the wait is abandoned with CallCancelledError
        silent.stop = threading.Event()
        silent.stop.set()
        with pytest.raises(CallCancelledError):
            silent.plan(request)
    finally:
        release.set()  # the server stays until the node goes: it may still be answering
        silent.close()
