"""Hostile input over real DDS: property-based requests (hypothesis) against every service.

Every float field NaN, inf, huge or negative; empty and oversized arrays; inline meshes with
degenerate, duplicated or out-of-range faces, a very large face count, zero volume; unknown
frame ids; zero-length quaternions; parameters set out of range at run time through the
nodes' SetParameters services. The services of the executed handoff too: the motion
planner's start joints, locked hands, held object, seeds and scales; the driver's
/<arm>/execute_trajectory, /handoff/sim_monitor and SHAPE / RELEASE gripper commands; the
receiver's warm_start and receiver_ik; and the /execute_handoff action's goal fields
(against an executive under its own namespace, with no driver there: a goal that passes
validation ends ABORTED naming the missing driver, quickly). Each case must be answered
success=false with a reason (or be a valid success; the action: ABORTED with a reason),
never "internal error" (an exception caught by a generic handler is a missing
validation), and the node must keep serving: after every case it is alive, and at the
end a valid request of every service is still served. The last test prints how many
cases each service was tried with and how many got a reason.

HANDOFF_HOSTILE_EXAMPLES sets hypothesis' max_examples per property (small in `make test`,
larger under `make soak`).
"""

from __future__ import annotations

import copy
import math
import os
import time
from collections import Counter

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nodes.test_hander_grasp_planner import planner_process, scene_request
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from shape_msgs.msg import MeshTriangle
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from conftest import NodeProcess, call, wait_for_service
from handoff_core.execution import ExecutionParams
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ArmSnapshot, HandState, ObjectDescription
from handoff_msgs.srv import (
    EvaluateReceiverGrasps,
    ExecuteTrajectory,
    GripperCommand,
    PlanArmTrajectory,
    PlanHandoff,
    ResetScene,
    SimMonitor,
)

EXAMPLES = int(os.environ.get("HANDOFF_HOSTILE_EXAMPLES", "10"))
CASE = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
TRIED: Counter = Counter()
REASONED: Counter = Counter()
ANSWER = 60.0
EXECUTIVE_NS = "/hostile_executive"
"""The executive's namespace: no driver or planner there, so a goal that passes the goal
validation ends ABORTED at the first service call (service_timeout 1 s), not a handoff."""
EXECUTIVE_ARGS = ["--ros-args", "-r", f"__ns:={EXECUTIVE_NS}"]
EXECUTIVE_ARGS += ["-p", "service_timeout:=1.0", "-p", "plan_timeout:=1.0"]
OVERSIZED = 100_000
"""Elements of an oversized array."""
ARMS = st.sampled_from(["hander", "receiver", "", "left", "hander/../x", "x" * 1000])

HOSTILE_FLOATS = st.sampled_from(
    [math.nan, math.inf, -math.inf, 1e308, -1e308, -1.0, -1e-9, 0.0, 1e-300, 1e9]
)
HOSTILE_INTS = st.sampled_from([-(2**31), -1, 0, 1, 2**31 - 1, 10_000_000, 999])
FRAMES = st.sampled_from(["", "world", "hander", "receiver_base", "map", "../world", "日本", " "])


