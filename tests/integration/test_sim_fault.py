"""The simulator killed mid-trajectory (issue 12, faults).

The whole graph with the executive, jaco_sim_driver under the bring-up's respawn, in
lockstep (the world stands still between commands, so the object settles where it does in
the soak and the goal's plan is the same every run) and in real time (a trajectory takes
its duration of wall time, long enough to be killed in). A goal to /execute_handoff;
once the driver has received the hander's first trajectory (/hander/execute_trajectory's
request event) and while the arm runs it, the driver is killed with SIGKILL. The goal
must end ABORTED within the executive's port timeout (its `service_timeout` plus SLOWDOWN
wall seconds per simulated second of the trajectory) with a reason naming the driver and
the service. The bring-up starts the driver again; the next goal is served by it (the
scene reset, the hander's trajectories answered) and ends with a physical outcome, not a
communication error, with the same planner and executive processes (same PIDs).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("handoff_msgs")

from service_msgs.msg import ServiceEventInfo
from support import GoalSender, node_logs, running_graph

from handoff_bringup.client import CallError
from handoff_bringup.handoff_demo import format_phases, format_result
from handoff_bringup.specs import GraphOptions
from handoff_bringup.supervisor import wait_until
from handoff_core.execution.codes import HandoffFailure
from handoff_executive.driver_port import SLOWDOWN
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import ExecuteTrajectory, SimMonitor
from handoff_ros import graph as names
from handoff_ros.graph import EXECUTIVE, HANDER, HANDOFF_NODES, MOTION, RECEIVER, SIM

SERVICE_TIMEOUT = 60.0
"""The executive's `service_timeout` in this test [s] (its default is 120 s). The port
gives up earlier, once DDS notices that the killed driver left the graph (Fast DDS: the
end of its participant's 20 s lease; `handoff_ros.calls.LOST_AFTER`)."""
GOAL = {"n_hander": 1500, "k_hander": 2, "n_receiver": 1500, "k_receiver": 2}
"""A small search: with seed 1 the small cylinder's handoff approaches, closes and lifts in
physics and fails there, cheaply (HANDER_GRASP_FAILED; tests/soak/test_execution_soak.py's
goal 1). Should a change of the planners make a seed's goal end before any arm motion,
the next of SEEDS is tried."""
OBJECT = "small_cylinder"
SEEDS = (1, 5, 9)
WAIT = 120.0  # s: a condition not met by then fails the test
STATUS_SUCCEEDED, STATUS_ABORTED = 4, 6
COMMUNICATION = ("no answer within", "not available", "left the graph", "internal error")
"""Texts of a communication failure (the port's and the executive's messages)."""


def goal(seed: int) -> ExecuteHandoff.Goal:
    out = ExecuteHandoff.Goal(**GOAL, seed=seed)
    out.object = ObjectDescription(id=OBJECT)
    out.object.pose.pose.orientation.w = 0.0  # unset: at rest on the table
    return out


class TrajectoryEvents:
    """The hander's /execute_trajectory service events: requests received, responses sent."""

    def __init__(self, client) -> None:
        self.requests: list[float] = []  # durations [s] of the trajectories received
        self.responses = 0
        self.received = threading.Event()
        client.node.create_subscription(
            ExecuteTrajectory.Event,
            names.execute_trajectory(names.HANDER_ARM) + "/_service_event",
            self._on_event,
            names.SERVICE_EVENT_QOS,
        )

    def _on_event(self, event) -> None:
        if event.info.event_type == ServiceEventInfo.REQUEST_RECEIVED:
            points = event.request[0].trajectory.points if event.request else []
            t = points[-1].time_from_start if points else None
            self.requests.append(t.sec + 1e-9 * t.nanosec if t is not None else 0.0)
            self.received.set()
        elif event.info.event_type == ServiceEventInfo.RESPONSE_SENT:
            self.responses += 1


def test_simulator_killed_mid_trajectory(tmp_path: Path):
    options = GraphOptions(
        nodes=HANDOFF_NODES,
        record=False,
        bag_dir=tmp_path,
        ready_timeout=240.0,
        respawn=(SIM,),
        parameters={
            SIM: {"real_time": "true", "lockstep": "true"},
            EXECUTIVE: {"service_timeout": str(SERVICE_TIMEOUT)},
        },
    )
    with running_graph(options) as (graph, client):
        keep = (HANDER, RECEIVER, MOTION, EXECUTIVE)
        pids = {label: graph.supervisor.child(label).pid for label in keep}
        events = TrajectoryEvents(client)
        sender = GoalSender(client)
        outcome: dict = {}
        for seed in SEEDS:  # the first goal that moves the hander's arm
            runner = threading.Thread(
                target=lambda seed=seed: outcome.update(first=sender.send(goal(seed), 600.0))
            )
            runner.start()
            moving = wait_until(
                lambda r=runner: events.received.is_set() or not r.is_alive(), 300.0
            )
            if events.received.is_set():
                break
            assert moving, "the goal neither moved the arm nor ended\n" + node_logs(graph)[-6000:]
        assert events.received.is_set(), "no hander trajectory\n" + node_logs(graph)[-6000:]
        time.sleep(0.3)  # the arm is moving
        assert events.responses == 0, "the trajectory was over before the kill"
        killed_at = time.monotonic()
        graph.supervisor.kill(SIM)
        duration = events.requests[0]
        bound = SERVICE_TIMEOUT + SLOWDOWN * duration + 10.0  # + the message's way back
        runner.join(bound)
        waited = time.monotonic() - killed_at
        assert not runner.is_alive(), f"the goal did not end {bound:.0f} s after the kill"
        first = outcome["first"]
        print(
            f"simulator killed mid-trajectory ({duration:.1f} s long): the goal ended "
            f"{waited:.1f} s later: {first.result.message}"
        )
        assert first.status == STATUS_ABORTED, first.status
        assert not first.result.success
        message = first.result.message
        assert SIM in message and "/hander/execute_trajectory" in message, message
        # it stopped in the hander's grasp (its first motion), recorded up to the kill
        assert first.result.failed_phase == "hander_grasp", first.result.failed_phase
        assert [p.phase for p in first.result.phases] == ["hander_grasp"]
        assert not first.result.phases[0].success and SIM in first.result.phases[0].message
        # the bring-up starts the driver again (launch's respawn)
        assert wait_until(lambda: bool(graph.check()) or graph.respawned == [SIM], WAIT)
        assert graph.respawned == [SIM], node_logs(graph)[-6000:]
        served = None
        for _ in range(12):  # the dead driver's endpoints linger until their DDS lease ends
            try:
                served = client.call(SimMonitor, names.SIM_MONITOR, SimMonitor.Request(), 5.0)
                break
            except CallError:
                pass
        assert served is not None and served.success, node_logs(graph)[-6000:]
        time.sleep(2.0)  # the executive discovers the new driver too
        responses = events.responses
        second = sender.send(goal(seed), timeout=900.0)
        result = second.result
        assert result is not None, node_logs(graph)[-6000:]
        summary = f"{format_result(result)}\n{format_phases(result)}"
        assert not any(text in result.message for text in COMMUNICATION), summary
        assert events.responses > responses, "the new driver executed no hander trajectory"
        if second.status != STATUS_SUCCEEDED:
            assert second.status == STATUS_ABORTED and result.phases, summary
            assert HandoffFailure(result.failure.code) != HandoffFailure.NONE, summary
        assert {label: graph.supervisor.child(label).pid for label in keep} == pids
        print(f"after the driver's restart: {format_result(result)}")


def test_a_pending_call_whose_server_leaves_the_graph_fails_at_once(ros_node):
    """`handoff_ros.calls.call_service` gives up on a pending call LOST_AFTER s after its
    service lost its server, long before the call's timeout, naming the service. The
    server here is a service of a node nobody spins (it never answers), removed from the
    graph while the call waits (a killed driver leaves it once its DDS lease ends)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from handoff_core.errors import HandoffError
    from handoff_ros.calls import LOST_AFTER, call_service

    name = f"/lost_server_test_{id(ros_node)}"
    server = rclpy.create_node("never_answers")  # never spun: it never answers
    service = server.create_service(Trigger, name, lambda _req, res: res)
    client = ros_node.create_client(Trigger, name)
    executor = SingleThreadedExecutor()
    executor.add_node(ros_node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    remover = threading.Timer(1.0, lambda: server.destroy_service(service))
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        remover.start()
        start = time.monotonic()
        with pytest.raises(HandoffError, match="left the graph") as error:
            call_service(client, Trigger.Request(), 30.0, name)
        seconds = time.monotonic() - start
        assert name in str(error.value)
        assert 1.0 + LOST_AFTER <= seconds < 10.0, seconds
    finally:
        remover.cancel()
        executor.shutdown()
        spinner.join(5.0)
        ros_node.destroy_client(client)
        server.destroy_node()
