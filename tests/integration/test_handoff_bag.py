"""The whole handoff executed through the graph, recorded, asserted on the bag (issue 9).

One goal to /execute_handoff on the whole graph with the executive (recorder, both grasp
planners, arm_motion_planner, jaco_sim_driver, handoff_executive). The bag, decoded with
the schemas stored in it, must show the goal SUCCEEDED (the action's status topic), the
object on the table, lifted above it, at the handoff pose, then resting at the final
pose (/handoff/object_pose), its height never under the table top between lift-off and
placing, the receiver's trajectories starting after the hander's carry ended, and no
contact between the robots (/handoff/contact_events).

On the same graph, after that goal: bad goals are refused with a reason (and the
executive keeps serving), a second goal while one runs is rejected, and a goal
cancelled while the hander moves ends CANCELED with both arms standing still.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("handoff_msgs")

from support import GoalSender, node_logs, running_graph, wait_future

from handoff_bringup.handoff_demo import Outcome, format_phases, format_result
from handoff_bringup.specs import GraphOptions
from handoff_core.bag.reader import DecodedMessage, decode_bag
from handoff_core.markers import HANDOFF_POSE_NAMESPACE, PLACEMENT_NAMESPACE
from handoff_core.scene import load_scene
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import SimMonitor
from handoff_ros import graph as names
from handoff_ros.graph import HANDOFF_NODES

# the core's tested handoff (tests/core/test_execution.py): the cube, n = 20,000, seed 1
GOAL = {"n_hander": 20_000, "k_hander": 6, "n_receiver": 20_000, "k_receiver": 6, "seed": 1}
OBJECT_POSE = "/handoff/object_pose"
FEEDBACK = "/execute_handoff/_action/feedback"
STATUS = "/execute_handoff/_action/status"
CONTACTS = "/handoff/contact_events"
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
REQUEST_RECEIVED = 1


@dataclass
class Cancelled:
    """A goal cancelled while the hander moved: its status, the seconds from the cancel
    request to the goal's end, and the arms' joints twice after it, 0.5 s apart."""

    status: int
    seconds: float
    joints: list[dict[str, list[float]]] = field(default_factory=list)


@dataclass
class Run:
    outcome: Outcome
    bag: Path
    logs: str
    messages: list[DecodedMessage]
    end_ns: int  # wall clock when the first goal ended: later messages are the other goals'
    refusals: dict[str, Outcome]
    concurrent: Outcome | None
    cancelled: Cancelled | None

    def on(self, topic: str) -> list[DecodedMessage]:
        return [m for m in self.messages if m.topic == topic and m.log_time_ns <= self.end_ns]

    def heights(self) -> tuple[np.ndarray, np.ndarray]:
        """(log time [s], object z [m]) of every recorded object pose."""
        poses = self.on(OBJECT_POSE)
        t = np.array([m.log_time_ns * 1e-9 for m in poses])
        z = np.array([m.message.pose.position.z for m in poses])
        return t, z

    def feedback_time(self, phase: str, starts: str) -> float:
        """Log time [s] of the first feedback of `phase` whose text starts with `starts`."""
        for m in self.on(FEEDBACK):
            fb = m.message.feedback
            if fb.phase == phase and fb.text.startswith(starts):
                return m.log_time_ns * 1e-9
        raise AssertionError(f"no feedback {phase!r}: {starts!r} in the bag")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    out = tmp_path_factory.mktemp("handoff")
    options = GraphOptions(
        nodes=HANDOFF_NODES,
        bag_dir=out,
        bag_name="handoff",
        ready_timeout=240.0,
        parameters={"jaco_sim_driver": {"real_time": "false", "lockstep": "true"}},
    )
    with running_graph(options) as (graph, client):
        sender = GoalSender(client)  # one action client for every goal (support.GoalSender)
        outcome = sender.send(goal_of("cube"), timeout=900.0)
        time.sleep(1.0)  # the goal's last messages (its final status) reach the recorder
        end_ns = time.time_ns()
        refusals = {
            "unknown object": sender.send(goal_of("no_such_object"), timeout=60.0),
            "mesh outside the roots": sender.send(
                goal_of("", mesh_path="/etc/passwd"), timeout=60.0
            ),
            "k_hander out of range": sender.send(goal_of("cube", k_hander=10**6), 60.0),
        }
        concurrent, cancelled = cancel_while_moving(client, sender)
        time.sleep(1.0)  # let the recorder receive the last messages before it stops
        logs = node_logs(graph)
    assert graph.bag_path is not None
    exits = {e.label: e for e in graph.exits}
    assert all(e.expected for e in exits.values()), "\n".join(e.describe() for e in exits.values())
    messages = list(decode_bag(graph.bag_path))
    return Run(outcome, graph.bag_path, logs, messages, end_ns, refusals, concurrent, cancelled)


def goal_of(object_id: str, mesh_path: str = "", **overrides) -> ExecuteHandoff.Goal:
    goal = ExecuteHandoff.Goal(**{**GOAL, **overrides})
    goal.object = ObjectDescription(id=object_id)
    if mesh_path:
        goal.object.source = ObjectDescription.SOURCE_MESH_FILE
        goal.object.mesh_path = mesh_path
    goal.object.pose.pose.orientation.w = 0.0
    return goal


def cancel_while_moving(client, sender: GoalSender) -> tuple[Outcome | None, Cancelled | None]:
    """Send the cube goal again, try a second goal meanwhile, and cancel the first one
    while the hander approaches; then read the arms twice from the simulator."""
    moving = threading.Event()

    def on_feedback(msg) -> None:
        if msg.feedback.phase == "hander_grasp":
            moving.set()

    future = sender.action.send_goal_async(goal_of("cube"), feedback_callback=on_feedback)
    handle = wait_future(future, 30.0, "goal response")
    assert handle.accepted
    concurrent = sender.send(goal_of("cube"), timeout=30.0)
    assert moving.wait(300.0), "the goal never reached the hander's grasp"
    time.sleep(1.5)  # planning the pick and starting the approach
    t0 = time.monotonic()
    wait_future(handle.cancel_goal_async(), 10.0, "cancel response")
    answer = wait_future(handle.get_result_async(), 60.0, "result")
    cancelled = Cancelled(answer.status, time.monotonic() - t0)
    for _ in range(2):
        response = client.call(SimMonitor, names.SIM_MONITOR, SimMonitor.Request(), 10.0)
        cancelled.joints.append({a.arm: list(a.positions) for a in response.arms})
        time.sleep(0.5)
    return concurrent, cancelled


def test_the_handoff_succeeds(run: Run):
    result = run.outcome.result
    assert result is not None, run.logs[-5000:]
    assert result.success, f"{format_result(result)}\n{format_phases(result)}\n{run.logs[-8000:]}"
    assert [p.phase for p in result.phases] == [
        "hander_grasp",
        "carry",
        "receiver_grasp",
        "release_retreat",
        "place",
    ]
    assert result.final_position_error < 0.02


def test_the_bag_shows_the_goal_succeeded(run: Run):
    statuses = [s.status for m in run.on(STATUS) for s in m.message.status_list]
    assert STATUS_SUCCEEDED in statuses, statuses


def test_the_object_goes_from_the_table_to_the_handoff_pose_to_the_final_pose(run: Run):
    scene = load_scene()
    _, z = run.heights()
    assert len(z) > 100, "too few object poses recorded"
    poses = run.on(OBJECT_POSE)
    p = np.array(
        [
            [m.message.pose.position.x, m.message.pose.position.y, z_]
            for m, z_ in zip(poses, z, strict=True)
        ]
    )
    assert poses[0].message.header.frame_id == "world"
    z_rest = z[0]
    assert abs(z_rest - z[:10].mean()) < 1e-3  # resting on the table at the start
    lifted = np.nonzero(z > z_rest + 0.05)[0]
    assert lifted.size, f"the object never rose 5 cm above its rest height {z_rest:.3f} m"
    presented = run.outcome.result.handoff_object_pose.pose.position  # placement's choice
    handoff = np.array([presented.x, presented.y, presented.z])
    near_handoff = np.linalg.norm(p - handoff, axis=1) < 0.03
    assert near_handoff.any(), "the object never came within 3 cm of the handoff pose"
    final = scene.X_WO_final[:3, 3]
    assert np.linalg.norm(p[-1, :2] - final[:2]) < 0.02, p[-1]
    # in order: table, lifted, at the handoff pose, at the final pose
    i_handoff = int(np.argmax(near_handoff))
    assert lifted[0] < i_handoff


def test_the_chosen_handoff_pose_is_drawn_on_the_markers_topic(run: Run):
    result = run.outcome.result
    assert result.handoff_pose_score > 0.0  # the executive's placement "optimize"
    drawn = [
        marker
        for m in run.on("/" + names.MARKERS)
        for marker in m.message.markers
        if marker.ns == HANDOFF_POSE_NAMESPACE and marker.action == marker.ADD
    ]
    assert drawn, "no handoff pose on /handoff/markers"
    p, q = drawn[-1].pose.position, result.handoff_object_pose.pose.position
    assert drawn[-1].header.frame_id == "world"
    assert np.allclose([p.x, p.y, p.z], [q.x, q.y, q.z], atol=1e-6)
    assert any(
        marker.ns == PLACEMENT_NAMESPACE
        for m in run.on("/" + names.MARKERS)
        for marker in m.message.markers
    )


def test_the_object_stays_above_the_table_between_lift_off_and_place(run: Run):
    table_top = load_scene().table.top_height
    t, z = run.heights()
    lift_off = run.feedback_time("carry", "started")
    place = run.feedback_time("place", "started")
    airborne = (t > lift_off) & (t < place)
    assert airborne.sum() > 10
    assert z[airborne].min() > table_top, z[airborne].min()


def test_receiver_moves_only_after_the_hander_carry_ended(run: Run):
    carry_done = run.feedback_time("carry", "done")
    requests = [
        m
        for m in run.on("/receiver/execute_trajectory/_service_event")
        if m.message.info.event_type == REQUEST_RECEIVED
    ]
    assert requests, "no receiver trajectory recorded"
    assert min(m.log_time_ns * 1e-9 for m in requests) > carry_done


def test_no_contact_between_the_robots(run: Run):
    began = [m for m in run.on(CONTACTS) if m.message.begin]
    assert not began, [m.message.pairs for m in began]
    result = run.outcome.result
    assert all(p.robot_contact_steps == 0 for p in result.phases)
    assert min(p.min_robot_distance for p in result.phases) > 0.0


def test_bad_goals_are_refused_with_a_reason(run: Run):
    for case, outcome in run.refusals.items():
        assert outcome.accepted, case
        assert outcome.status == STATUS_ABORTED, case
        result = outcome.result
        assert not result.success and not result.phases, case
        assert result.message.startswith("refused: "), (case, result.message)
        assert "internal error" not in result.message, (case, result.message)


def test_a_second_goal_while_one_runs_is_rejected(run: Run):
    assert run.concurrent is not None and not run.concurrent.accepted


def test_a_cancelled_goal_ends_cancelled_with_both_arms_still(run: Run):
    c = run.cancelled
    assert c is not None and c.status == STATUS_CANCELED, c
    first, second = c.joints
    for arm in ("hander", "receiver"):
        moved = max(abs(a - b) for a, b in zip(first[arm], second[arm], strict=True))
        assert moved < 1e-3, (arm, moved)
    assert math.isfinite(c.seconds)
    print(f"cancel: the goal ended CANCELED {c.seconds:.2f} s after the cancel request")
