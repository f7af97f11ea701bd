"""Relative names over real DDS: a hander and its receiver started under a namespace.

The hander runs in /lab1 and the receiver in /lab1/receiver_1; the hander's
receiver_services parameter names the receiver relative to its own namespace. Every
call and subscription goes through /lab1, and nothing is served at the default names.
"""

from __future__ import annotations

import time

import pytest
import rclpy
from test_hander_grasp_planner import scene_request

from conftest import NodeProcess, call, wait_for_service
from handoff_msgs.msg import RankedGrasps
from handoff_msgs.srv import PlanHandoff
from handoff_ros import graph

NAMESPACE = "/lab1"
RECEIVER_NAMESPACE = graph.join_namespace(NAMESPACE, graph.receiver_namespace(1, 2))


@pytest.fixture(scope="module")
def lab(tmp_path_factory, ros_node):
    log_dir = tmp_path_factory.mktemp("namespaces")
    receiver = NodeProcess(
        "receiver_grasp_planner",
        "receiver_grasp_planner",
        [
            "--ros-args",
            "-r",
            f"__ns:={RECEIVER_NAMESPACE}",
            "--params-file",
            "config/receiver_grasp_planner.yaml",
        ],
        log_dir,
    )
    hander = NodeProcess(
        "hander_grasp_planner",
        "hander_grasp_planner",
        [
            "--ros-args",
            "-r",
            f"__ns:={NAMESPACE}",
            "--params-file",
            "config/hander_grasp_planner.yaml",
            "-p",
            f"receiver_services:=[{graph.receiver_service(1, 2)}]",
            "-p",
            "receiver_timeout:=60.0",
        ],
        log_dir,
    )
    client = ros_node.create_client(PlanHandoff, graph.resolve(graph.PLAN_HANDOFF, NAMESPACE))
    wait_for_service(ros_node, client, 60.0, hander)
    yield hander, receiver, client
    hander.stop()
    receiver.stop()


def test_names_resolve_under_the_namespace(lab, ros_node):
    hander, receiver, _client = lab
    deadline = time.monotonic() + 30.0
    wanted = {
        f"{NAMESPACE}/plan_handoff",
        f"{NAMESPACE}/receiver_1/evaluate_receiver_grasps",
    }
    wanted_nodes = {
        ("hander_grasp_planner", NAMESPACE),
        ("receiver_grasp_planner", RECEIVER_NAMESPACE),
    }
    while time.monotonic() < deadline:
        services = {name for name, _ in ros_node.get_service_names_and_types()}
        nodes = set(ros_node.get_node_names_and_namespaces())
        if wanted <= services and wanted_nodes <= nodes:
            break
        rclpy.spin_once(ros_node, timeout_sec=0.2)
    logs = f"{hander.log()}\n{receiver.log()}"
    assert wanted <= services, f"{sorted(services)}\n{logs}"
    assert wanted_nodes <= nodes, f"{sorted(nodes)}\n{logs}"
    assert "/plan_handoff" not in services
    assert "/evaluate_receiver_grasps" not in services


def test_plan_and_ranked_grasps_under_the_namespace(lab, ros_node):
    hander, receiver, client = lab
    received: list[RankedGrasps] = []
    topic = graph.resolve(graph.RANKED_GRASPS, NAMESPACE)
    subscription = ros_node.create_subscription(
        RankedGrasps, topic, received.append, graph.RESULT_QOS
    )
    try:
        request = scene_request("cube", n=4000, k=2)
        request.evaluate_pairs = True
        request.n_receiver, request.k_receiver = 3000, 2
        response = call(ros_node, client, request, timeout=180.0)
        assert response.success, response.message + hander.log()[-3000:]
        assert response.result.pairs_evaluated
        assert all(g.receivers for g in response.result.grasps)
        # The receiver in /lab1/receiver_1 did the evaluations the hander asked for.
        assert "n_r=3000" in receiver.log(), receiver.log()
        deadline = time.monotonic() + 30.0
        while not received and time.monotonic() < deadline:
            rclpy.spin_once(ros_node, timeout_sec=0.1)
        assert received, f"nothing on {topic}"
        assert received[-1].request_id == response.result.request_id
        assert [g.rank for g in received[-1].grasps] == [g.rank for g in response.result.grasps]
    finally:
        ros_node.destroy_subscription(subscription)
