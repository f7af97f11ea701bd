"""hander_grasp_planner over real DDS: ranked grasps, the transient-local topic, bad input."""

from __future__ import annotations

import math
import tempfile
import time
from collections import Counter

import numpy as np
import pytest
import trimesh
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from conftest import call, wait_for_service
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, matrix_to_quat
from handoff_msgs.msg import ObjectDescription, RankedGrasps, RejectionCode
from handoff_msgs.srv import PlanHandoff

N_FAST = 8000


def planner_process(package: str, log_dir, *ros_args: str):
    """`ros2 run <package> <package>` with its config/<package>.yaml and `ros_args`."""
    from conftest import NodeProcess

    args = ["--ros-args", "--params-file", f"config/{package}.yaml", *ros_args]
    return NodeProcess(package, package, args, log_dir)


@pytest.fixture(scope="module")
def planner(tmp_path_factory, ros_node):
    # The tests' mesh files live under the temporary directory: a mesh root of this node.
    roots = f"mesh_roots:=['{tempfile.gettempdir()}']"
    node = planner_process("hander_grasp_planner", tmp_path_factory.mktemp("hander"), "-p", roots)
    client = ros_node.create_client(PlanHandoff, "/plan_handoff")
    wait_for_service(ros_node, client, 60.0, node)
    yield node, client
    node.stop()


def scene_request(
    object_id: str = "cube", n: int = N_FAST, k: int = 4, seed: int = 3
) -> PlanHandoff.Request:
    """A request for the object resting on the default scene's table, pose in the base frame."""
    scene = load_scene()
    obj = load_object(object_id)
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
    request = PlanHandoff.Request()
    request.object.source = ObjectDescription.SOURCE_KNOWN_ID
    request.object.id = object_id
    p = request.object.pose.pose.position
    p.x, p.y, p.z = (float(v) for v in X_BO[:3, 3])
    q = request.object.pose.pose.orientation
    q.x, q.y, q.z, q.w = (float(v) for v in matrix_to_quat(X_BO[:3, :3]))
    request.n_hander, request.k_hander, request.seed = n, k, seed
    request.target_angle = math.nan
    return request


def test_compiled_kernels_are_loaded_before_the_service_is_announced(planner):
    """The first request does not pay for loading numba's cached kernels (issue 14)."""
    log = planner[0].log()
    assert "compiled kernels loaded in" in log
    assert log.index("compiled kernels loaded in") < log.index("serving /plan_handoff")


def test_plan_returns_ranked_grasps_and_publishes_them(planner, ros_node):
    node, client = planner
    response = call(ros_node, client, scene_request(), timeout=120.0)
    assert response.success, response.message
    grasps = response.result.grasps
    assert len(grasps) == 4
    assert [g.rank for g in grasps] == [1, 2, 3, 4]
    qualities = [g.q_h for g in grasps]
    assert qualities == sorted(qualities, reverse=True)
    best = grasps[0].hander
    assert best.ik_feasible and len(best.arm_joint_positions) == 6
    assert best.epsilon > 0.0 and len(best.contacts) >= 2
    q = best.pose.orientation
    assert abs(math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2) - 1.0) < 1e-9
    published = latest_ranked_grasps(ros_node)
    assert published.request_id == response.result.request_id
    assert [g.hander.cost for g in published.grasps] == [g.hander.cost for g in grasps]
    assert node.alive()


def latest_ranked_grasps(ros_node, timeout: float = 10.0) -> RankedGrasps:
    """The message on /handoff/ranked_grasps now (transient local: the last plan's)."""
    import rclpy

    received: list[RankedGrasps] = []
    qos = QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
    )
    sub = ros_node.create_subscription(RankedGrasps, "/handoff/ranked_grasps", received.append, qos)
    deadline = time.monotonic() + timeout
    while not received and time.monotonic() < deadline:
        rclpy.spin_once(ros_node, timeout_sec=0.1)
    ros_node.destroy_subscription(sub)
    assert received, "nothing on /handoff/ranked_grasps"
    return received[-1]


