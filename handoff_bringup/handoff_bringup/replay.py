"""``handoff_replay``: publishes a recorded bag's topics with the recorded timing.

Messages are published raw (the recorded CDR bytes) in log-time order; the gaps between
them are the recorded gaps divided by ``rate``. Topics whose recorded publishers all
offered transient-local durability are republished transient local (so late joiners
still get them); all publishers are reliable. The node exits when the last message is
out (after ``linger`` seconds, so that reliable delivery can finish).

Run: ``ros2 run handoff_bringup replay --ros-args -p bag:=bags/handoff_...`` or
``python -m handoff_bringup.replay --ros-args -p bag:=...``.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from handoff_bringup.recorder import message_class
from handoff_core.bag.reader import BagMessage, BagTopic, read_bag, read_topics
from handoff_core.bag.writer import BagError
from handoff_ros.parameters import declared_value
from handoff_ros.signals import StopSignal

NODE_NAME = "handoff_replay"
MAX_DEPTH = 10_000


def publisher_qos(topic: BagTopic) -> QoSProfile:
    """Reliable; transient local (holding every recorded message) when the bag says so."""
    if topic.transient_local:
        depth = min(max(topic.message_count, 1), MAX_DEPTH)
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:
        depth = 100
        durability = DurabilityPolicy.VOLATILE
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


def schedule(messages: list[BagMessage], rate: float) -> list[tuple[float, BagMessage]]:
    """``(offset_seconds, message)`` in log-time order, offsets scaled by ``1 / rate``."""
    if rate <= 0:
        raise ValueError(f"rate must be positive, got {rate}")
    ordered = sorted(messages, key=lambda m: m.log_time_ns)
    if not ordered:
        return []
    start = ordered[0].log_time_ns
    return [((m.log_time_ns - start) * 1e-9 / rate, m) for m in ordered]


class Replay(Node):
    """The ``handoff_replay`` node: one raw publisher per replayed topic."""

    def __init__(self, **kwargs: Any) -> None:
        """Read parameters and the bag's topics; create the publishers.

        Raises:
            BagError: no ``bag`` given, or it cannot be read.
            ValueError: ``rate`` is not positive.
        """
        super().__init__(NODE_NAME, **kwargs)
        self.bag = declared_value(self, "bag", "", "Bag directory (or .mcap file) to replay.")
        self.rate = float(
            declared_value(self, "rate", 1.0, "Playback speed factor (2.0: twice as fast).")
        )
        topics = declared_value(
            self, "topics", Parameter.Type.STRING_ARRAY, "Topics to replay; empty: all."
        )
        self.wait_for_subscribers = int(
            declared_value(
                self,
                "wait_for_subscribers",
                0,
                "Before publishing, wait until every publisher has this many subscribers.",
            )
        )
        self.wait_timeout = float(
            declared_value(self, "wait_timeout", 10.0, "Longest wait for subscribers, seconds.")
        )
        self.linger = float(
            declared_value(
                self, "linger", 1.0, "Seconds to keep publishers alive after the last message."
            )
        )
        if not self.bag:
            raise BagError("parameter 'bag' (the bag directory to replay) is required")
        if self.rate <= 0:
            raise ValueError(f"parameter 'rate' must be positive, got {self.rate}")
        selected = {t if t.startswith("/") else "/" + t for t in (topics or []) if t}
        self.topics: dict[str, BagTopic] = {}
        self.publishers_by_topic: dict[str, Any] = {}
        for name, info in read_topics(self.bag).items():
            if (selected and name not in selected) or info.message_count == 0:
                continue
            try:
                cls = message_class(info.msg_type)
            except ImportError as exc:
                self.get_logger().warning(f"Not replaying {name}: {exc}")
                continue
            self.topics[name] = info
            self.publishers_by_topic[name] = self.create_publisher(cls, name, publisher_qos(info))
        self.published: dict[str, int] = dict.fromkeys(self.topics, 0)

    def wait_for_matches(self, stop: threading.Event) -> bool:
        """Wait until each publisher has ``wait_for_subscribers`` subscribers (or time out)."""
        if self.wait_for_subscribers <= 0:
            return True
        deadline = time.monotonic() + self.wait_timeout
        while not stop.is_set():
            if all(
                p.get_subscription_count() >= self.wait_for_subscribers
                for p in self.publishers_by_topic.values()
            ):
                return True
            if time.monotonic() >= deadline:
                self.get_logger().warning("Timed out waiting for subscribers; replaying anyway")
                return False
            stop.wait(0.05)
        return False

    def play(self, stop: threading.Event) -> int:
        """Publish the bag's messages with the recorded timing; return how many went out."""
        messages = [m for m in read_bag(self.bag) if m.topic in self.publishers_by_topic]
        plan = schedule(messages, self.rate)
        self.get_logger().info(
            f"Replaying {len(plan)} messages on {len(self.publishers_by_topic)} topics "
            f"from {self.bag} at rate {self.rate}"
        )
        start = time.monotonic()
        for offset, message in plan:
            delay = start + offset - time.monotonic()
            if delay > 0 and stop.wait(delay):
                break
            if stop.is_set():
                break
            self.publishers_by_topic[message.topic].publish(message.data)
            self.published[message.topic] += 1
        return sum(self.published.values())


def main(args: list[str] | None = None) -> int:
    """Replay the bag once; return the process exit code."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(NODE_NAME)
    with StopSignal() as stop:
        try:
            node = Replay()
        except (BagError, ValueError) as exc:
            logger.error(f"Cannot replay: {exc}")
            rclpy.try_shutdown()
            return 1
        try:
            node.wait_for_matches(stop.event)
            total = node.play(stop.event)
            counts = ", ".join(f"{t}: {n}" for t, n in sorted(node.published.items()))
            node.get_logger().info(f"Published {total} messages ({counts or 'none'})")
            stop.wait(node.linger)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
