"""The full pipeline, recorded, then asserted on the bag itself (issue 4, 5a).

One run of the demo's pipeline on the whole graph (recorder, both grasp planners,
arm_motion_planner, jaco_sim_driver): reset, /plan_handoff with all of Algorithm 1,
the motion planner's trajectory for the first feasible ranked grasp, its execution,
the gripper closing, the lift. The bag is decoded with the schemas stored in it
(rosbags, no installed message package) and must show: the ranked grasps equal to the
service response, a trajectory that starts at the last recorded joint state and ends at
the chosen grasp, successful executions, and every message in causal order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("handoff_msgs")

from support import (
    FAST_PLAN,
    hander_arm,
    joint_vector,
    node_logs,
    plain,
    publish_times,
    running_graph,
    same,
)

from handoff_bringup.demo import DemoParams, Pipeline, PipelineReport, format_table
from handoff_bringup.specs import GraphOptions
from handoff_core.bag.reader import DecodedMessage, decode_bag
from handoff_core.transforms import make_pose, quat_to_matrix

ARM_TOPICS = ("/hander/joint_trajectory", "/hander/joint_states", "/hander/execution_result")
RANKED = "/handoff/ranked_grasps"
PLAN_EVENTS = "/plan_handoff/_service_event"
GRIPPER_EVENTS = "/hander/gripper_command/_service_event"
RESET_EVENTS = "/reset_scene/_service_event"
# service_msgs/msg/ServiceEventInfo event types
REQUEST_SENT, REQUEST_RECEIVED, RESPONSE_SENT, RESPONSE_RECEIVED = 0, 1, 2, 3


@dataclass
class Run:
    report: PipelineReport
    bag: Path
    logs: str
    messages: list[DecodedMessage]
    sent: dict[tuple[str, int], int]

    def on(self, topic: str) -> list[DecodedMessage]:
        return [m for m in self.messages if m.topic == topic]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    out = tmp_path_factory.mktemp("pipeline")
    options = GraphOptions(bag_dir=out, bag_name="pipeline", ready_timeout=180.0)
    with running_graph(options) as (graph, client):
        report = Pipeline(graph, client, DemoParams(**FAST_PLAN)).run()
        time.sleep(1.0)  # let the recorder receive the last messages before it stops
        logs = node_logs(graph)
    assert graph.bag_path is not None
    exits = {e.label: e for e in graph.exits}
    assert all(e.expected for e in exits.values()), "\n".join(e.describe() for e in exits.values())
    bag = graph.bag_path
    return Run(report, bag, logs, list(decode_bag(bag)), publish_times(bag))


def pose_of(pose) -> np.ndarray:
    o, p = pose.orientation, pose.position
    return make_pose(quat_to_matrix([o.x, o.y, o.z, o.w]), [p.x, p.y, p.z])


def events(run: Run, topic: str, kind: int) -> list[DecodedMessage]:
    return [m for m in run.on(topic) if m.message.info.event_type == kind]


def test_pipeline_succeeds(run: Run):
    steps = [(s.name, s.success) for s in run.report.steps]
    assert steps == [(n, True) for n in ("reset", "plan", "approach", "close", "lift")], (
        f"{run.report.failure}\n{format_table(run.report)}\n{run.logs}"
    )
    assert run.report.chosen_rank is not None
    assert run.report.exit_code == 0


def test_ranked_grasps_equal_the_service_response(run: Run):
    (ranked,) = run.on(RANKED)
    response = run.report.response
    assert response is not None and response.success
    differences = same(plain(ranked.message), plain(response.result))
    assert not differences, differences[:10]
    # The response as the recorder saw it (client introspection) carries the same plan.
    (answer,) = events(run, PLAN_EVENTS, RESPONSE_RECEIVED)
    assert same(plain(answer.message.response[0].result), plain(ranked.message)) == []
    assert ranked.message.pairs_evaluated
    assert len(ranked.message.grasps) == FAST_PLAN["k_hander"]
    assert [g.rank for g in ranked.message.grasps] == list(range(1, FAST_PLAN["k_hander"] + 1))
    assert all(g.receivers for g in ranked.message.grasps)


def test_trajectory_starts_at_last_joint_state_and_ends_at_chosen_grasp(run: Run):
    arm, _ = hander_arm()
    trajectory = run.on("/hander/joint_trajectory")[0]
    states = [m for m in run.on("/hander/joint_states") if m.log_time_ns < trajectory.log_time_ns]
    assert states, "no joint state recorded before the trajectory"
    last = states[-1].message
    traj = trajectory.message
    q_state = joint_vector(list(last.name), last.position, arm.joint_names)
    q_first = joint_vector(list(traj.joint_names), traj.points[0].positions, arm.joint_names)
    np.testing.assert_allclose(q_first, q_state, atol=2e-3)

    (ranked,) = run.on(RANKED)
    X_BO = pose_of(ranked.message.object.pose.pose)
    q_end = joint_vector(list(traj.joint_names), traj.points[-1].positions, arm.joint_names)
    X_BG = arm.fk(q_end)
    chosen = ranked.message.grasps[run.report.chosen_rank - 1]
    X_goal = X_BO @ pose_of(chosen.hander.pose)
    np.testing.assert_allclose(X_BG[:3, 3], X_goal[:3, 3], atol=2e-3)
    np.testing.assert_allclose(X_BG[:3, :3], X_goal[:3, :3], atol=2e-2)
    assert chosen.hander.ik_feasible


def test_executions_succeed(run: Run):
    results = [m.message for m in run.on("/hander/execution_result")]
    trajectories = [r for r in results if r.action == "trajectory"]
    assert len(trajectories) >= 2, [(r.action, r.success, r.message) for r in results]
    approach, lift = trajectories[0], trajectories[-1]
    assert approach.success, approach.message
    assert lift.success, lift.message
    (closed,) = events(run, GRIPPER_EVENTS, RESPONSE_RECEIVED)
    assert closed.message.response[0].success
    assert closed.message.response[0].contact_count > 0


def test_the_lift_raises_the_object(run: Run):
    """The lift is a height: /handoff/object_pose after the lift's execution result is at
    least half the lift above the object's resting height before the approach."""
    poses = run.on("/handoff/object_pose")
    assert poses, "no /handoff/object_pose in the bag"
    results = [m for m in run.on("/hander/execution_result") if m.message.action == "trajectory"]
    approach_start = run.on("/hander/joint_trajectory")[0].log_time_ns
    lifted_at = results[-1].log_time_ns
    before = [m.message.pose.position.z for m in poses if m.log_time_ns < approach_start]
    after = [m.message.pose.position.z for m in poses if m.log_time_ns > lifted_at]
    assert before and after, (len(before), len(after))
    rise = float(np.median(after[:10])) - float(np.median(before[-10:]))
    assert rise > 0.5 * DemoParams().lift, rise


