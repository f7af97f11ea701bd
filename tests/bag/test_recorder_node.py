"""The recorder node records a live graph (incl. a latched topic and service events); replay."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.service_introspection import ServiceIntrospectionState
from std_msgs.msg import String
from std_srvs.srv import SetBool

from handoff_core.bag.reader import decode_bag, read_bag, read_topics

REPO = Path(__file__).resolve().parents[2]
DOMAIN_ID = random.SystemRandom().randint(40, 60)  # one per test session
TAG = f"/bagtest_{uuid.uuid4().hex[:8]}"
LATCHED = f"{TAG}/latched"
CHATTER = f"{TAG}/chatter"
SERVICE = f"{TAG}/set_flag"
EVENTS = f"{SERVICE}/_service_event"
LATCHED_QOS = QoSProfile(
    depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
RELIABLE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
WAIT_LIMIT = 15.0  # seconds; a condition not met by then fails the test


def _node_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    paths = [REPO / "src" / "handoff_core", REPO, REPO / "handoff_bringup"]
    env["PYTHONPATH"] = os.pathsep.join(
        [*map(str, paths), *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])]
    )
    return env


@dataclass
class Peer:
    """The test's own ROS node and executor."""

    node: Node
    executor: SingleThreadedExecutor

    def spin_until(self, condition: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + WAIT_LIMIT
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f"gave up waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)


@pytest.fixture(scope="module")
def peer() -> Iterator[Peer]:
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node("bag_test_peer", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield Peer(node, executor)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def _pose(i: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = f"object_{i}"
    msg.pose.position.x = 0.1 * i
    msg.pose.orientation.w = 1.0
    return msg


@dataclass
class Recording:
    bag: Path
    log: str
    returncode: int
    poses: list[PoseStamped]
    strings: list[String]
    requests: list[bool] = field(default_factory=list)


def _stop(proc: subprocess.Popen, sig: int = signal.SIGINT) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=WAIT_LIMIT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail("process did not stop on SIGINT")


@pytest.fixture(scope="module")
def recording(peer: Peer, tmp_path_factory: pytest.TempPathFactory) -> Recording:
    """Record three topics of the peer with the recorder node, then stop it with SIGINT."""
    out = tmp_path_factory.mktemp("bags")
    node = peer.node
    latched = node.create_publisher(PoseStamped, LATCHED, LATCHED_QOS)
    chatter = node.create_publisher(String, CHATTER, RELIABLE_QOS)
    service = node.create_service(
        SetBool, SERVICE, lambda req, resp: setattr(resp, "success", req.data) or resp
    )
    service.configure_introspection(
        node.get_clock(), RELIABLE_QOS, ServiceIntrospectionState.CONTENTS
    )
    client = node.create_client(SetBool, SERVICE)
    poses = [_pose(i) for i in range(3)]
    for pose in poses:  # before the recorder exists: it must get them as a late joiner
        latched.publish(pose)

    log_path = out / "recorder.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "handoff_bringup.recorder",
                "--ros-args",
                "-p",
                f"output_dir:={out}",
                "-p",
                "bag_name:=session",
                "-p",
                f"topic_regex:=^{TAG}/",
                "-p",
                "discovery_period:=0.2",
            ],
            env=_node_env(),
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    bag = out / "session"
    try:
        peer.spin_until(lambda: chatter.get_subscription_count() >= 1, "recorder on chatter")
        peer.spin_until(lambda: node.count_subscribers(EVENTS) >= 1, "recorder on events")
        strings = [String(data=f"message {i}") for i in range(5)]
        for msg in strings:
            chatter.publish(msg)
        requests = [True, False]
        for value in requests:
            future = client.call_async(SetBool.Request(data=value))
            peer.spin_until(future.done, "service response")

        def on_disk() -> int:
            meta = yaml.safe_load((bag / "metadata.yaml").read_text())
            return meta["rosbag2_bagfile_information"]["message_count"]

        expected = len(poses) + len(strings) + 2 * len(requests)
        peer.spin_until(lambda: on_disk() >= expected, "messages in metadata.yaml")
    finally:
        returncode = _stop(proc)
        node.destroy_client(client)
        node.destroy_service(service)
        node.destroy_publisher(latched)
        node.destroy_publisher(chatter)
    return Recording(bag, log_path.read_text(), returncode, poses, strings, requests)


def test_recorder_writes_every_message(recording: Recording) -> None:
    assert recording.returncode == 0, recording.log
    assert str(recording.bag) in recording.log
    assert "12 messages" in recording.log
    by_topic: dict[str, list] = {}
    for msg in read_bag(recording.bag):
        by_topic.setdefault(msg.topic, []).append(msg)
    assert set(by_topic) == {LATCHED, CHATTER, EVENTS}
    assert [deserialize_message(m.data, PoseStamped) for m in by_topic[LATCHED]] == recording.poses
    assert [deserialize_message(m.data, String) for m in by_topic[CHATTER]] == recording.strings
    events = [deserialize_message(m.data, SetBool.Event) for m in by_topic[EVENTS]]
    info = SetBool.Event().info
    assert [e.info.event_type for e in events] == [
        info.REQUEST_RECEIVED,
        info.RESPONSE_SENT,
    ] * len(recording.requests)
    assert [e.request[0].data for e in events if e.request] == recording.requests
    assert [e.response[0].success for e in events if e.response] == recording.requests
    assert {m.msg_type for m in by_topic[EVENTS]} == {"std_srvs/srv/SetBool_Event"}


def test_recorded_bag_metadata_and_independent_decode(recording: Recording) -> None:
    meta = yaml.safe_load((recording.bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["message_count"] == 12
    counts = {
        e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]
    }
    assert counts == {LATCHED: 3, CHATTER: 5, EVENTS: 4}
    topics = read_topics(recording.bag)
    assert topics[LATCHED].transient_local
    assert not topics[CHATTER].transient_local
    assert topics[CHATTER].type_description_hash.startswith("RIHS01_")
    decoded = list(decode_bag(recording.bag))
    assert [d.message.data for d in decoded if d.topic == CHATTER] == [
        s.data for s in recording.strings
    ]
    assert [d.message.header.frame_id for d in decoded if d.topic == LATCHED] == [
        p.header.frame_id for p in recording.poses
    ]


def test_replay_publishes_the_recorded_messages(peer: Peer, recording: Recording) -> None:
    node = peer.node
    received: dict[str, list] = {LATCHED: [], CHATTER: [], EVENTS: []}
    subs = [
        node.create_subscription(PoseStamped, LATCHED, received[LATCHED].append, LATCHED_QOS),
        node.create_subscription(String, CHATTER, received[CHATTER].append, RELIABLE_QOS),
        node.create_subscription(SetBool.Event, EVENTS, received[EVENTS].append, RELIABLE_QOS),
    ]
    log_path = recording.bag.parent / "replay.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "handoff_bringup.replay",
                "--ros-args",
                "-p",
                f"bag:={recording.bag}",
                "-p",
                "rate:=5.0",
                "-p",
                "wait_for_subscribers:=1",
                "-p",
                "linger:=0.5",
            ],
            env=_node_env(),
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        peer.spin_until(
            lambda: [len(v) for v in received.values()] == [3, 5, 4], "replayed messages"
        )
        peer.spin_until(lambda: proc.poll() is not None, "replay to exit by itself")
    finally:
        _stop(proc)
        for sub in subs:
            node.destroy_subscription(sub)
    assert proc.returncode == 0, log_path.read_text()
    assert received[LATCHED] == recording.poses
    assert received[CHATTER] == recording.strings
    assert [e.request[0].data for e in received[EVENTS] if e.request] == recording.requests


def test_recorder_refuses_an_existing_bag(recording: Recording) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "handoff_bringup.recorder",
            "--ros-args",
            "-p",
            f"output_dir:={recording.bag.parent}",
            "-p",
            f"bag_name:={recording.bag.name}",
        ],
        env=_node_env(),
        capture_output=True,
        text=True,
        timeout=WAIT_LIMIT,
    )
    assert proc.returncode == 1
    assert "already exists and is not empty" in proc.stderr + proc.stdout
    assert len(list(read_bag(recording.bag))) == 12  # untouched


