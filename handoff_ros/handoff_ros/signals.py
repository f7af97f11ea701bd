"""The one way every process of the graph handles SIGINT and SIGTERM: both mean "stop".

`StopSignal` is a context manager that, while active, turns SIGINT and SIGTERM into a
set event (and remembers which signal came), so the process finishes its work and
cleans up in order: nodes destroy themselves, the recorder closes its bag, the
bring-up stops its children in reverse order. With ``interrupt=True`` the handler also
raises KeyboardInterrupt in the main thread, for a process whose main thread blocks
in calls that do not watch the event (the demo's pipeline). On exit the previous
handlers are restored.

ROS-free (no rclpy): a node that uses it initialises rclpy with
``signal_handler_options=SignalHandlerOptions.NO``, so that rclpy does not shut the
context down before the node has finished.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignal:
    """SIGINT / SIGTERM set `event` (and, with `interrupt`, raise KeyboardInterrupt)."""

    def __init__(self, interrupt: bool = False) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self.interrupt = interrupt
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopSignal:
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.signum = signum
        self.event.set()
        if self.interrupt:
            raise KeyboardInterrupt

    def is_set(self) -> bool:
        """A stop signal arrived."""
        return self.event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait at most `timeout` s for a stop signal; True if one arrived."""
        return self.event.wait(timeout)
