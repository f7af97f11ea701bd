"""``handoff_recorder``: records the ROS graph's topics to a rosbag2 MCAP bag.

The node discovers topics every ``discovery_period`` seconds, subscribes (raw CDR) with
a QoS that matches the publishers it finds (transient-local durability when every
publisher offers it, reliable unless a publisher is best-effort) and writes each message
with its receive time (log time) and send time (publish time) through
:class:`handoff_core.bag.writer.BagWriter`. Service introspection events
(``<service>/_service_event``) are topics like any other.

Message definitions are looked up under the ``AMENT_PREFIX_PATH`` prefixes (then the
virtualenv). Relative names in ``topics`` resolve in the node's namespace.

Messages are not handed over one by one by an executor (a Python wait-set rebuild per
message: the graph's 250 messages a second at rest took a third of a core): the
subscriptions queue them (depth 1000) and the main thread takes every queued message of
every topic each ``take_period`` seconds, in the order received, each with the
middleware's receive time.

On SIGINT or SIGTERM (handoff_ros.signals.StopSignal) it takes what has already arrived,
closes the bag (summary, footer, final ``metadata.yaml``) and logs the bag path and
message counts.

Run: ``ros2 run handoff_bringup recorder --ros-args -p output_dir:=bags`` or
``python -m handoff_bringup.recorder``.
"""

from __future__ import annotations

import importlib
import re
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo

from handoff_core.bag.writer import BagError, BagSummary, BagWriter, qos_profile
from handoff_ros.ament import ament_prefixes, ros_distro
from handoff_ros.graph import RECORDER_NODE_NAME
from handoff_ros.latest import take_queued, taken_subscription
from handoff_ros.parameters import declared_value
from handoff_ros.runtime import spin_in_thread
from handoff_ros.signals import StopSignal

