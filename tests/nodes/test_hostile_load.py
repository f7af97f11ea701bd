"""hander_grasp_planner under load over real DDS: deadlines stop the annealing and say what was
found; 20 requests in flight from 20 clients are each answered (served, busy with a queue
position, or refused at their deadline), none dropped or hung; the node serves afterwards."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from nodes.test_hander_grasp_planner import planner_process, scene_request
from rclpy.executors import MultiThreadedExecutor

from conftest import call, wait_for_service
from handoff_msgs.srv import PlanHandoff

N_CLIENTS = 20
MAX_QUEUE = 4


@pytest.fixture(scope="module")
def graph(tmp_path_factory, ros_node):
    log_dir = tmp_path_factory.mktemp("load")
    receiver = planner_process("receiver_grasp_planner", log_dir)
    hander = planner_process("hander_grasp_planner", log_dir, "-p", f"max_queue:={MAX_QUEUE}")
    client = ros_node.create_client(PlanHandoff, "/plan_handoff")
    wait_for_service(ros_node, client, 60.0, hander)
    yield hander, receiver, client
    hander.stop()
    receiver.stop()


def test_deadline_stops_the_hander_annealing_and_names_what_was_found(graph, ros_node):
    hander, _, client = graph
    request = scene_request(n=10_000_000, k=4)  # minutes of annealing
    request.deadline = 2.0
    response = call(ros_node, client, request, timeout=30.0)
    assert not response.success and "internal error" not in response.message
    assert "deadline of 2 s passed" in response.message
    assert "during annealing" in response.message and "best cost" in response.message
    assert hander.alive()
    again = call(ros_node, client, scene_request(n=3000, k=2), timeout=60.0)
    assert again.success, again.message


def test_deadline_during_the_receivers_returns_the_hander_grasps(graph, ros_node):
    hander, receiver, client = graph
    request = scene_request(n=3000, k=2)
    request.evaluate_pairs = True
    request.n_receiver = 10_000_000  # each receiver run would take minutes
    request.k_receiver = 2
    request.deadline = 6.0
    response = call(ros_node, client, request, timeout=60.0)
    assert not response.success and "internal error" not in response.message
    assert "during receivers" in response.message, response.message
    assert "hander grasps found" in response.message and "0 of 2 receiver" in response.message
    assert len(response.result.grasps) == 2 and not response.result.pairs_evaluated
    # The receivers stopped at the hander's deadline too: a plan with pairs is served next.
    request = scene_request(n=3000, k=2)
    request.evaluate_pairs, request.n_receiver, request.k_receiver = True, 3000, 2
    again = call(ros_node, client, request, timeout=90.0)
    assert again.success, again.message
    assert hander.alive() and receiver.alive()


def test_twenty_clients_in_flight_are_each_answered(graph, ros_node):
    hander, _, _ = graph
    nodes = [rclpy.create_node(f"load_client_{i}") for i in range(N_CLIENTS)]
    clients = [n.create_client(PlanHandoff, "/plan_handoff") for n in nodes]
    executor = MultiThreadedExecutor(num_threads=4)
    for n in nodes:
        executor.add_node(n)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        for c in clients:
            assert c.wait_for_service(timeout_sec=20.0)
        # wait_for_service sees the server; the server may not yet have matched each client's
        # response reader, and rmw_fastrtps sends (and loses) a response to an unmatched
        # reader: let discovery settle both ways before the burst.
        time.sleep(2.0)
        futures = []
        for i, c in enumerate(clients):
            request = scene_request(n=4000, k=2, seed=i)
            request.deadline = 45.0
            futures.append(c.call_async(request))
        end = time.monotonic() + 120.0
        while time.monotonic() < end and not all(f.done() for f in futures):
            time.sleep(0.1)
        responses = [f.result() for f in futures if f.done()]
        assert len(responses) == N_CLIENTS, f"{N_CLIENTS - len(responses)} requests unanswered"
        served = [r for r in responses if r.success]
        busy = [r for r in responses if r.busy]
        late = [r for r in responses if not r.success and not r.busy]
        print(
            f"\n{N_CLIENTS} requests in flight: {len(served)} served, {len(busy)} busy "
            f"(positions {sorted(r.queue_position for r in busy)}), {len(late)} at their deadline"
        )
        assert len(served) >= 1 + MAX_QUEUE
        # A refusal by a generic exception handler would be a missing validation.
        assert not [r.message for r in responses if "internal error" in r.message]
        assert all("deadline" in r.message for r in late), [r.message for r in late]
        for r in busy:
            assert not r.success and r.queue_position >= MAX_QUEUE + 2 and "busy" in r.message
        assert set(range(1 + MAX_QUEUE)) <= {r.queue_position for r in served}
        assert len(served) + len(busy) + len(late) == N_CLIENTS
    finally:
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
    assert hander.alive()
    again = call(ros_node, graph[2], scene_request(n=3000, k=2), timeout=60.0)
    assert again.success and again.queue_position == 0, again.message