def test_no_grasp_found_counts_rejection_codes(planner, ros_node):
    # 64 iterations on the large box (seed 1), then restarts of 32 for the missing K
    # (issue 14), some of their chains across the box (the KG-3's antipodal restarts):
    # none of the closed candidates holds the box, so every one is rejected, by code
    node, client = planner
    request = scene_request("large_box", n=64, k=1, seed=1)
    response = call(ros_node, client, request, timeout=60.0)
    assert not response.success and not response.result.grasps
    rejected = response.result.rejected
    codes = Counter(c.rejection_code for c in rejected)
    assert codes == {RejectionCode.NO_FORCE_CLOSURE: 3, RejectionCode.CANNOT_HOLD_WEIGHT: 2}
    assert all(c.rejection_reason for c in rejected)
    assert (
        f"all {len(rejected)} candidates rejected (3 NO_FORCE_CLOSURE, 2 CANNOT_HOLD_WEIGHT)"
        in (response.message)
    ), response.message
    published = latest_ranked_grasps(ros_node)
    assert published.request_id == response.result.request_id
    assert [(c.rejection_code, c.cost) for c in published.rejected] == [
        (c.rejection_code, c.cost) for c in rejected
    ]
    assert node.alive()


def _refused(planner, ros_node, request, *needles: str) -> None:
    node, client = planner
    response = call(ros_node, client, request, timeout=60.0)
    assert not response.success
    for needle in needles:
        assert needle in response.message.lower(), response.message
    assert node.alive()


def test_unknown_object_id(planner, ros_node):
    request = scene_request()
    request.object.id = "teapot"
    _refused(planner, ros_node, request, "teapot", "cube")


def test_missing_mesh_file(planner, ros_node, tmp_path):
    request = scene_request()
    request.object.source = ObjectDescription.SOURCE_MESH_FILE
    request.object.mesh_path = str(tmp_path / "nothing.stl")
    _refused(planner, ros_node, request, "nothing.stl")


def test_empty_mesh_file(planner, ros_node, tmp_path):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    request = scene_request()
    request.object.source = ObjectDescription.SOURCE_MESH_FILE
    request.object.mesh_path = str(path)
    _refused(planner, ros_node, request, "empty.stl")


def test_non_watertight_mesh_file_is_repaired_and_the_repair_named(planner, ros_node, tmp_path):
    # Issue 11: an open mesh is no longer refused but repaired, and the answer says how.
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    path = tmp_path / "open_box.stl"
    open_box.export(path)
    request = scene_request()
    request.object.source = ObjectDescription.SOURCE_MESH_FILE
    request.object.mesh_path = str(path)
    node, client = planner
    response = call(ros_node, client, request, timeout=60.0)
    assert "mesh repaired: holes filled (1 holes closed by 4 faces)" in response.message
    assert response.success, response.message
    assert node.alive()


def test_mesh_wider_than_both_grippers_is_refused(planner, ros_node, tmp_path):
    path = tmp_path / "crate.stl"
    trimesh.creation.box((0.4, 0.4, 0.4)).export(path)
    request = scene_request()
    request.object.source = ObjectDescription.SOURCE_MESH_FILE
    request.object.mesh_path = str(path)
    _refused(planner, ros_node, request, "cannot be grasped", "hander kg3", "receiver kg3")


def test_nan_quaternion(planner, ros_node):
    request = scene_request()
    request.object.pose.pose.orientation.x = float("nan")
    _refused(planner, ros_node, request, "nan")


def test_non_normalized_quaternion(planner, ros_node):
    request = scene_request()
    request.object.pose.pose.orientation.w = 2.0
    _refused(planner, ros_node, request, "normalized")


def test_object_out_of_reach(planner, ros_node):
    request = scene_request()
    request.object.pose.pose.position.x = 3.0
    _refused(planner, ros_node, request, "reach")


@pytest.mark.parametrize(
    ("n", "k", "needle"),
    [(-5, 3, "n_hander"), (10, 20, "k_hander"), (100, -1, "k_hander")],
)
def test_parameters_out_of_range(planner, ros_node, n, k, needle):
    request = scene_request(n=n, k=k)
    _refused(planner, ros_node, request, needle)


def test_negative_weight_parameter_is_refused(planner, ros_node):
    node, _ = planner
    client = ros_node.create_client(SetParameters, "/hander_grasp_planner/set_parameters")
    wait_for_service(ros_node, client, 10.0, node)
    request = SetParameters.Request(
        parameters=[Parameter("k_d", Parameter.Type.DOUBLE, -1.0).to_parameter_msg()]
    )
    response = call(ros_node, client, request, timeout=10.0)
    assert not response.results[0].successful
    assert node.alive()


def test_still_serving_after_bad_input(planner, ros_node):
    _, client = planner
    response = call(ros_node, client, scene_request("sphere", n=2000, k=2), timeout=120.0)
    assert response.success, response.message
    assert len(response.result.grasps) == 2
    assert np.isfinite(response.result.grasps[0].hander.cost)