def floats_or_hostile() -> st.SearchStrategy[float]:
    return HOSTILE_FLOATS | st.floats(allow_nan=True, allow_infinity=True)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def nodes(tmp_path_factory, ros_node):
    log_dir = tmp_path_factory.mktemp("hostile")
    receiver = planner_process("receiver_grasp_planner", log_dir, "-p", "deadline:=3.0")
    hander = planner_process(
        "hander_grasp_planner", log_dir, "-p", "deadline:=3.0", "-p", "receiver_timeout:=10.0"
    )
    motion = NodeProcess(
        "arm_motion_planner",
        "arm_motion_planner",
        ["--ros-args", "--params-file", "config/arm_motion_planner.yaml"],
        log_dir,
    )
    driver = NodeProcess(
        "jaco_sim_driver", "jaco_sim_driver", ["--ros-args", "-p", "gripper_timeout:=3.0"], log_dir
    )
    executive = NodeProcess(
        "handoff_executive",
        "handoff_executive",
        EXECUTIVE_ARGS,
        log_dir,
    )
    clients = {
        "plan_handoff": ros_node.create_client(PlanHandoff, "/plan_handoff"),
        "evaluate_receiver_grasps": ros_node.create_client(
            EvaluateReceiverGrasps, "/evaluate_receiver_grasps"
        ),
        "plan_arm_trajectory": ros_node.create_client(PlanArmTrajectory, "/plan_arm_trajectory"),
        "reset_scene": ros_node.create_client(ResetScene, "/reset_scene"),
        "gripper_command": ros_node.create_client(GripperCommand, "/hander/gripper_command"),
        "execute_trajectory": ros_node.create_client(
            ExecuteTrajectory, "/hander/execute_trajectory"
        ),
        "sim_monitor": ros_node.create_client(SimMonitor, "/handoff/sim_monitor"),
    }
    processes = {
        "plan_handoff": hander,
        "evaluate_receiver_grasps": receiver,
        "plan_arm_trajectory": motion,
        "reset_scene": driver,
        "gripper_command": driver,
        "execute_trajectory": driver,
        "sim_monitor": driver,
        "execute_handoff": executive,
    }
    for name, client in clients.items():
        wait_for_service(ros_node, client, 90.0, processes[name])
    # A first plan compiles the annealing's and the IK's kernels (numba; minutes on a loaded
    # machine, when the on-disk cache is stale), in each planner: done here, so no hostile
    # case waits for it.
    first = call(ros_node, clients["plan_handoff"], valid_request("plan_handoff", None), 600.0)
    if first.success:
        request = valid_request("evaluate_receiver_grasps", first.result.grasps[0].hander)
        request.receiver_ik = True
        call(ros_node, clients["evaluate_receiver_grasps"], request, 600.0)
    action = ActionClient(ros_node, ExecuteHandoff, f"{EXECUTIVE_NS}/execute_handoff")
    end = time.monotonic() + 90.0
    while not action.wait_for_server(timeout_sec=0.5):
        if not executive.alive() or time.monotonic() > end:
            pytest.fail(f"no {EXECUTIVE_NS}/execute_handoff:\n{executive.log()[-3000:]}")
    yield {"clients": clients, "processes": processes, "action": action}
    action.destroy()
    for p in (hander, receiver, motion, driver, executive):
        p.stop()


def reasoned(service: str, success: bool, message: str) -> None:
    """Count a case; a refusal needs a reason, and not an exception's "internal error"."""
    TRIED[service] += 1
    if not success:
        assert message.strip(), f"{service} refused without a reason"
        assert "internal error" not in message, f"{service}: a missing validation: {message}"
        REASONED[service] += 1


def answer(ros_node, nodes, service: str, request):
    """Call `service`; the answer must be success, or failure with a reason; the node lives."""
    response = call(ros_node, nodes["clients"][service], request, ANSWER)
    reasoned(service, response.success, response.message)
    process = nodes["processes"][service]
    assert process.alive(), f"{service} died:\n{process.log()[-3000:]}"
    return response


def wait_future(ros_node, future, timeout: float, what: str):
    rclpy.spin_until_future_complete(ros_node, future, timeout_sec=timeout)
    if not future.done():
        pytest.fail(f"{what}: no answer within {timeout} s")
    return future.result()


def goal_answer(ros_node, nodes, goal: ExecuteHandoff.Goal) -> ExecuteHandoff.Result:
    """Send an /execute_handoff goal; it must be accepted and end SUCCEEDED, or ABORTED
    with a reason that is not an internal error; the executive lives."""
    handle = wait_future(ros_node, nodes["action"].send_goal_async(goal), ANSWER, "goal")
    assert handle.accepted, "execute_handoff rejected a goal while idle"
    answer_ = wait_future(ros_node, handle.get_result_async(), ANSWER, "result")
    result = answer_.result
    assert answer_.status in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED)
    assert result.success == (answer_.status == GoalStatus.STATUS_SUCCEEDED)
    reasoned("execute_handoff", result.success, result.message)
    process = nodes["processes"]["execute_handoff"]
    assert process.alive(), f"execute_handoff died:\n{process.log()[-3000:]}"
    return result


# --------------------------------------------------------------------------- strategies


def object_pose(draw, msg: ObjectDescription, base) -> None:
    """Overwrite some of the pose fields of `msg` (from the valid `base`) with hostile values."""
    msg.pose = base.pose
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    for field, target in (("x", p), ("y", p), ("z", p), ("qx", q), ("qy", q), ("qz", q)):
        if draw(st.booleans()) and draw(st.booleans()):
            setattr(target, field[-1], draw(floats_or_hostile()))
    if draw(st.booleans()):
        q.x = q.y = q.z = q.w = 0.0  # zero-length quaternion
    msg.pose.header.frame_id = draw(FRAMES)


