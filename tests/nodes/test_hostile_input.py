"""Hostile input over real DDS: property-based requests (hypothesis) against every service.

Every float field NaN, inf, huge or negative; empty and oversized arrays; inline meshes with
degenerate, duplicated or out-of-range faces, a very large face count, zero volume; unknown
frame ids; zero-length quaternions; parameters set out of range at run time through the
nodes' SetParameters services. Each case must be answered success=false with a reason (or
be a valid success), and the node must keep serving: after every case it is alive, and
after each property a valid request still succeeds. The last test prints how many cases
each service was tried with and how many got a reason.

HANDOFF_HOSTILE_EXAMPLES sets hypothesis' max_examples per property (small in `make test`,
larger under `make soak`).
"""

from __future__ import annotations

import math
import os
from collections import Counter

import numpy as np
import pytest
from geometry_msgs.msg import Point
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nodes.test_hander_grasp_planner import planner_process, scene_request
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from shape_msgs.msg import MeshTriangle

from conftest import NodeProcess, call, wait_for_service
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import (
    EvaluateReceiverGrasps,
    GripperCommand,
    PlanArmTrajectory,
    PlanHandoff,
    ResetScene,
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
    clients = {
        "plan_handoff": ros_node.create_client(PlanHandoff, "/plan_handoff"),
        "evaluate_receiver_grasps": ros_node.create_client(
            EvaluateReceiverGrasps, "/evaluate_receiver_grasps"
        ),
        "plan_arm_trajectory": ros_node.create_client(PlanArmTrajectory, "/plan_arm_trajectory"),
        "reset_scene": ros_node.create_client(ResetScene, "/reset_scene"),
        "gripper_command": ros_node.create_client(GripperCommand, "/hander/gripper_command"),
    }
    processes = {
        "plan_handoff": hander,
        "evaluate_receiver_grasps": receiver,
        "plan_arm_trajectory": motion,
        "reset_scene": driver,
        "gripper_command": driver,
    }
    for name, client in clients.items():
        wait_for_service(ros_node, client, 90.0, processes[name])
    yield {"clients": clients, "processes": processes}
    for p in (hander, receiver, motion, driver):
        p.stop()


def answer(ros_node, nodes, service: str, request):
    """Call `service`; the answer must be success, or failure with a reason; the node lives."""
    response = call(ros_node, nodes["clients"][service], request, ANSWER)
    TRIED[service] += 1
    if not response.success:
        assert response.message.strip(), f"{service} refused without a reason"
        REASONED[service] += 1
    process = nodes["processes"][service]
    assert process.alive(), f"{service} died:\n{process.log()[-3000:]}"
    return response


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


@CASE
@given(data=st.data())
def test_evaluate_receiver_grasps_hostile(nodes, ros_node, hander_grasp, data):
    request = EvaluateReceiverGrasps.Request()
    request.object = scene_request("cube").object
    if data.draw(st.booleans()):
        request.object = data.draw(objects())
    grasp = type(hander_grasp)()
    grasp.gripper = data.draw(st.sampled_from(["kg3", "", "../../etc/passwd", "nope"]))
    grasp.pose = hander_grasp.pose
    pose = grasp.pose
    for attr in ("x", "y", "z"):
        if data.draw(st.booleans()):
            setattr(pose.position, attr, data.draw(floats_or_hostile()))
    if data.draw(st.booleans()):
        pose.orientation.x = pose.orientation.y = pose.orientation.z = pose.orientation.w = 0.0
    n = data.draw(st.sampled_from([0, 1, len(hander_grasp.finger_joint_positions), 5000]))
    value = data.draw(floats_or_hostile())
    grasp.finger_joint_positions = [value] * n
    grasp.finger_joint_names = list(hander_grasp.finger_joint_names)[:n] + ["x"] * max(
        0, n - len(hander_grasp.finger_joint_names)
    )
    grasp.rejection_code = data.draw(st.sampled_from([0, 255, 7]))
    request.hander_grasp = grasp
    request.n_receiver = data.draw(HOSTILE_INTS)
    request.k_receiver = data.draw(HOSTILE_INTS)
    request.seed = data.draw(st.sampled_from([-1, 0, 2**63 - 1]))
    request.target_angle = data.draw(floats_or_hostile())
    request.gws_mu = data.draw(floats_or_hostile())
    request.gws_cone_edges = data.draw(HOSTILE_INTS)
    request.deadline = data.draw(st.sampled_from([0.0, 1.0, math.nan, -math.inf, 1e308]))
    request.deadline_clock = data.draw(floats_or_hostile())
    answer(ros_node, nodes, "evaluate_receiver_grasps", request)


@CASE
@given(data=st.data())
def test_plan_arm_trajectory_hostile(nodes, ros_node, data):
    request = PlanArmTrajectory.Request()
    request.arm = data.draw(st.sampled_from(["hander", "receiver", "", "left", "hander/../x"]))
    request.goal_type = data.draw(st.sampled_from([0, 1, 2, 3, 255]))
    pose = request.palm_pose.pose
    pose.position.x, pose.position.y, pose.position.z = (
        data.draw(floats_or_hostile()) if data.draw(st.booleans()) else v for v in (0.1, 0.3, 0.3)
    )
    pose.orientation.w = data.draw(st.sampled_from([1.0, 0.0, math.nan, 2.0]))
    request.palm_pose.header.frame_id = data.draw(FRAMES)
    n = data.draw(st.sampled_from([0, 5, 6, 7, 100_000]))
    request.joint_positions = [data.draw(floats_or_hostile())] * n
    request.approach_distance = data.draw(floats_or_hostile())
    request.max_palm_speed = data.draw(floats_or_hostile())
    request.holding_object = data.draw(st.booleans())
    request.execute = False
    answer(ros_node, nodes, "plan_arm_trajectory", request)


@CASE
@given(data=st.data())
def test_reset_scene_hostile(nodes, ros_node, data):
    request = ResetScene.Request()
    request.object = data.draw(objects())
    answer(ros_node, nodes, "reset_scene", request)


@settings(CASE, max_examples=max(3, EXAMPLES // 2))
@given(data=st.data())
def test_gripper_command_hostile(nodes, ros_node, data):
    request = GripperCommand.Request()
    request.arm = data.draw(st.sampled_from(["hander", "", "receiver", "x" * 1000]))
    request.command = data.draw(st.sampled_from([0, 1, 2, 255]))
    request.max_effort = data.draw(floats_or_hostile())
    answer(ros_node, nodes, "gripper_command", request)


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
}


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
def test_parameters_out_of_range_at_run_time(nodes, ros_node, hander_grasp, value):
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
            else:  # accepted (in range): the node answers with it, then it is put back
                answer(ros_node, nodes, service, valid_request(service, hander_grasp))
                assert set_parameter(ros_node, node_name, name, before)[0]
            assert nodes["processes"][service].alive()


def valid_request(service: str, hander_grasp):
    """A valid request of `service` (plan_handoff and evaluate_receiver_grasps)."""
    request = scene_request("cube", n=3000, k=1)
    request.deadline = ANSWER
    if service == "plan_handoff":
        return request
    r = EvaluateReceiverGrasps.Request(object=request.object, n_receiver=2000, k_receiver=1)
    r.hander_grasp = hander_grasp
    r.target_angle = math.nan
    r.deadline = ANSWER
    return r


# --------------------------------------------------------------------------- afterwards


def test_every_node_still_serves_and_the_count(nodes, ros_node, capsys):
    response = call(
        ros_node, nodes["clients"]["plan_handoff"], valid_request("plan_handoff", None), ANSWER
    )
    assert response.success, response.message
    request = ResetScene.Request()
    assert call(ros_node, nodes["clients"]["reset_scene"], request, ANSWER).success
    with capsys.disabled():
        print(f"\nhostile cases (max_examples {EXAMPLES}): service, tried, refused with a reason")
        for service in sorted(TRIED):
            print(f"  {service:36s} {TRIED[service]:5d} {REASONED[service]:5d}")
    assert sum(TRIED.values()) > 0