NODE_NAME = RECORDER_NODE_NAME
SUBSCRIPTION_DEPTH = 1000


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (also ``pkg/srv/Name_Event`` and the like).

    Raises:
        ImportError: the package is not importable or has no such type.
    """
    parts = type_name.split("/")
    if len(parts) != 3:
        raise ImportError(f"type name {type_name!r} is not 'pkg/kind/Type'")
    package, kind, name = parts
    module = importlib.import_module(f"{package}.{kind}")
    if hasattr(module, name):
        return getattr(module, name)
    # an action's other types hang off its class: Name.Goal, Name.Impl.FeedbackMessage
    action, _, part = name.partition("_")
    cls = getattr(module, action, None)
    for owner in (cls, getattr(cls, "Impl", None)):
        if kind == "action" and part and owner is not None and hasattr(owner, part):
            return getattr(owner, part)
    raise ImportError(f"module {package}.{kind} has no type {name}")


def profile_dict(qos: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile in the form rosbag2 stores offered QoS profiles."""
    return qos_profile(
        history=int(qos.history),
        depth=int(qos.depth),
        reliability=int(qos.reliability),
        durability=int(qos.durability),
        deadline=qos.deadline.nanoseconds,
        lifespan=qos.lifespan.nanoseconds,
        liveliness=int(qos.liveliness),
        liveliness_lease_duration=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """A subscription QoS that matches every publisher found.

    Transient local if all publishers offer it (a transient-local reader does not
    match volatile writers), reliable unless some publisher is best effort.
    """
    profiles = [p.qos_profile for p in publishers]
    transient = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles
    )
    reliable = all(p.reliability != ReliabilityPolicy.BEST_EFFORT for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def _describe(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare a read-only parameter with a description; return its value."""
    return declared_value(node, name, default, description, read_only=True)


class Recorder(Node):
    """The ``handoff_recorder`` node: discovery, subscriptions and the bag writer."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, open the bag and start discovery.

        Raises:
            BagError: the bag directory exists and is not empty.
            re.error: ``topic_regex`` does not compile.
        """
        super().__init__(NODE_NAME, **kwargs)
        output_dir = _describe(
            self, "output_dir", "bags", "Directory in which the bag directory is created."
        )
        bag_name = _describe(
            self,
            "bag_name",
            "",
            "Name of the bag directory; empty: handoff_YYYY_MM_DD-HH_MM_SS.",
        )
        topics = _describe(
            self,
            "topics",
            Parameter.Type.STRING_ARRAY,
            "Topics to record (exact names); with topic_regex also empty, record all.",
        )
        topic_regex = _describe(
            self,
            "topic_regex",
            "",
            "Record topics matching this regular expression (re.search), besides 'topics'.",
        )
        self.take_period = float(
            _describe(
                self,
                "take_period",
                0.02,
                "Seconds between takes of the queued messages (up to 1000 per topic).",
            )
        )
        self.discovery_period = float(
            _describe(self, "discovery_period", 1.0, "Seconds between topic discovery passes.")
        )
        chunk_size = int(
            _describe(self, "chunk_size", 64 * 1024, "MCAP chunk size in bytes (uncompressed).")
        )
        flush_period = float(
            _describe(
                self, "flush_period", 0.5, "Seconds after which a partly filled chunk is written."
            )
        )
        compression = _describe(
            self, "compression", "zstd", "MCAP chunk compression: zstd, lz4 or none."
        )
        self.topics = {self.resolve_topic_name(t) for t in (topics or []) if t}
        self.topic_regex = re.compile(topic_regex) if topic_regex else None
        name = bag_name or datetime.now().strftime("handoff_%Y_%m_%d-%H_%M_%S")
        self.bag_path = Path(output_dir) / name
        self.writer = BagWriter(
            self.bag_path,
            chunk_size=chunk_size,
            flush_period=flush_period,
            compression=compression,
            prefixes=ament_prefixes(),
            ros_distro=ros_distro(),
        )
        self.received = 0
        self.lost = 0
        """Messages not written because the bag could not be written (a full disk)."""
        self.write_error: OSError | None = None
        self._recorded: dict[str, tuple[Any, str]] = {}
        """topic: (subscription, type name)"""
        self._skipped: set[str] = set()
        self._closed = False
        self.get_logger().info(f"Recording to {self.bag_path}")
        self._timer = self.create_timer(self.discovery_period, self.discover)
        self.discover()

    def wanted(self, topic: str) -> bool:
        """True if ``topic`` is selected by ``topics`` / ``topic_regex`` (all when both empty)."""
        if not self.topics and self.topic_regex is None:
            return True
        if topic in self.topics:
            return True
        return bool(self.topic_regex and self.topic_regex.search(topic))

    def discover(self) -> None:
        """Subscribe to every new selected topic that has a publisher."""
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped or not self.wanted(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"it has several types {types}")
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # the QoS to ask for is known once a publisher is there
            msg_type = types[0]
            try:
                cls = message_class(msg_type)
            except ImportError as exc:
                self._skip(topic, str(exc))
                continue
            try:
                self._subscribe(topic, msg_type, cls, publishers)
            except Exception as exc:  # one bad topic must not stop the recording
                self._skip(topic, f"subscribing failed: {exc}")

    def _subscribe(
        self, topic: str, msg_type: str, cls: Any, publishers: Sequence[TopicEndpointInfo]
    ) -> None:
        qos = subscription_qos(publishers)
        type_hash = str(publishers[0].topic_type_hash or "")
        self.writer.add_topic(
            topic,
            msg_type,
            [profile_dict(p.qos_profile) for p in publishers],
            type_description_hash=type_hash if type_hash.startswith("RIHS") else None,
        )
        self._recorded[topic] = (taken_subscription(self, cls, topic, qos, raw=True), msg_type)
        self.get_logger().info(
            f"Subscribed to {topic} [{msg_type}] "
            f"({qos.reliability.name.lower()}, {qos.durability.name.lower()})"
        )

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"Not recording {topic}: {reason}")

    def take_all(self) -> int:
        """Write every message queued at the subscriptions, in the order received; how many."""
        batch = []
        for topic, (subscription, msg_type) in list(self._recorded.items()):
            for data, info in take_queued(subscription):
                received = int(info.get("received_timestamp") or 0)
                batch.append((received, topic, msg_type, data, info))
        batch.sort(key=lambda item: item[0])
        for received, topic, msg_type, data, info in batch:
            self._on_message(topic, msg_type, data, info, received)
        return len(batch)

    def _on_message(
        self, topic: str, msg_type: str, data: bytes, info: dict[str, Any], received: int = 0
    ) -> None:
        if self._closed:
            return
        log_time = received or self.get_clock().now().nanoseconds
        publish_time = int(info.get("source_timestamp") or 0) or log_time
        if self.write_error is not None:
            self.lost += 1
            return
        try:
            self.writer.write(topic, msg_type, data, log_time, publish_time)
        except OSError as exc:  # a full disk and the like: stop writing, keep what is there
            self.write_error = exc
            self.lost += 1
            self.get_logger().error(
                f"Cannot write bag {self.bag_path}: {exc.strerror or exc}; recording stopped: "
                "the bag stays readable up to its last complete chunk"
            )
            return
        self.received += 1

    def drain(self, max_seconds: float = 2.0) -> None:
        """Take the messages already delivered, until none came for three passes."""
        deadline = time.monotonic() + max_seconds
        idle_passes = 0
        while idle_passes < 3 and time.monotonic() < deadline:
            idle_passes = idle_passes + 1 if self.take_all() == 0 else 0
            time.sleep(0.05)

    def close(self) -> BagSummary | None:
        """Stop recording and close the bag; log the bag path and per-topic counts.

        None when the bag could not be finished (a write failed, e.g. the disk is full):
        its file then ends after its last complete chunk, and metadata.yaml (replaced
        atomically) describes the chunks written before.
        """
        self._closed = True
        try:
            summary = self.writer.close()
        except OSError as exc:
            self.write_error = self.write_error or exc
        if self.write_error is not None:
            why = self.write_error.strerror or self.write_error
            self.get_logger().error(
                f"Bag {self.bag_path} is incomplete ({why}, {self.lost} messages not written): "
                "readable up to its last complete chunk"
            )
            return None
        counts = ", ".join(f"{t}: {n}" for t, n in sorted(summary.topic_message_counts.items()))
        self.get_logger().info(
            f"Bag {summary.path} closed: {summary.message_count} messages ({counts or 'none'})"
        )
        return summary


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM; return the process exit code (1: the bag
    could not be written completely, e.g. a full disk)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    with StopSignal() as stop:
        try:
            node = Recorder()
        except (BagError, re.error) as exc:
            rclpy.logging.get_logger(NODE_NAME).error(f"Cannot record: {exc}")
            rclpy.try_shutdown()
            return 1
        # the executor serves discovery and the parameter services; messages are taken here
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner, failure = spin_in_thread(executor)
        try:
            while spinner.is_alive() and not stop.wait(node.take_period) and rclpy.ok():
                node.take_all()
            node.drain()
            if failure:  # a discovery pass raised: the bag is still closed below
                raise failure[0]
        finally:
            complete = node.close() is not None
            rclpy.try_shutdown()  # ends the executor's spin
            spinner.join(5.0)
            node.destroy_node()
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
