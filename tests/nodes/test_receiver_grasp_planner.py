"""Algorithm 1 over DDS: hander and receiver planners in separate processes."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from test_hander_grasp_planner import latest_ranked_grasps, planner_process, scene_request

from conftest import NodeProcess, call, wait_for_service
from handoff_core.algorithm1 import plan_handoff
from handoff_core.gws import GwsParams
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import HanderParams, ReceiverParams
from handoff_core.quality import normalized_quality
from handoff_core.receiver_planner import ReceiverPlanner
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose
from handoff_msgs.msg import RejectionCode
from handoff_msgs.srv import EvaluateReceiverGrasps, PlanHandoff

N_HANDER, N_RECEIVER = 6000, 4000


@pytest.fixture(scope="module")
def graph(tmp_path_factory, ros_node):
    log_dir = tmp_path_factory.mktemp("pairs")
    receiver = planner_process("receiver_grasp_planner", log_dir)
    hander = planner_process("hander_grasp_planner", log_dir, "-p", "receiver_timeout:=60.0")
    plan_client = ros_node.create_client(PlanHandoff, "/plan_handoff")
    eval_client = ros_node.create_client(EvaluateReceiverGrasps, "/evaluate_receiver_grasps")
    wait_for_service(ros_node, plan_client, 60.0, hander)
    wait_for_service(ros_node, eval_client, 60.0, receiver)
    yield hander, receiver, plan_client, eval_client
    hander.stop()
    receiver.stop()


def pairs_request(object_id: str = "small_cylinder", k_h: int = 3, k_r: int = 3):
    request = scene_request(object_id, n=N_HANDER, k=k_h)
    request.evaluate_pairs = True
    request.n_receiver, request.k_receiver = N_RECEIVER, k_r
    return request


def test_algorithm1_over_dds(graph, ros_node):
    hander, receiver, plan_client, _ = graph
    response = call(ros_node, plan_client, pairs_request(), timeout=180.0)
    assert response.success, response.message + hander.log()[-2000:]
    result = response.result
    assert result.pairs_evaluated
    assert len(result.grasps) == 3
    q_p = [g.q_p for g in result.grasps]
    assert q_p == sorted(q_p, reverse=True)
    # at this small n_r a hander grasp may get fewer than K_r (or no) force-closure receivers
    assert any(len(g.receivers) == 3 for g in result.grasps)
    for g in result.grasps:
        assert len(g.receivers) <= 3
        if not g.receivers:
            continue
        assert g.q_p == pytest.approx((g.q_r + g.q_h) / 2)  # eq 3.10
        mean = np.mean([r.pair_quality for r in g.receivers])
        assert g.q_r == pytest.approx(mean)  # eq 3.9 over the receivers found
        for r in g.receivers:
            q = r.receiver.pose.orientation
            assert abs(math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2) - 1) < 1e-9
            assert r.receiver.gripper == "kg3"
    assert hander.alive() and receiver.alive()


def cube_receiver_request(ros_node, plan_client) -> EvaluateReceiverGrasps.Request:
    """A receiver request for the best hander grasp of the cube (n_r = 2000, K_r = 2)."""
    hander_plan = call(ros_node, plan_client, scene_request("cube", n=N_HANDER, k=1), 120.0)
    assert hander_plan.success, hander_plan.message
    request = EvaluateReceiverGrasps.Request()
    request.object = scene_request("cube").object
    request.hander_grasp = hander_plan.result.grasps[0].hander
    request.n_receiver, request.k_receiver, request.seed = 2000, 2, 0
    request.target_angle = math.nan
    return request


def test_rejected_candidates_with_codes_over_dds(graph, ros_node):
    """/plan_handoff with pairs: rejected hander and receiver candidates, with their codes,
    in the response and on /handoff/ranked_grasps, as the in-process plan has them."""
    hander, receiver, plan_client, _ = graph
    request = scene_request("cube", n=3000, k=3)  # seed 3
    request.evaluate_pairs = True
    request.n_receiver, request.k_receiver = 2000, 2
    response = call(ros_node, plan_client, request, timeout=180.0)
    assert response.success, response.message + hander.log()[-2000:]
    result = response.result
    published = latest_ranked_grasps(ros_node)
    assert published.request_id == result.request_id

    # the same plan in this process: the node's pair step is the core's (seeds, GWS)
    scene = load_scene()
    obj = load_object("cube")
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
    local = plan_handoff(
        HanderPlanner.from_scene(scene, "hander"),
        ReceiverPlanner.from_scene(scene),
        obj,
        X_BO,
        HanderParams(n_iterations=3000, k=3, seed=3),
        ReceiverParams(n_iterations=2000, k=2, seed=3, target_angle=scene.target_angle()),
    )
    for msg in (result, published):
        hander_codes = [(c.rejection_code, c.cost) for c in msg.rejected]
        assert hander_codes == [(int(r.rejection_code), r.cost) for r in local.rejected]
        assert hander_codes and all(code != RejectionCode.NONE for code, _ in hander_codes)
        assert all(c.rejection_reason for c in msg.rejected)
        assert [g.hander.cost for g in msg.grasps] == [g.hander.cost for g in local.grasps]
        # the hander grasp reaches the receiver as a quaternion: costs agree to rounding
        receiver_codes = [[c.rejection_code for c in g.rejected_receivers] for g in msg.grasps]
        assert receiver_codes == [
            [int(r.rejection_code) for r in g.rejected_receivers] for g in local.grasps
        ]
        for g, mine in zip(msg.grasps, local.grasps, strict=True):
            costs = [c.cost for c in g.rejected_receivers]
            assert costs == pytest.approx([r.cost for r in mine.rejected_receivers], rel=1e-9)
        assert any(receiver_codes), "some receiving candidates are rejected at this small n"
        for g in msg.grasps:
            assert g.receivers_code == RejectionCode.NONE and not g.receivers_reason
            assert all(
                c.rejection_code
                in (RejectionCode.COLLISION_WITH_HANDER, RejectionCode.NO_FORCE_CLOSURE)
                and c.rejection_reason
                and c.gripper == "kg3"
                for c in g.rejected_receivers
            )
            assert all(r.receiver.rejection_code == RejectionCode.NONE for r in g.receivers)
        assert [g.q_p for g in msg.grasps] == pytest.approx([g.Q_p for g in local.grasps])
    assert hander.alive() and receiver.alive()


def test_receiver_takes_the_gws_parameters_from_the_request(graph, ros_node):
    """Q_r on the hander's quality scale: the request's gws_mu, not the node parameter."""
    _, receiver, plan_client, eval_client = graph
    request = cube_receiver_request(ros_node, plan_client)
    qualities = {}
    for mu in (0.0, 1.0):  # 0: the node's parameter (0.5)
        request.gws_mu, request.gws_cone_edges = mu, 6 if mu else 0
        response = call(ros_node, eval_client, request, timeout=60.0)
        assert response.success, response.message
        assert response.pairs
        gws = GwsParams(mu=mu or 0.5, cone_edges=6 if mu else 8)
        for pair in response.pairs:
            r = pair.receiver
            assert r.quality == pytest.approx(normalized_quality(r.epsilon, r.volume, gws))
        qualities[mu] = [p.receiver.quality for p in response.pairs]
    assert qualities[0.0] != qualities[1.0]
    request.gws_mu = 20.0  # beyond the core range: refused, naming the field
    response = call(ros_node, eval_client, request, timeout=60.0)
    assert not response.success and "gws_mu" in response.message
    assert receiver.alive()


def test_receiver_refuses_nan_hander_pose(graph, ros_node):
    _, receiver, plan_client, eval_client = graph
    request = cube_receiver_request(ros_node, plan_client)
    request.hander_grasp.pose.position.x = float("nan")
    response = call(ros_node, eval_client, request, timeout=60.0)
    assert not response.success and "nan" in response.message.lower()
    assert receiver.alive()


def test_receiver_refuses_unknown_gripper(graph, ros_node):
    _, receiver, plan_client, eval_client = graph
    request = cube_receiver_request(ros_node, plan_client)
    request.hander_grasp.gripper = "robotiq_9000"
    response = call(ros_node, eval_client, request, timeout=60.0)
    assert not response.success and "robotiq_9000" in response.message
    assert receiver.alive()


def test_receiver_stopped_mid_request_fails_within_timeout(tmp_path, ros_node):
    """A receiver killed while evaluating: /plan_handoff answers within the timeout."""
    receiver = NodeProcess(
        "receiver_grasp_planner",
        "receiver_grasp_planner",
        ["--ros-args", "-r", "__ns:=/slow", "--params-file", "config/receiver_grasp_planner.yaml"],
        tmp_path,
    )
    hander = NodeProcess(
        "hander_grasp_planner",
        "hander_grasp_planner",
        [
            "--ros-args",
            "-r",
            "__ns:=/faulty",
            "-r",
            "/plan_handoff:=/faulty/plan_handoff",
            "--params-file",
            "config/hander_grasp_planner.yaml",
            "-p",
            "receiver_services:=['/slow/evaluate_receiver_grasps']",
            "-p",
            "receiver_timeout:=8.0",
        ],
        tmp_path,
    )
    try:
        plan_client = ros_node.create_client(PlanHandoff, "/faulty/plan_handoff")
        eval_client = ros_node.create_client(
            EvaluateReceiverGrasps, "/slow/evaluate_receiver_grasps"
        )
        wait_for_service(ros_node, plan_client, 60.0, hander)
        wait_for_service(ros_node, eval_client, 60.0, receiver)
        # a short plan first: the hander itself has discovered the receiver (our client
        # seeing the service says nothing of the hander's process, which waits 2 s)
        warm = call(ros_node, plan_client, pairs_request("cube", k_h=1, k_r=1), timeout=120.0)
        assert warm.success, warm.message
        started = receiver.log().count("n_r=")  # the warm plan's evaluation
        request = pairs_request("cube", k_h=2, k_r=2)
        request.n_receiver = 2_000_000  # long enough to be killed while evaluating
        future = plan_client.call_async(request)
        deadline = time.monotonic() + 60.0
        import rclpy

        while receiver.log().count("n_r=") <= started and time.monotonic() < deadline:
            rclpy.spin_once(ros_node, timeout_sec=0.2)
        receiver.stop()
        killed = time.monotonic()
        rclpy.spin_until_future_complete(ros_node, future, timeout_sec=30.0)
        assert future.done(), "no answer after the receiver was stopped"
        waited = time.monotonic() - killed
        response = future.result()
        assert not response.success
        assert "receiver" in response.message and "8.0 s" in response.message
        assert waited < 8.0 + 5.0
        assert hander.alive()
    finally:
        hander.stop()
        receiver.stop()