@st.composite
def inline_meshes(draw) -> ObjectDescription:
    """Inline meshes: degenerate, duplicated, out-of-range or empty faces, zero volume."""
    msg = ObjectDescription(
        source=ObjectDescription.SOURCE_INLINE_MESH, id=draw(st.text(max_size=8))
    )
    kind = draw(
        st.sampled_from(["tetra", "degenerate", "duplicated", "out_of_range", "flat", "empty"])
    )
    s = draw(st.sampled_from([0.05, 1e-9, 1e9, math.nan]))
    verts = [[0, 0, 0], [s, 0, 0], [0, s, 0], [0, 0, s]]
    faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    if kind == "degenerate":
        faces = [[0, 0, 1], [1, 1, 1], *faces[:2]]
    elif kind == "duplicated":
        faces = faces + faces + [faces[0]]
    elif kind == "out_of_range":
        faces = [*faces[:3], [1, 2, draw(st.sampled_from([4, 2**32 - 1, 1000]))]]
    elif kind == "flat":  # closed, but no volume: one triangle, both windings
        faces = [[0, 1, 2], [0, 2, 1]]
    elif kind == "empty":
        verts, faces = ([] if draw(st.booleans()) else verts), []
    msg.mesh.vertices = [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in verts]
    msg.mesh.triangles = [MeshTriangle(vertex_indices=[int(i) for i in f]) for f in faces]
    msg.mesh_scale = draw(st.sampled_from([0.0, 1.0, -1.0, math.nan, math.inf, 1e-12]))
    return msg


@st.composite
def objects(draw) -> ObjectDescription:
    """Known ids (real and unknown), mesh files (missing, outside the roots), inline meshes."""
    base = scene_request("cube").object
    source = draw(st.sampled_from([0, 1, 2, 7]))
    if source == 2:
        msg = draw(inline_meshes())
    else:
        msg = ObjectDescription(source=source)
        msg.id = draw(st.sampled_from(["cube", "sphere", "", "nope", "../cube", "a" * 300]))
        msg.mesh_path = draw(
            st.sampled_from(
                ["", "/etc/passwd", "../../etc/shadow.stl", "/proc/self/mem", "meshes/none.stl"]
            )
        )
        msg.mesh_scale = draw(floats_or_hostile())
    object_pose(draw, msg, base)
    return msg


def hostile_pose(data, pose: Pose) -> None:
    """Overwrite some of `pose`'s fields with hostile values; maybe a zero-length quaternion."""
    for attr in ("x", "y", "z"):
        if data.draw(st.booleans()):
            setattr(pose.position, attr, data.draw(floats_or_hostile()))
    if data.draw(st.booleans()):
        pose.orientation.x = pose.orientation.y = pose.orientation.z = pose.orientation.w = 0.0
    elif data.draw(st.booleans()):
        pose.orientation.w = data.draw(st.sampled_from([math.nan, 2.0, -math.inf, 1e-9]))


def hostile_vector(data, right: list[float], sizes: tuple[int, ...]) -> list[float]:
    """`right` (a valid vector), or one of a hostile size and hostile values."""
    if right and data.draw(st.booleans()):
        return list(right)
    n = data.draw(st.sampled_from(sizes))
    return [data.draw(floats_or_hostile())] * n


# --------------------------------------------------------------------------- properties


@CASE
@given(data=st.data())
def test_plan_handoff_hostile(nodes, ros_node, data):
    request = scene_request("cube", n=2000, k=2)
    if data.draw(st.booleans()):
        request.object = data.draw(objects())
    for field in ("n_hander", "k_hander", "n_receiver", "k_receiver"):
        if data.draw(st.booleans()):
            setattr(request, field, data.draw(HOSTILE_INTS))
    request.seed = data.draw(st.sampled_from([-(2**63), -1, 0, 2**63 - 1]))
    request.target_angle = data.draw(floats_or_hostile())
    request.evaluate_pairs = data.draw(st.booleans())
    request.deadline = data.draw(st.sampled_from([0.0, 2.0, math.nan, math.inf, -1.0, 1e308]))
    answer(ros_node, nodes, "plan_handoff", request)


@pytest.fixture(scope="module")
def hander_grasp(nodes, ros_node):
    response = call(
        ros_node, nodes["clients"]["plan_handoff"], valid_request("plan_handoff", None), ANSWER
    )
    assert response.success, response.message
    return response.result.grasps[0].hander


RECEIVER_FIELDS = ("object", "grasp", "n_k", "seed", "angle", "gws", "deadline", "warm", "ik")
"""Field groups of an EvaluateReceiverGrasps request; each case makes one or two hostile."""


