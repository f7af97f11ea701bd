"""Bad input and faults (issue 4, item 6).

- the demo with an unknown object fails with the planner's reason (exit 2), no traceback;
- a node killed during a request is reported by the bring-up, and the request fails
  (at once when the server itself died, within the hander's receiver timeout when a
  receiver died);
- the recorder keeps what it had: its bag stays readable when a node dies, and also
  when the recorder itself is killed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml
from mcap.reader import NonSeekingReader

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


def topics_in_metadata(bag: Path) -> set[str]:
    """Topics listed with messages in the bag's metadata.yaml (rewritten every second)."""
    path = bag / "metadata.yaml"
    if not path.is_file():
        return set()
    info = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
    return {
        t["topic_metadata"]["name"] for t in info["topics_with_message_count"] if t["message_count"]
    }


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
        # On disk once the writer has flushed its chunk (it does so every 0.5 s), and in
        # metadata.yaml once it has been rewritten after that (every 1 s).
        wanted = {"/handoff/ranked_grasps", "/plan_handoff/_service_event"}
        assert wait_until(lambda: wanted <= topics_on_disk(bag), WAIT), node_logs(graph)
        assert wait_until(lambda: wanted <= topics_in_metadata(bag), WAIT), node_logs(graph)
        graph.supervisor.kill(RECORDER)
        assert wait_until(lambda: bool(graph.dead()), WAIT)
        (death,) = graph.check()
        assert death.label == RECORDER
    assert wanted <= topics_on_disk(bag)  # still readable after the recorder was killed
    # ... by an independent reader too (the mcap library's, up to the cut), and metadata.yaml
    # (replaced atomically while recording) describes what is on disk.
    independent = independent_messages(bag / f"{bag.name}_0.mcap")
    assert wanted <= {topic for topic, _ in independent}
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert 0 < meta["message_count"] <= len(independent)
    listed = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
    assert wanted <= listed


def independent_messages(mcap_path: Path) -> list[tuple[str, bytes]]:
    """(topic, data) of the messages the mcap library's own reader gets from the file, up to
    where a file cut short stops being readable."""
    out: list[tuple[str, bytes]] = []
    with open(mcap_path, "rb") as f:
        try:
            reader = NonSeekingReader(f)
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                out.append((channel.topic, message.data))
        except Exception:  # the partial record at the cut: everything before it was read
            pass
    return out


def test_planner_killed_is_respawned_and_serves_again(tmp_path: Path):
    """A planner killed under the bring-up with respawn is started again; the next request
    succeeds (launch's respawn)."""
    options = GraphOptions(nodes=(HANDER,), record=False, bag_dir=tmp_path, respawn=(HANDER,))
    with running_graph(options) as (graph, client):
        request = cube_request()
        request.evaluate_pairs = False
        first = client.call(PlanHandoff, "/plan_handoff", request, 300.0, graph, server=HANDER)
        assert first.success, first.message
        pid = graph.supervisor.child(HANDER).pid
        graph.supervisor.kill(HANDER)
        assert wait_until(lambda: bool(graph.check()) or graph.respawned == [HANDER], WAIT)
        assert graph.respawned == [HANDER] and graph.supervisor.restarts == {HANDER: 1}
        assert graph.supervisor.child(HANDER).pid != pid
        graph.wait_ready()
        # The dead process' endpoints stay in the DDS discovery cache until its lease runs
        # out, so the first request may go to the dead one only: a client retries.
        again = None
        for _ in range(6):
            try:
                again = client.call(PlanHandoff, "/plan_handoff", request, 10.0, graph, HANDER)
                break
            except CallError as exc:
                assert "no answer within" in str(exc), exc
        assert again is not None and again.success, node_logs(graph)
        assert graph.supervisor.running() == [HANDER]


# --------------------------------------------------------------------------- two hosts

NS = ("handoff_h12_a", "handoff_h12_b")
VETH = ("h12veth_a", "h12veth_b")
ADDRESSES = ("10.200.0.1", "10.200.0.2")
TWO_HOSTS_CLIENT = r"""
import json, sys, time
import rclpy
from handoff_bringup.demo import DemoParams, object_description, plan_request, resting_pose
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose
from handoff_msgs.srv import PlanHandoff
scene = load_scene()
X_BO = invert_pose(scene.arm("hander").X_WB) @ resting_pose(scene, load_object("cube"))
rclpy.init()
node = rclpy.create_node("two_hosts_client")
client = node.create_client(PlanHandoff, "/plan_handoff")
assert client.wait_for_service(timeout_sec=60.0)
time.sleep(2.0)  # discovery both ways (see tests/nodes/test_hostile_load.py)
for line in sys.stdin:
    overrides = json.loads(line)
    deadline = overrides.pop("deadline", 0.0)
    request = plan_request(DemoParams(**overrides), object_description("cube", X_BO, "hander_base"))
    request.deadline = deadline
    start = time.monotonic()
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=120.0)
    r = future.result()
    answer = {"done": future.done(), "seconds": time.monotonic() - start}
    if r is not None:
        answer.update(success=r.success, message=r.message, pairs=r.result.pairs_evaluated)
    print(json.dumps(answer), flush=True)
"""


