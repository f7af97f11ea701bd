"""Bad input and faults (issue 4, item 6).

- the demo with an unknown object fails with the planner's reason (exit 2), no traceback;
- a node killed during a request is reported by the bring-up, and the request fails
  (at once when the server itself died, within the hander's receiver timeout when a
  receiver died);
- the recorder keeps what it had: its bag stays readable when a node dies, and also
  when the recorder itself is killed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("handoff_msgs")

from support import FAST_PLAN, node_logs, running_graph

from handoff_bringup.client import CallError
from handoff_bringup.demo import DemoParams, object_description, plan_request, resting_pose
from handoff_bringup.specs import GraphOptions
from handoff_bringup.supervisor import wait_until
from handoff_core.bag.reader import read_bag
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose
from handoff_msgs.srv import PlanHandoff
from handoff_ros.graph import HANDER, RECEIVER, RECORDER

PLANNERS = (HANDER, RECEIVER)
WAIT = 60.0  # s: a condition not met by then fails the test
RECEIVER_TIMEOUT = 8.0  # s: hander_grasp_planner's receiver_timeout in these tests


def cube_request(**overrides: int) -> PlanHandoff.Request:
    scene = load_scene()
    X_WO = resting_pose(scene, load_object("cube"))
    X_BO = invert_pose(scene.arm("hander").X_WB) @ X_WO
    params = DemoParams(**{**FAST_PLAN, **overrides})
    return plan_request(params, object_description("cube", X_BO, "hander_base"))


class LineWatch:
    """Set when a node's output contains a text (a listener on the supervisor's copy)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.seen = threading.Event()

    def __call__(self, _label: str, line: str) -> None:
        if self.text in line:
            self.seen.set()


def topics_on_disk(bag: Path) -> set[str]:
    """Topics with messages in the bag file so far (the reader stops at a cut-short end)."""
    return {m.topic for m in read_bag(bag)}


def test_demo_with_unknown_object_gives_the_planners_reason(tmp_path: Path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "handoff_bringup.demo",
            "--object",
            "teapot",
            "--nodes",
            ",".join(PLANNERS),
            "--bag-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=os.environ.copy(),
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "unknown object id 'teapot'" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    bags = [p for p in tmp_path.iterdir() if p.is_dir() and not p.name.endswith(".logs")]
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").is_file()
    planner_log = next(tmp_path.glob("*.logs")) / f"{HANDER}.log"
    assert "teapot" in planner_log.read_text()  # the refusal came from the planner


def test_server_killed_during_a_request(tmp_path: Path):
    options = GraphOptions(nodes=PLANNERS, bag_dir=tmp_path, bag_name="killed_server")
    with running_graph(options) as (graph, client):
        planning = LineWatch("planning cube")
        graph.supervisor.child(HANDER).add_listener(planning)
        request = cube_request(n_hander=5_000_000)  # long enough to be killed while planning
        client.client(PlanHandoff, "/plan_handoff")
        assert graph.wait_recorded(["/plan_handoff/_service_event"])
        outcome: dict[str, object] = {}

        def call() -> None:
            try:
                client.call(PlanHandoff, "/plan_handoff", request, 600.0, graph, server=HANDER)
            except CallError as exc:
                outcome["error"] = exc

        caller = threading.Thread(target=call)
        caller.start()
        assert planning.seen.wait(WAIT), node_logs(graph)
        bag = graph.bag_path
        assert bag is not None
        graph.supervisor.kill(HANDER)
        caller.join(WAIT)
        assert not caller.is_alive(), "the call did not end when its server died"
        error = str(outcome.get("error"))
        assert f"{HANDER} died during the request" in error
        assert "killed by SIGKILL" in error
        deaths = graph.check()
        assert [d.label for d in deaths] == [HANDER] and deaths[0].returncode == -signal.SIGKILL
        assert any("planning cube" in line for line in deaths[0].last_lines)
        assert graph.supervisor.running() == [RECORDER, RECEIVER]
    exits = {e.label: e for e in graph.exits}
    assert exits[RECORDER].expected and exits[RECORDER].returncode == 0
    recorded = {m.topic for m in read_bag(bag)}
    assert "/plan_handoff/_service_event" in recorded  # the request the server never answered


def test_receiver_killed_during_a_request(tmp_path: Path):
    options = GraphOptions(
        nodes=PLANNERS,
        bag_dir=tmp_path,
        bag_name="killed_receiver",
        parameters={HANDER: {"receiver_timeout": str(RECEIVER_TIMEOUT)}},
    )
    with running_graph(options) as (graph, client):
        evaluating = LineWatch("n_r=")
        graph.supervisor.child(RECEIVER).add_listener(evaluating)
        request = cube_request(n_receiver=5_000_000)
        answer: dict[str, PlanHandoff.Response] = {}

        def call() -> None:
            answer["response"] = client.call(
                PlanHandoff, "/plan_handoff", request, 300.0, graph, server=HANDER
            )

        caller = threading.Thread(target=call)
        caller.start()
        assert evaluating.seen.wait(WAIT), node_logs(graph)
        graph.supervisor.kill(RECEIVER)
        assert wait_until(lambda: bool(graph.dead()), WAIT)
        (death,) = graph.check()
        assert death.label == RECEIVER and death.returncode == -signal.SIGKILL
        caller.join(RECEIVER_TIMEOUT + WAIT)
        assert not caller.is_alive(), "the hander did not answer after its timeout"
        response = answer["response"]
        assert not response.success
        assert "no answer within" in response.message, response.message
        assert "/evaluate_receiver_grasps" in response.message
        assert HANDER in graph.supervisor.running()


def test_recorder_killed_keeps_what_it_had(tmp_path: Path):
    options = GraphOptions(nodes=(HANDER,), bag_dir=tmp_path, bag_name="killed_recorder")
    with running_graph(options) as (graph, client):
        bag = graph.bag_path
        assert bag is not None
        request = cube_request()
        request.evaluate_pairs = False
        client.client(PlanHandoff, "/plan_handoff")
        assert graph.wait_recorded(["/plan_handoff/_service_event"])
        response = client.call(PlanHandoff, "/plan_handoff", request, 300.0, graph, server=HANDER)
        assert response.success, response.message
        # On disk once the writer has flushed its chunk (it does so every 0.5 s).
        wanted = {"/handoff/ranked_grasps", "/plan_handoff/_service_event"}
        assert wait_until(lambda: wanted <= topics_on_disk(bag), WAIT), node_logs(graph)
        graph.supervisor.kill(RECORDER)
        assert wait_until(lambda: bool(graph.dead()), WAIT)
        (death,) = graph.check()
        assert death.label == RECORDER
    assert wanted <= topics_on_disk(bag)  # still readable after the recorder was killed
