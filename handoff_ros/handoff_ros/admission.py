"""A bounded first-come, first-served queue in front of a service that plans one request at a time.

The planners are CPU bound and the annealing is not thread-safe to share, so a node
plans one request at a time. Its service callback runs in a reentrant callback group on
a multi-threaded executor with more threads than the queue holds (`executor_threads`):
every request is taken from DDS at once, so none waits unseen in the middleware's queue
(where a burst could overflow its depth and be dropped). Then `AdmissionQueue.turn`:

- a request that arrives while `max_waiting` requests already wait is refused at once
  with `BusyError`, naming its queue position (the number of requests ahead of it, plus one);
- otherwise it waits its turn in arrival order, at most until its deadline, and then
  raises the deadline's `DeadlineExceededError` naming the position it was at;
- its turn yields the position it had on arrival (0: served at once).

So a burst of requests is answered, each either served, refused busy with its position,
or refused at its deadline: never dropped, never hung. ROS-free (threads only).
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager

from handoff_core.deadline import Deadline
from handoff_core.errors import HandoffError

THREADS_BEYOND_QUEUE = 4
"""Executor threads beyond the running and waiting requests: refusals, client responses,
parameter services."""


class BusyError(HandoffError):
    """Refused: the queue is full. `position`: requests ahead of this one, plus one."""

    def __init__(self, position: int, max_waiting: int) -> None:
        super().__init__(
            f"busy: {position - 1} requests ahead (1 planning, {position - 2} waiting; the "
            f"queue holds {max_waiting}): this request would be number {position} in line; "
            "retry later"
        )
        self.position = position


def executor_threads(max_waiting: int) -> int:
    """Executor threads a node with a queue of `max_waiting` needs."""
    return max_waiting + 1 + THREADS_BEYOND_QUEUE


class AdmissionQueue:
    """At most one request runs; up to `max_waiting` wait in arrival order; others: BusyError."""

    def __init__(self, max_waiting: int) -> None:
        if max_waiting < 0:
            raise ValueError(f"max_waiting must be >= 0, got {max_waiting}")
        self.max_waiting = max_waiting
        self._cond = threading.Condition()
        self._waiting: deque[int] = deque()
        self._running = False
        self._tickets = itertools.count()

    def load(self) -> tuple[bool, int]:
        """(a request is running, how many wait)."""
        with self._cond:
            return self._running, len(self._waiting)

    @contextmanager
    def turn(self, deadline: Deadline) -> Iterator[int]:
        """Wait for this request's turn (BusyError if the queue is full, the deadline's
        DeadlineExceededError when it passes); yields how many were ahead on arrival."""
        with self._cond:
            ahead = int(self._running) + len(self._waiting)
            if self._running and len(self._waiting) >= self.max_waiting:
                raise BusyError(ahead + 1, self.max_waiting)
            ticket = next(self._tickets)
            self._waiting.append(ticket)
            try:
                while self._running or self._waiting[0] != ticket:
                    remaining = deadline.remaining()
                    if remaining <= 0.0:
                        now = int(self._running) + list(self._waiting).index(ticket)
                        raise deadline.exceeded(
                            "the queue",
                            found=f"{now} requests still ahead of it ({ahead} on arrival)",
                        )
                    self._cond.wait(remaining)
            except BaseException:
                self._waiting.remove(ticket)
                self._cond.notify_all()
                raise
            self._waiting.popleft()
            self._running = True
        try:
            yield ahead
        finally:
            with self._cond:
                self._running = False
                self._cond.notify_all()