@CASE
@given(data=st.data())
def test_evaluate_receiver_grasps_hostile(nodes, ros_node, hander_grasp, data):
    hostile = data.draw(st.sets(st.sampled_from(RECEIVER_FIELDS), min_size=1, max_size=2))
    request = valid_request("evaluate_receiver_grasps", hander_grasp)
    request.n_receiver, request.deadline = 300, 10.0
    if "object" in hostile:
        request.object = data.draw(objects())
    if "grasp" in hostile:
        grasp = copy.deepcopy(hander_grasp)
        grasp.gripper = data.draw(st.sampled_from(["kg3", "", "../../etc/passwd", "nope"]))
        hostile_pose(data, grasp.pose)
        n = data.draw(st.sampled_from([0, 1, len(hander_grasp.finger_joint_positions), 5000]))
        grasp.finger_joint_positions = [data.draw(floats_or_hostile())] * n
        grasp.finger_joint_names = list(hander_grasp.finger_joint_names)[:n] + ["x"] * max(
            0, n - len(hander_grasp.finger_joint_names)
        )
        grasp.rejection_code = data.draw(st.sampled_from([0, 255, 7]))
        request.hander_grasp = grasp
    if "n_k" in hostile:
        request.n_receiver = data.draw(HOSTILE_INTS)
        request.k_receiver = data.draw(HOSTILE_INTS)
    if "seed" in hostile:
        request.seed = data.draw(st.sampled_from([-1, 0, 2**63 - 1]))
    if "angle" in hostile:
        request.target_angle = data.draw(floats_or_hostile())
    if "gws" in hostile:
        request.gws_mu = data.draw(floats_or_hostile())
        request.gws_cone_edges = data.draw(HOSTILE_INTS)
    if "deadline" in hostile:
        request.deadline = data.draw(st.sampled_from([0.0, 1.0, math.nan, -math.inf, 1e308]))
        request.deadline_clock = data.draw(floats_or_hostile())
    # The re-plan on the held object: warm-start grasps and the receiver's IK.
    if "warm" in hostile:  # one fault in otherwise valid warm-start grasps
        kind = data.draw(
            st.sampled_from(["pose", "amplitudes", "ragged", "values", "fingers", "many"])
        )
        warm = [copy.deepcopy(hander_grasp) for _ in range(1000 if kind == "many" else 3)]
        a = list(hander_grasp.eigengrasp_amplitudes)
        if kind == "pose":
            hostile_pose(data, warm[1].pose)
        elif kind == "amplitudes":
            n = data.draw(st.sampled_from([0, 1, len(a) + 1, OVERSIZED]))
            for seed in warm:
                seed.eigengrasp_amplitudes = [0.1] * n
        elif kind == "ragged":
            warm[1].eigengrasp_amplitudes = [*a, 0.0]
        elif kind == "values":
            warm[2].eigengrasp_amplitudes = [data.draw(floats_or_hostile())] * len(a)
        elif kind == "fingers":
            fingers = list(hander_grasp.finger_joint_positions)
            warm[0].finger_joint_positions = hostile_vector(data, [], (0, len(fingers) + 1))
        request.warm_start = warm
    if "ik" in hostile:
        request.receiver_ik = True
        request.object.pose.header.frame_id = data.draw(FRAMES)
        hostile_pose(data, request.object.pose.pose)
    answer(ros_node, nodes, "evaluate_receiver_grasps", request)


@pytest.fixture(scope="module")
def hander_state(nodes, ros_node):
    """The hander's arm joint names and home positions, its finger joints and open posture."""
    from handoff_ros import graph

    states: list[JointState] = []
    sub = ros_node.create_subscription(
        JointState, "/hander/joint_states", states.append, graph.JOINT_STATE_SUBSCRIPTION_QOS
    )
    end = time.monotonic() + 30.0
    while not states and time.monotonic() < end:
        rclpy.spin_once(ros_node, timeout_sec=0.1)
    ros_node.destroy_subscription(sub)
    assert states, "no /hander/joint_states from the driver"
    opened = call(
        ros_node,
        nodes["clients"]["gripper_command"],
        GripperCommand.Request(arm="hander", command=GripperCommand.Request.OPEN),
        ANSWER,
    )
    assert opened.success, opened.message
    fingers = list(opened.joint_names)
    names = list(states[-1].name)
    joints = [n for n in names if n not in fingers]
    q = [states[-1].position[names.index(n)] for n in joints]
    return {"joints": joints, "q": q, "fingers": fingers, "q_open": list(opened.joint_positions)}


