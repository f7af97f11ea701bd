"""handoff_ros.runtime.spin_node, in this process: SIGTERM ends the spin (the executor
waits on its own thread without polling; the signal wakes the main thread), the node's
shutdown() runs before it is destroyed, and an exception in a callback ends the spin
and reaches the caller."""

from __future__ import annotations

import os
import signal
import time
from typing import ClassVar

import pytest
from rclpy.node import Node

from handoff_ros.runtime import spin_node


class _Probe(Node):
    events: ClassVar[list[str]] = []

    def __init__(self, on_tick) -> None:
        super().__init__(f"spin_node_probe_{os.getpid()}")
        self._on_tick = on_tick
        self.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        self._on_tick(self)

    def shutdown(self) -> None:
        _Probe.events.append("shutdown")

    def destroy_node(self) -> None:
        _Probe.events.append("destroyed")
        super().destroy_node()


def test_sigterm_ends_the_spin_and_the_node_shuts_down_in_order():
    _Probe.events = []
    sent: list[float] = []
    previous = signal.getsignal(signal.SIGTERM)

    def terminate_once(node: _Probe) -> None:
        if not sent:
            sent.append(time.monotonic())
            os.kill(os.getpid(), signal.SIGTERM)

    spin_node(lambda: _Probe(terminate_once), [])
    assert sent, "the node's timer never ran"
    assert time.monotonic() - sent[0] < 5.0
    assert _Probe.events == ["shutdown", "destroyed"]
    assert signal.getsignal(signal.SIGTERM) == previous  # the handler restored


def test_an_exception_in_a_callback_reaches_the_caller():
    _Probe.events = []

    def fail(node: _Probe) -> None:
        raise RuntimeError("a callback that fails")

    with pytest.raises(RuntimeError, match="a callback that fails"):
        spin_node(lambda: _Probe(fail), [])
    assert _Probe.events == ["shutdown", "destroyed"]
