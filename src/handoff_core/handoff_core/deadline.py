"""Time bounds of one request: a deadline on the monotonic clock, and its default from n.

A planner request is bounded in time: the deadline d [s] counts from when the request
is taken up (`Deadline.start`). `Deadline.progress` wraps a planner's progress callback
(`handoff_core.progress.ProgressFn`, called regularly by the annealing) so that the plan
stops with `DeadlineExceededError` once d has passed, naming the stage, how much of it was
done and the best figure found so far; `Deadline.check` does the same between stages.

The default deadline grows with the work requested (`default_deadline`):

    d(n) = DEFAULT_BASE + DEFAULT_PER_ITERATION * n                                (D.1)

with n the annealing iterations the request asks for (n_h, plus K_h n_r when the
receivers are evaluated one after the other). DEFAULT_PER_ITERATION = 200 us is about
seven times the measured hander t_i (27 us per iteration, README "Measured"), so a
loaded machine still finishes; DEFAULT_BASE = 30 s covers closing, the GWS, IK, the
messages and a machine shared with other work (a small-n plan takes about a second).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from handoff_core.errors import DeadlineExceededError, PlanningError
from handoff_core.progress import ProgressFn

DEFAULT_BASE = 30.0
"""Seconds of (D.1) independent of n."""
DEFAULT_PER_ITERATION = 2.0e-4
"""Seconds per annealing iteration in (D.1)."""
MAX_DEADLINE = 86_400.0
"""Largest deadline accepted [s] (one day)."""


def default_deadline(iterations: int) -> float:
    """(D.1): the deadline [s] of a request of `iterations` annealing iterations."""
    return min(MAX_DEADLINE, DEFAULT_BASE + DEFAULT_PER_ITERATION * max(int(iterations), 0))


def check_deadline(seconds: float, what: str = "deadline") -> float:
    """`seconds` as a float if it is a finite number in [0, MAX_DEADLINE], else PlanningError."""
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        raise PlanningError(f"{what} must be a number of seconds, got {seconds!r}") from None
    if not math.isfinite(value) or not 0.0 <= value <= MAX_DEADLINE:
        raise PlanningError(
            f"{what} must be in [0, {MAX_DEADLINE:g}] s (0: default), got {value!r}"
        )
    return value


def choose_deadline(requested: float, parameter: float, iterations: int) -> float:
    """The deadline [s] of a request: `requested` if > 0, else `parameter` if > 0, else (D.1).

    Both are checked (`check_deadline`); `iterations` is the n of (D.1).
    """
    requested = check_deadline(requested, "deadline")
    parameter = check_deadline(parameter, "deadline parameter")
    if requested > 0.0:
        return requested
    if parameter > 0.0:
        return parameter
    return default_deadline(iterations)


class Deadline:
    """`seconds` from `start` (default: now) on `clock` (default `time.monotonic`)."""

    def __init__(
        self,
        seconds: float,
        start: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.seconds = check_deadline(seconds)
        self.clock = clock
        self.start = clock() if start is None else start
        self.at = self.start + self.seconds

    def elapsed(self) -> float:
        """Seconds since `start`."""
        return self.clock() - self.start

    def remaining(self) -> float:
        """Seconds left (negative once passed)."""
        return self.at - self.clock()

    def passed(self) -> bool:
        """The deadline has passed."""
        return self.clock() >= self.at

    def exceeded(
        self, stage: str, fraction: float = 0.0, best: float = math.nan, found: str = ""
    ) -> DeadlineExceededError:
        """The DeadlineExceededError of this deadline passing in `stage` (not raised)."""
        so_far = found or (
            f"best {'Q_r' if stage == 'receivers' else 'cost'} {best:.4g} so far"
            if math.isfinite(best)
            else "nothing found yet"
        )
        return DeadlineExceededError(
            f"deadline of {self.seconds:.3g} s passed after {self.elapsed():.2f} s, "
            f"during {stage} at {100.0 * fraction:.0f}%: {so_far}",
            stage,
            fraction,
            best,
        )

    def check(
        self, stage: str, fraction: float = 0.0, best: float = math.nan, found: str = ""
    ) -> None:
        """Raise `exceeded(...)` if the deadline has passed."""
        if self.passed():
            raise self.exceeded(stage, fraction, best, found)

    def progress(self, inner: ProgressFn | None = None) -> ProgressFn:
        """A progress callback that calls `inner`, then stops the plan once the deadline passed."""

        def progress(stage: str, fraction: float, best: float) -> None:
            if inner is not None:
                inner(stage, fraction, best)
            self.check(stage, fraction, best)

        return progress