MOTION_FIELDS = ("arm", "goal", "motion", "object", "start", "hands", "seeds", "obstacles")
MOTION_FIELDS += ("scales",)
"""Field groups of a PlanArmTrajectory request; each case makes one or two hostile."""


@CASE
@given(data=st.data())
def test_plan_arm_trajectory_hostile(nodes, ros_node, hander_state, data):
    hostile = data.draw(st.sets(st.sampled_from(MOTION_FIELDS), min_size=1, max_size=2))
    q, fingers = hander_state["q"], hander_state["q_open"]
    dof = len(q)
    request = PlanArmTrajectory.Request(arm="hander", goal_type=1, execute=False)
    request.joint_positions = [v + 0.05 for v in q]
    if "arm" in hostile:
        request.arm = data.draw(ARMS)
    if "goal" in hostile:
        request.goal_type = data.draw(st.sampled_from([0, 1, 2, 3, 255]))
        pose = request.palm_pose.pose
        pose.position.x, pose.position.y, pose.position.z = (
            data.draw(floats_or_hostile()) if data.draw(st.booleans()) else v
            for v in (0.1, 0.3, 0.3)
        )
        pose.orientation.w = data.draw(st.sampled_from([1.0, 0.0, math.nan, 2.0]))
        request.palm_pose.header.frame_id = data.draw(FRAMES)
        request.joint_positions = hostile_vector(data, q, (0, dof - 1, dof + 1, OVERSIZED))
    if "motion" in hostile:
        request.approach_distance = data.draw(floats_or_hostile())
        request.max_palm_speed = data.draw(floats_or_hostile())
        request.holding_object = data.draw(st.booleans())
    # The executive's fields: start joints, hands, the object, seeds, obstacles, scales.
    if "object" in hostile:
        request.object_mode = data.draw(st.sampled_from([0, 1, 2, 3, 255]))
        request.object = data.draw(objects())
    if "start" in hostile:
        request.start = [
            ArmSnapshot(
                arm=data.draw(st.sampled_from(["hander", "receiver"]) | ARMS),
                positions=hostile_vector(data, q, (0, dof - 1, OVERSIZED)),
                finger_positions=hostile_vector(data, fingers, (0, 1, OVERSIZED)),
            )
            for _ in range(data.draw(st.integers(1, 2)))
        ]
    if "hands" in hostile:
        hands = []
        for _ in range(data.draw(st.integers(1, 2))):
            hand = HandState(
                arm=data.draw(st.sampled_from(["hander", "receiver"]) | ARMS),
                holds_object=data.draw(st.booleans()),
            )
            hand.finger_positions = hostile_vector(data, fingers, (0, len(fingers) + 1, OVERSIZED))
            hand.object_in_palm.orientation.w = 1.0
            hostile_pose(data, hand.object_in_palm)
            hands.append(hand)
        request.hands = hands
        if data.draw(st.booleans()):
            request.object_mode = PlanArmTrajectory.Request.OBJECT_GIVEN
            request.object = scene_request("cube").object
    if "seeds" in hostile:
        request.seed_positions = hostile_vector(data, q, (0, dof + 1, 2 * dof, OVERSIZED))
    if "obstacles" in hostile:
        request.segment = data.draw(st.sampled_from(["", "lift", "x" * 1000]))
        kinds = st.sampled_from(["table", "object", "arm", "nope", ""])
        request.ignore = data.draw(st.lists(kinds, max_size=3))
        request.blind_to = data.draw(st.lists(ARMS, max_size=2))
    if "scales" in hostile:
        for field in ("velocity_scale", "acceleration_scale", "joint_step_scale"):
            setattr(request, field, data.draw(floats_or_hostile() | st.sampled_from([0.0, 0.5])))
    answer(ros_node, nodes, "plan_arm_trajectory", request)


@CASE
@given(data=st.data())
def test_reset_scene_hostile(nodes, ros_node, data):
    request = ResetScene.Request()
    request.object = data.draw(objects())
    answer(ros_node, nodes, "reset_scene", request)