def test_messages_in_causal_order(run: Run):
    """Each step's messages were sent after those of the step that caused it."""

    def sent(m: DecodedMessage) -> int:
        return run.sent[(m.topic, m.log_time_ns)]

    def first(topic: str, kind: int | None = None) -> DecodedMessage:
        found = run.on(topic) if kind is None else events(run, topic, kind)
        assert found, f"missing {topic} ({kind})"
        return found[0]

    trajectories = run.on("/hander/joint_trajectory")
    results = [m for m in run.on("/hander/execution_result") if m.message.action == "trajectory"]
    order = [
        ("reset answered", first(RESET_EVENTS, RESPONSE_RECEIVED)),
        ("plan requested", first(PLAN_EVENTS, REQUEST_SENT)),
        ("ranked grasps", first(RANKED)),
        ("plan answered", first(PLAN_EVENTS, RESPONSE_RECEIVED)),
        ("approach trajectory", trajectories[0]),
        ("approach executed", results[0]),
        ("gripper close requested", first(GRIPPER_EVENTS, REQUEST_SENT)),
        ("gripper closed", first(GRIPPER_EVENTS, RESPONSE_RECEIVED)),
        ("lift trajectory", trajectories[-1]),
        ("lift executed", results[-1]),
    ]
    times = [(name, sent(m)) for name, m in order]
    assert [t for _, t in times] == sorted(t for _, t in times), times
    # Every message was received (logged) after it was sent, and the pipeline's topics
    # were received in the order they were sent.
    assert all(sent(m) <= m.log_time_ns for m in run.messages)
    for topic in (*ARM_TOPICS, RANKED):
        stamps = [sent(m) for m in run.on(topic)]
        assert stamps == sorted(stamps), topic


def test_markers_are_recorded(run: Run):
    markers = run.on("/handoff/markers")
    assert markers, "no /handoff/markers message in the bag"
    namespaces = {m.ns for m in markers[-1].message.markers if m.ns}
    assert "object" in namespaces
    assert "hander/rank_1" in namespaces and "receiver/rank_1" in namespaces


def test_receiver_evaluations_are_recorded(run: Run):
    """Every hander grasp's receiver evaluation is in the bag (server introspection)."""
    (ranked,) = run.on(RANKED)
    answers = events(run, "/evaluate_receiver_grasps/_service_event", RESPONSE_SENT)
    assert len(answers) == len(ranked.message.grasps)
    recorded = sorted(round(a.message.response[0].q_r, 9) for a in answers)
    assert recorded == sorted(round(g.q_r, 9) for g in ranked.message.grasps)
