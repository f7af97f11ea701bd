"""Fixed-rate publishing loops on one thread of their own, outside the node's executor.

An rclpy timer costs the executor a wake, a Python rebuild of its wait set over all of
the node's entities, on every period (several wakes with the MultiThreadedExecutor):
at 100 Hz and two arms that was a fifth of a core for the simulator at rest. One thread
sleeping until the next deadline of any of its streams publishes them for the cost of
the publishes (rclpy publishers are thread-safe) and of one wake per deadline. It
sleeps with `time.sleep`, not `Event.wait`: on these VMs a timed `Event.wait` cost
120-165 us of CPU a wake against 80 us for `time.sleep` (a Condition and a lock per
call); `stop` is seen within `MAX_SLEEP`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.node import Node

MAX_SLEEP = 0.05
"""Longest single sleep [s] of the loop: how soon it sees `stop` between deadlines."""


class PeriodicThread:
    """Calls each `callback` every `period` [s] (wall clock) from :meth:`start` to :meth:`stop`.

    `streams` are (period [s], callback) pairs; callbacks due at the same wake run in
    the given order. A period missed (a loaded machine) is skipped, not caught up. An
    exception in a callback is logged on `node`'s logger (at most every 5 s) and the
    loop goes on, unless the node's context was shut down (a publisher's failure once
    it is): then the loop ends quietly. The context is not polled: every call into
    code a period has not run since costs a cold 50-100 us here.
    """

    def __init__(self, node: Node, name: str, streams: Sequence[tuple[float, Callable[[], None]]]):
        for period, _ in streams:
            if not period > 0.0:
                raise ValueError(f"{name}: periods must be > 0, got {period}")
        self._node = node
        self._streams = list(streams)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the loop and wait for its thread (at most `timeout` [s])."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _loop(self) -> None:
        start = time.monotonic()
        deadlines = [start + period for period, _ in self._streams]
        while True:
            time.sleep(min(MAX_SLEEP, max(0.0, min(deadlines) - time.monotonic())))
            if self._stop.is_set():
                return
            now = time.monotonic()
            for i, (period, callback) in enumerate(self._streams):
                if deadlines[i] > now:  # not due yet (or a MAX_SLEEP wake)
                    continue
                try:
                    callback()
                except Exception as exc:
                    if not rclpy.ok(context=self._node.context):
                        return
                    self._node.get_logger().error(
                        f"{self._thread.name}: {type(exc).__name__}: {exc}",
                        throttle_duration_sec=5.0,
                    )
                deadlines[i] += period
                if deadlines[i] < now:  # behind by more than a period: skip, do not burst
                    deadlines[i] = now + period