@settings(CASE, max_examples=max(3, EXAMPLES // 2))
@given(data=st.data())
def test_gripper_command_hostile(nodes, ros_node, hander_state, data):
    request = GripperCommand.Request()
    request.arm = data.draw(st.sampled_from(["hander", "", "receiver", "x" * 1000]))
    request.command = data.draw(st.sampled_from([0, 1, 2, 3, 4, 255]))
    request.max_effort = data.draw(floats_or_hostile())
    fingers = hander_state["q_open"]
    request.joint_positions = hostile_vector(data, fingers, (0, len(fingers) - 1, OVERSIZED))
    request.free_time = data.draw(
        st.sampled_from([0.0, 0.05, -1.0, 11.0, math.nan, math.inf, -math.inf, 1e308])
    )
    answer(ros_node, nodes, "gripper_command", request)


def duration(seconds: float) -> Duration:
    """A Duration of `seconds`, its sec clamped to int32 (negative and huge included)."""
    whole = math.floor(seconds)
    nanosec = round((seconds - whole) * 1e9) % 1_000_000_000
    return Duration(sec=max(-(2**31), min(2**31 - 1, int(whole))), nanosec=nanosec)


def current_hander_joints(ros_node, nodes) -> list[float]:
    """The hander's arm joints now, from /handoff/sim_monitor."""
    state = call(ros_node, nodes["clients"]["sim_monitor"], SimMonitor.Request(), ANSWER)
    assert state.success, state.message
    return list(next(a for a in state.arms if a.arm == "hander").positions)


@CASE
@given(data=st.data())
def test_execute_trajectory_hostile(nodes, ros_node, hander_state, data):
    names = list(hander_state["joints"])
    kind = data.draw(
        st.sampled_from(["right", "unknown", "duplicated", "none", "fingers", "oversized"])
    )
    if kind == "unknown":
        names[0] = "nope"
    elif kind == "duplicated":
        names[1] = names[0]
    elif kind == "none":
        names = []
    elif kind == "fingers":
        names += hander_state["fingers"]
    elif kind == "oversized":
        names = [f"joint_{i}" for i in range(OVERSIZED)]
    q0 = current_hander_joints(ros_node, nodes)
    q0 = (q0 + [0.0] * len(names))[: len(names)]
    n_points = data.draw(st.sampled_from([0, 1, 2, 3] + ([OVERSIZED] if len(names) < 10 else [])))
    dt = data.draw(st.sampled_from([0.0, 0.05, 0.3, -0.5, 1e6, 2.0**31]))
    offset = data.draw(st.sampled_from([0.0, 1e-9, -0.05]) | floats_or_hostile())
    width = data.draw(st.sampled_from([len(names), max(len(names) - 1, 0)]))
    velocities = data.draw(st.sampled_from(["none", "zeros", "short", "hostile"]))
    trajectory = JointTrajectory(joint_names=names)
    for k in range(n_points):
        f = k / max(n_points - 1, 1)
        point = JointTrajectoryPoint(positions=[v + offset * f for v in q0[:width]])
        if velocities == "zeros":
            point.velocities = [0.0] * len(names)
        elif velocities == "short":
            point.velocities = [0.0] * max(len(names) - 1, 0)
        elif velocities == "hostile":
            point.velocities = [data.draw(floats_or_hostile())] * len(names)
        point.time_from_start = duration(k * dt)
        trajectory.points.append(point)
    if trajectory.points and data.draw(st.booleans()):
        trajectory.points[-1].time_from_start.nanosec = 2**32 - 1
    request = ExecuteTrajectory.Request(
        trajectory=trajectory, guard_support=data.draw(st.booleans())
    )
    answer(ros_node, nodes, "execute_trajectory", request)


@CASE
@given(data=st.data())
def test_sim_monitor_hostile(nodes, ros_node, data):
    request = SimMonitor.Request()
    request.begin_phase = data.draw(st.sampled_from(["", "carry", "日本", "\n", "x" * OVERSIZED]))
    request.set_holder = data.draw(st.booleans())
    request.holder = data.draw(ARMS)
    request.set_airborne = data.draw(st.booleans())
    request.airborne = data.draw(st.booleans())
    request.wait = data.draw(
        st.sampled_from([0.0, 0.01, -1e-9, -1.0, 601.0, 1e308, math.nan, math.inf, -math.inf])
    )
    answer(ros_node, nodes, "sim_monitor", request)


U32 = st.sampled_from([0, 1, 3, 101, 10_000_001, 2**32 - 1])


GOAL_FIELDS = ("object", "n_k", "seed", "rank", "deadline")
"""Field groups of an ExecuteHandoff goal; each case makes one or two hostile."""


@CASE
@given(data=st.data())
def test_execute_handoff_goal_hostile(nodes, ros_node, data):
    hostile = data.draw(st.sets(st.sampled_from(GOAL_FIELDS), min_size=1, max_size=2))
    goal = ExecuteHandoff.Goal(object=ObjectDescription(id="cube"), n_hander=1000, seed=-1)
    bad = []  # fields out of the planners' ranges (handoff_core.params.RANGES)
    if "object" in hostile:
        goal.object = data.draw(objects())
    if "n_k" in hostile:
        for field, high in (("n_hander", 10**7), ("k_hander", 1000)):
            setattr(goal, field, data.draw(U32))
            if getattr(goal, field) > high:
                bad.append(field)
        for field, high in (("n_receiver", 10**7), ("k_receiver", 1000)):
            setattr(goal, field, data.draw(U32))
            if getattr(goal, field) > high:
                bad.append(field)
    if "seed" in hostile:
        goal.seed = data.draw(st.sampled_from([-(2**63), -1, 0, 2**31, 2**63 - 1]))
        if goal.seed > 2**62:
            bad.append("seed")
    if "rank" in hostile:
        goal.rank = data.draw(U32)
        if goal.rank > (goal.k_hander or ExecutionParams().k_hander):  # no such hander rank
            bad.append("rank")
    if "deadline" in hostile:
        goal.planning_deadline = data.draw(
            st.sampled_from([0.0, 5.0, -1.0, -1e-9, 1e6, 1e308, math.nan, math.inf, -math.inf])
        )
        if not 0.0 <= goal.planning_deadline <= 86_400.0:  # NaN too
            bad.append("planning_deadline")
    result = goal_answer(ros_node, nodes, goal)
    assert not result.success  # no driver in the executive's namespace
    if bad:  # refused by the goal validation, before any service is called
        assert result.message.startswith("refused: "), (bad, result.message)
        assert not result.phases


# --------------------------------------------------------------------------- big inputs


def test_a_million_faces_is_refused_by_size(nodes, ros_node):
    """A 10^6-face inline mesh is refused by the size limit, quickly, and the node serves on."""
    n = 1_000_000
    request = scene_request("cube", n=2000, k=1)
    mesh = request.object.mesh
    request.object.source = ObjectDescription.SOURCE_INLINE_MESH
    rng = np.random.default_rng(0)
    v = rng.random((n // 2 + 2, 3)) * 0.05
    mesh.vertices = [Point(x=a, y=b, z=c) for a, b, c in v.tolist()]
    idx = rng.integers(0, len(v), (n, 3)).tolist()
    mesh.triangles = [MeshTriangle(vertex_indices=f) for f in idx]
    response = answer(ros_node, nodes, "plan_handoff", request)
    assert not response.success and "faces" in response.message, response.message


# --------------------------------------------------------------------------- parameters


PARAMETER_CASES = {
    "plan_handoff": ("/hander_grasp_planner", ["n_hander", "k_hander", "gws_mu", "deadline"]),
    "evaluate_receiver_grasps": (
        "/receiver_grasp_planner",
        ["n_receiver", "target_angle", "gws_cone_edges", "k_dg"],
    ),
    "execute_handoff": (
        f"{EXECUTIVE_NS}/handoff_executive",
        [
            "n_hander",
            "k_receiver",
            "seed",
            "plan_timeout",
            "service_timeout",
            "placement",
            "replan_warm",
            "scene",
        ],
    ),
    "plan_arm_trajectory": (
        "/arm_motion_planner",
        [
            "planning_timeout",
            "velocity_scale",
            "max_goal_candidates",
            "seed",
            "planner",
            "approach_distance",
            "use_scene_object",
            "scene",
        ],
    ),
    "execute_trajectory": (
        "/jaco_sim_driver",
        [
            "joint_state_rate",
            "gripper_timeout",
            "task_timeout",
            "density",
            "lockstep",
            "max_mesh_faces",
            "mesh_roots",
            "scene",
        ],
    ),
}
"""Service: (its node, parameters set out of range at run time)."""


def parameter_service(ros_node, srv_type, node_name: str, what: str, request):
    client = ros_node.create_client(srv_type, f"{node_name}/{what}")
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        return call(ros_node, client, request, 10.0)
    finally:
        ros_node.destroy_client(client)


def parameter_value(value) -> ParameterValue:
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


def set_parameter(ros_node, node_name: str, name: str, value) -> tuple[bool, str]:
    """`ros2 param set node_name name value` through the node's SetParameters service."""
    p = value if isinstance(value, ParameterValue) else parameter_value(value)
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=p)])
    result = parameter_service(ros_node, SetParameters, node_name, "set_parameters", request)
    return result.results[0].successful, result.results[0].reason


@pytest.mark.parametrize("value", [math.nan, math.inf, -1e308, -1, 2**62, "ten", True])
def test_parameters_out_of_range_at_run_time(nodes, ros_node, hander_grasp, hander_state, value):
    for service, (node_name, names) in PARAMETER_CASES.items():
        for name in names:
            before = parameter_service(
                ros_node,
                GetParameters,
                node_name,
                "get_parameters",
                GetParameters.Request(names=[name]),
            ).values[0]
            ok, reason = set_parameter(ros_node, node_name, name, value)
            TRIED[f"{service} parameters"] += 1
            if not ok:
                assert reason.strip(), f"{node_name} refused {name}={value!r} without a reason"
                REASONED[f"{service} parameters"] += 1
            else:  # accepted (in range): the node serves with it, then it is put back
                served(ros_node, nodes, service, hander_grasp, hander_state)
                assert set_parameter(ros_node, node_name, name, before)[0]
            assert nodes["processes"][service].alive()


def valid_request(service: str, hander_grasp):
    """A valid request of `service` (plan_handoff and evaluate_receiver_grasps)."""
    request = scene_request("cube", n=3000, k=1)
    request.deadline = ANSWER
    if service == "plan_handoff":
        return request
    # n_r = 6,000: at 2,000 the cube grasp's pool of 24 closed receivers held none that
    # both closes in force closure and holds the cube's weight (ReceiverParams.hold_weight)
    r = EvaluateReceiverGrasps.Request(object=request.object, n_receiver=6000, k_receiver=1)
    r.hander_grasp = hander_grasp
    r.target_angle = math.nan
    r.deadline = ANSWER
    return r


def served(ros_node, nodes, service: str, hander_grasp, hander_state):
    """A valid request of `service` is served (the action: ABORTED at its first driver
    call, as there is no driver in the executive's namespace); its answer."""
    clients = nodes["clients"]
    if service == "execute_handoff":
        goal = ExecuteHandoff.Goal(object=ObjectDescription(id="cube"), n_hander=1000)
        result = goal_answer(ros_node, nodes, goal)
        assert f"{EXECUTIVE_NS}/reset_scene" in result.message, result.message
        assert not result.message.startswith("refused"), result.message
        return result
    if service in ("plan_handoff", "evaluate_receiver_grasps"):
        request = valid_request(service, hander_grasp)
    elif service == "plan_arm_trajectory":
        request = PlanArmTrajectory.Request(arm="hander", goal_type=1)
        request.joint_positions = [v + 0.05 for v in current_hander_joints(ros_node, nodes)]
    elif service == "execute_trajectory":
        q = current_hander_joints(ros_node, nodes)
        points = [
            JointTrajectoryPoint(positions=q, time_from_start=duration(t)) for t in (0.0, 0.2)
        ]
        request = ExecuteTrajectory.Request(
            trajectory=JointTrajectory(joint_names=hander_state["joints"], points=points)
        )
    elif service == "gripper_command":
        request = GripperCommand.Request(arm="hander", command=GripperCommand.Request.SHAPE)
        request.joint_positions = hander_state["q_open"]
    elif service == "sim_monitor":
        request = SimMonitor.Request()
    else:
        request = ResetScene.Request()
    response = call(ros_node, clients[service], request, ANSWER)
    assert response.success, f"{service}: {response.message}"
    return response


# --------------------------------------------------------------------------- afterwards


def test_every_node_still_serves_and_the_count(nodes, ros_node, hander_grasp, hander_state, capsys):
    served(ros_node, nodes, "reset_scene", hander_grasp, hander_state)  # arms home
    for service in nodes["processes"]:
        served(ros_node, nodes, service, hander_grasp, hander_state)
    # The re-plan on the held object: warm-started by a receiver grasp, with the arm's IK.
    cold = served(ros_node, nodes, "evaluate_receiver_grasps", hander_grasp, hander_state)
    assert cold.pairs, cold.message
    request = valid_request("evaluate_receiver_grasps", hander_grasp)
    request.warm_start = [cold.pairs[0].receiver]
    request.receiver_ik = True
    warm = answer(ros_node, nodes, "evaluate_receiver_grasps", request)
    assert warm.success or warm.rejection_code, warm.message  # none reachable is a result
    with capsys.disabled():
        print(f"\nhostile cases (max_examples {EXAMPLES}): service, tried, refused with a reason")
        for service in sorted(TRIED):
            print(f"  {service:36s} {TRIED[service]:5d} {REASONED[service]:5d}")
    assert sum(TRIED.values()) > 0
