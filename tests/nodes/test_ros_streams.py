"""The fast streams' plumbing outside the executor (handoff_ros.latest, handoff_ros.periodic):
a LatestMessage subscription is never waited on or run by an executor and answers the
newest message; a PeriodicThread calls each stream at its own rate, never bursts, keeps
going past a failing callback and stops."""

from __future__ import annotations

import os
import threading
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from conftest import wait_until
from handoff_ros.graph import JOINT_STATE_QOS, JOINT_STATE_SUBSCRIPTION_QOS
from handoff_ros.latest import LatestMessage
from handoff_ros.periodic import PeriodicThread

TOPIC = f"/streams_test_{os.getpid()}/joint_states"


def _state(i: int) -> JointState:
    msg = JointState()
    msg.name = ["j"]
    msg.position = [float(i)]
    return msg


def _until(predicate) -> bool:
    return wait_until(predicate, 10.0, 0.01)


@pytest.fixture
def reader(ros_node):
    node = rclpy.create_node(f"streams_reader_{os.getpid()}")
    yield node
    node.destroy_node()


def test_the_newest_message_is_taken_when_asked(ros_node, reader):
    latest = LatestMessage(reader, JointState, TOPIC, JOINT_STATE_SUBSCRIPTION_QOS)
    publisher = ros_node.create_publisher(JointState, TOPIC, JOINT_STATE_QOS)
    try:
        assert latest.get() is None  # nothing published yet
        assert _until(lambda: publisher.get_subscription_count() >= 1)
        for i in range(1, 6):
            publisher.publish(_state(i))
        assert _until(lambda: (m := latest.get()) is not None and m.position[0] == 5.0)
        taken = latest.received
        assert 1 <= taken <= 5
        # asked again with nothing new: the same newest message, nothing more taken
        assert latest.get().position[0] == 5.0 and latest.received == taken
    finally:
        ros_node.destroy_publisher(publisher)


def test_an_executor_never_waits_on_or_runs_it(ros_node, reader):
    latest = LatestMessage(reader, JointState, TOPIC + "_exec", JOINT_STATE_SUBSCRIPTION_QOS)
    publisher = ros_node.create_publisher(JointState, TOPIC + "_exec", JOINT_STATE_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(reader)
    try:
        assert _until(lambda: publisher.get_subscription_count() >= 1)
        for i in range(20):
            publisher.publish(_state(i))
        time.sleep(0.2)  # the messages are queued at the reader
        start = time.monotonic()
        # a subscription in the wait set would wake it at once and run its callback,
        # which raises; nothing else of the node is ready, so it waits out the timeout
        executor.spin_once(timeout_sec=0.5)
        assert time.monotonic() - start >= 0.4
        assert latest.get().position[0] == 19.0
    finally:
        executor.remove_node(reader)
        executor.shutdown()
        ros_node.destroy_publisher(publisher)


def test_each_stream_at_its_rate_past_a_failing_callback(ros_node):
    counts = {"fast": 0, "slow": 0, "failing": 0}

    def count(name: str):
        def callback():
            counts[name] += 1
            if name == "failing":
                raise RuntimeError("a stream that fails every time")

        return callback

    streams = PeriodicThread(
        ros_node,
        "streams_test",
        [(0.01, count("fast")), (0.04, count("slow")), (0.05, count("failing"))],
    )
    streams.start()
    time.sleep(0.6)
    streams.stop()
    after_stop = dict(counts)
    assert not any(t.name == "streams_test" for t in threading.enumerate())
    time.sleep(0.1)
    assert counts == after_stop  # stopped: nothing called any more
    # at most one call per period (missed periods are skipped, never caught up)
    assert 10 <= counts["fast"] <= 61
    assert 3 <= counts["slow"] <= 16
    assert 3 <= counts["failing"] <= 13  # went on after each exception
    assert counts["fast"] > counts["slow"]


def test_a_period_must_be_positive(ros_node):
    with pytest.raises(ValueError, match="periods must be > 0"):
        PeriodicThread(ros_node, "bad", [(0.01, lambda: None), (0.0, lambda: None)])
