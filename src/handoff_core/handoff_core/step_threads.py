"""How many threads the annealing's batch steps take, chosen by timing them.

`annealing_block.batch_steps` gives the same run to the bit with one thread or with
`kernel_threads()` (a step's rows split over threads, one parallel region a step), so
the choice changes only the wall time. On an idle 2-core machine the split wins (the
cube's steps 0.19 against 0.26 s). When the other core is busy (the evaluation's other
trial worker, the simulator, another node planning) each step's region waits for a
thread the scheduler has not run yet: a cube plan's steps took 17.5 s instead of 0.2 s
beside the evaluation's two workers, where one thread took 0.7 s.

So the process times its `batch_steps` calls per step in each mode (`ThreadChoice`, one
per thread count, shared by its runs: `process_choice`) and uses the faster. Now and then
it tries the other mode for one call (about 16 steps): the serial mode after
`SERIAL_PROBES[0]` calls, then twice as many, up to `SERIAL_PROBES[1]` (cheap: a serial
call is at most a few times slower than a split one on an idle machine), the split after
`SPLIT_PROBES[0]`, doubling up to `SPLIT_PROBES[1]` (dear on a busy machine: one split
call can cost more than a serial plan's steps). A change of winner starts the intervals
again.
"""

from __future__ import annotations

import threading

SERIAL_PROBES = (8, 64)
"""Calls [first, most] between two one-call tries of one thread while the split wins."""
SPLIT_PROBES = (16, 256)
"""Calls [first, most] between two one-call tries of the split while one thread wins."""
SMOOTHING = 0.5
"""Weight of a call's time per step in its mode's running estimate (a probe's time
replaces its mode's estimate: the last one is old)."""


class ThreadChoice:
    """The thread count of each `batch_steps` call (module docstring).

    `n_threads`: the most a call may use (`annealing_block.kernel_threads()`); with 1
    every call is serial. Ask `threads()` before a call; give `record` the count used,
    the steps it ran and its wall time [s]. Safe to share between threads (a lock).
    """

    def __init__(self, n_threads: int) -> None:
        self.n_threads = max(1, int(n_threads))
        self.split = True  # the mode in use: the split until one thread is timed faster
        self.per_step: dict[bool, float] = {}  # split? -> running seconds per step
        self.calls = 0
        self._lock = threading.Lock()
        self._restart()

    def _restart(self) -> None:
        first, most = SERIAL_PROBES if self.split else SPLIT_PROBES
        if len(self.per_step) < 2:  # the other mode is not timed yet: on the next call
            self.next_probe, self.interval = self.calls + 1, first
        else:
            self.next_probe, self.interval = self.calls + first, min(2 * first, most)

    @property
    def active(self) -> bool:
        """Whether there is a choice to make (more than one thread allowed)."""
        return self.n_threads > 1

    def threads(self) -> int:
        """The thread count for the next call: the faster mode, or the other when a probe
        is due."""
        if not self.active:
            return 1
        with self._lock:
            split = self.split != (self.calls >= self.next_probe)
        return self.n_threads if split else 1

    def record(self, used: int, steps: int, seconds: float) -> None:
        """A call given `used` threads ran `steps` batch steps in `seconds`."""
        if not self.active:
            return
        split = used > 1
        per_step = seconds / max(1, steps)
        with self._lock:
            self.calls += 1
            old = self.per_step.get(split)
            probe = split != self.split
            if old is None or probe:
                self.per_step[split] = per_step
            else:
                self.per_step[split] = SMOOTHING * per_step + (1.0 - SMOOTHING) * old
            if (
                len(self.per_step) == 2
                and (self.per_step[True] < self.per_step[False]) != self.split
            ):
                self.split = not self.split
                self._restart()
            elif probe:
                _, most = SERIAL_PROBES if self.split else SPLIT_PROBES
                self.next_probe = self.calls + self.interval
                self.interval = min(2 * self.interval, most)


_CHOICES: dict[int, ThreadChoice] = {}
_CHOICES_LOCK = threading.Lock()


def process_choice(n_threads: int) -> ThreadChoice:
    """This process's `ThreadChoice` for `n_threads` (one per count, kept for its life;
    for 1, a new one: no lock is taken where no choice is made, as in a forked worker)."""
    if n_threads <= 1:
        return ThreadChoice(1)
    with _CHOICES_LOCK:
        if n_threads not in _CHOICES:
            _CHOICES[n_threads] = ThreadChoice(n_threads)
        return _CHOICES[n_threads]
