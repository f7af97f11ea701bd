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
from typing import Generic, TypeVar

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile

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
    raise AssertionError("a LatestMessage subscription is taken by hand, not executed")


class LatestMessage(Generic[MessageT]):
    """The newest message on `topic` (None until one arrived), taken on demand."""

    def __init__(self, node: Node, msg_type: type[MessageT], topic: str, qos: QoSProfile):
        self._subscription = node.create_subscription(
            msg_type, topic, _never_called, qos, callback_group=TakenByHand()
        )
        self._lock = threading.Lock()
        self._latest: MessageT | None = None
        self.received = 0
        """Messages taken so far."""

    @property
    def topic_name(self) -> str:
        return self._subscription.topic_name

    def get(self) -> MessageT | None:
        """The newest message received so far (thread-safe)."""
        sub = self._subscription
        with self._lock, sub.handle:
            while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                self._latest = taken[0]
                self.received += 1
            return self._latest
