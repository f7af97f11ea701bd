"""A topic's newest message, taken when a callback needs it rather than on every message.

A node that reads a fast stream (joint states at 100 Hz per arm) only at the start of a
request pays for every message when the executor takes it: rclpy's executors rebuild
their wait set in Python on every wake, and the MultiThreadedExecutor wakes several
times per message (a handler not yet started is yielded again), so two 100 Hz streams
kept the motion planner's core busy at rest. A :class:`LatestMessage` subscription
belongs to a callback group no executor waits on; :meth:`LatestMessage.get` takes what
the middleware queued (at most the QoS depth) and keeps the newest.
"""

from __future__ import annotations

import threading
from typing import Any, Generic, TypeVar

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

MessageT = TypeVar("MessageT")


class TakenByHand(CallbackGroup):
    """A callback group whose entities the executor never waits on or runs."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def _never_called(msg) -> None:
    raise AssertionError("a subscription taken by hand was executed")


def taken_subscription(
    node: Node, msg_type: type, topic: str, qos: QoSProfile, raw: bool = False
) -> Subscription:
    """A subscription of `node` in a `TakenByHand` group: read it with `take_queued`."""
    return node.create_subscription(
        msg_type, topic, _never_called, qos, callback_group=TakenByHand(), raw=raw
    )


def take_queued(subscription: Subscription) -> list[tuple[Any, dict[str, Any]]]:
    """Every message the middleware queued at `subscription`, oldest first, each with its
    message info (``source_timestamp``, ``received_timestamp`` [ns])."""
    taken = []
    with subscription.handle:
        while (
            item := subscription.handle.take_message(subscription.msg_type, subscription.raw)
        ) is not None:
            taken.append(item)
    return taken


class LatestMessage(Generic[MessageT]):
    """The newest message on `topic` (None until one arrived), taken on demand."""

    def __init__(self, node: Node, msg_type: type[MessageT], topic: str, qos: QoSProfile):
        self._subscription = taken_subscription(node, msg_type, topic, qos)
        self._lock = threading.Lock()
        self._latest: MessageT | None = None
        self.received = 0
        """Messages taken so far."""

    @property
    def topic_name(self) -> str:
        return self._subscription.topic_name

    def get(self) -> MessageT | None:
        """The newest message received so far (thread-safe)."""
        with self._lock:
            taken = take_queued(self._subscription)
            if taken:
                self._latest = taken[-1][0]
                self.received += len(taken)
            return self._latest