def sh(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(args), capture_output=True, text=True)


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair, addresses only on that pair."""
    for ns in NS:
        sh("ip", "netns", "del", ns)
    made = sh("ip", "netns", "add", NS[0])
    if made.returncode != 0:
        pytest.skip(f"cannot make network namespaces (needs root): {made.stderr.strip()}")
    try:
        steps = [
            ["ip", "netns", "add", NS[1]],
            ["ip", "link", "add", VETH[0], "type", "veth", "peer", "name", VETH[1]],
        ]
        for i in (0, 1):
            steps += [
                ["ip", "link", "set", VETH[i], "netns", NS[i]],
                ["ip", "-n", NS[i], "addr", "add", f"{ADDRESSES[i]}/30", "dev", VETH[i]],
                ["ip", "-n", NS[i], "link", "set", VETH[i], "up"],
                ["ip", "-n", NS[i], "link", "set", "lo", "up"],
            ]
        for step in steps:
            done = sh(*step)
            if done.returncode != 0:
                pytest.skip(f"cannot set up the veth pair ({' '.join(step)}): {done.stderr}")
        yield
    finally:
        for ns in NS:
            sh("ip", "netns", "del", ns)  # deletes the veth pair with it


def in_namespace(i: int, command: list[str], log: Path, pipe: bool = False) -> subprocess.Popen:
    """`command` in namespace i, discovering its peer by its address (UDP only: no shared
    memory across the 'hosts'); output to `log` (with `pipe`: stdin and stdout are pipes,
    stderr goes to `log`)."""
    env = os.environ.copy()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["ROS_STATIC_PEERS"] = ADDRESSES[1 - i]
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    out = log.open("w")
    return subprocess.Popen(
        ["ip", "netns", "exec", NS[i], *command],
        env=env,
        stdin=subprocess.PIPE if pipe else subprocess.DEVNULL,
        stdout=subprocess.PIPE if pipe else out,
        stderr=out if pipe else subprocess.STDOUT,
        text=True,
    )


def test_two_hosts_and_a_cut_link(two_hosts, tmp_path: Path):
    """The hander on 'host' a, the receiver on 'host' b: one plan with pairs across the
    link; the link cut mid-request: the hander answers within its receiver timeout with a
    reason; the link back: it serves again."""
    from conftest import executable

    config = ["--ros-args", "--params-file"]
    receiver = in_namespace(
        1,
        [str(executable(RECEIVER, RECEIVER)), *config, f"config/{RECEIVER}.yaml"],
        tmp_path / "receiver.log",
    )
    timeout = ["-p", f"receiver_timeout:={RECEIVER_TIMEOUT}"]
    hander = in_namespace(
        0,
        [str(executable(HANDER, HANDER)), *config, f"config/{HANDER}.yaml", *timeout],
        tmp_path / "hander.log",
    )
    client = in_namespace(
        0, [sys.executable, "-c", TWO_HOSTS_CLIENT], tmp_path / "client.log", pipe=True
    )
    try:

        def ask(**overrides) -> dict:
            client.stdin.write(json.dumps(overrides) + "\n")
            client.stdin.flush()
            line = client.stdout.readline()
            assert line, (tmp_path / "client.log").read_text()
            return json.loads(line)

        first = ask(**FAST_PLAN)
        assert first["done"] and first["success"] and first["pairs"], first
        # Mid-request: once the receiver works on a long evaluation, cut the link.
        result: dict = {}
        caller = threading.Thread(
            target=lambda: result.update(
                ask(**{**FAST_PLAN, "n_receiver": 10_000_000, "k_hander": 1, "deadline": 14.0})
            )
        )
        log = tmp_path / "receiver.log"
        seen = log.read_text().count("n_r=")
        caller.start()
        assert wait_until(lambda: log.read_text().count("n_r=") > seen, WAIT), log.read_text()
        assert sh("ip", "-n", NS[1], "link", "set", VETH[1], "down").returncode == 0
        caller.join(RECEIVER_TIMEOUT + WAIT)
        assert result["done"] and not result["success"], result
        assert "no answer within" in result["message"], result
        assert result["seconds"] <= RECEIVER_TIMEOUT + 5.0, result
        assert sh("ip", "-n", NS[1], "link", "set", VETH[1], "up").returncode == 0
        again = {}
        for _ in range(4):  # the receiver finishes the cut request at its deadline first
            again = ask(**FAST_PLAN)
            if again.get("success"):
                break
        assert again.get("success") and again["pairs"], again
        assert hander.poll() is None and receiver.poll() is None
    finally:
        for proc in (client, hander, receiver):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(15.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