def independent_messages(mcap_path: Path) -> list[tuple[str, bytes]]:
    """(topic, data) of every message the mcap library's own reader gets from the file, up to
    where the file stops being readable (a bag cut short ends in a partial record)."""
    from mcap.reader import NonSeekingReader

    out: list[tuple[str, bytes]] = []
    with open(mcap_path, "rb") as f:
        try:
            reader = NonSeekingReader(f)
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                out.append((channel.topic, message.data))
        except Exception:  # the truncated end: everything before it was read
            pass
    return out


FULL = f"{TAG}/full"


def test_full_disk_keeps_the_bag_readable(peer: Peer, tmp_path: Path) -> None:
    """The recorder on a 256 KiB tmpfs: it logs the error, keeps serving its node, and the bag
    stays readable by an independent reader up to its last complete chunk."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs for a full disk: {mount.stderr.strip()}")
    node = peer.node
    chatter = node.create_publisher(String, FULL, RELIABLE_QOS)
    log_path = tmp_path / "recorder.log"
    try:
        with open(log_path, "w") as log:
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "handoff_bringup.recorder",
                    "--ros-args",
                    "-p",
                    f"output_dir:={disk}",
                    "-p",
                    "bag_name:=full",
                    "-p",
                    f"topic_regex:=^{FULL}$",
                    "-p",
                    "discovery_period:=0.2",
                    "-p",
                    "chunk_size:=16384",
                    "-p",
                    "compression:=none",
                ],
                env=_node_env(),
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        peer.spin_until(lambda: chatter.get_subscription_count() >= 1, "recorder on the topic")
        payload = "x" * 4000
        sent = 0

        def failed() -> bool:
            nonlocal sent
            if sent < 400:
                chatter.publish(String(data=f"{sent:05d} {payload}"))
                sent += 1
            return "Cannot write bag" in log_path.read_text()

        peer.spin_until(failed, "the recorder's write error")
        assert proc.poll() is None, "the recorder died on a full disk"
        returncode = _stop(proc)
        text = log_path.read_text()
        assert returncode == 1 and "No space left on device" in text, text
        assert "readable up to its last complete chunk" in text and "Traceback" not in text
        bag = disk / "full"
        messages = independent_messages(bag / "full_0.mcap")
        assert messages, "no message readable"
        assert {t for t, _ in messages} == {FULL}
        decoded = [deserialize_message(d, String).data[:5] for _, d in messages]
        assert decoded == [f"{i:05d}" for i in range(len(decoded))]  # in order, none missing
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert 0 < meta["message_count"] <= len(messages)
        print(
            f"\nfull disk: {sent} sent, {len(messages)} readable, "
            f"{meta['message_count']} in metadata.yaml"
        )
    finally:
        node.destroy_publisher(chatter)
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_message_class_finds_action_topic_types():
    from handoff_bringup.recorder import message_class
    from handoff_msgs.action import ExecuteHandoff

    feedback = message_class("handoff_msgs/action/ExecuteHandoff_FeedbackMessage")
    assert feedback is ExecuteHandoff.Impl.FeedbackMessage
    assert message_class("handoff_msgs/action/ExecuteHandoff_Goal") is ExecuteHandoff.Goal
    with pytest.raises(ImportError):
        message_class("handoff_msgs/action/ExecuteHandoff_NoSuchPart")
