"""Each task of an evaluation in a fresh fork of its worker, so a trial depends on itself alone.

OMPL draws from one process-wide generator, seeded once (`motion.joint_planner.seed_ompl`).
A worker that runs trial after trial therefore gives each trial's arm motions the
numbers its earlier trials left: the same plan executed twice got another failure code
in 4 of 54 trials (stop 24). Here the worker itself never plans a motion. It loads the
compiled kernels once (`kernels.warm`, about a second), then forks a child per task. The
child starts from the same state every time, runs `trial.plan_group` or
`trial.run_trial`, pickles the result back through a pipe and exits, so the worker's
state never changes. A fork costs milliseconds; without `os.fork` (not POSIX), the task
runs in the worker as before.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from typing import Any

from handoff_core.evaluation import trial
from handoff_core.evaluation.spec import EvaluationError, TrialSpec

_warmed: list[bool] = []


def _warm_once() -> None:
    """Load the compiled kernels into this worker once, so no child loads them again."""
    if not _warmed:
        from handoff_core import kernels

        kernels.warm()
        _warmed.append(True)


def in_fork(fn: Callable[..., Any], *args: Any) -> Any:
    """`fn(*args)` run in a forked child of this process; its return value, or its
    exception raised here; EvaluationError when the child dies without an answer."""
    if not hasattr(os, "fork"):
        return fn(*args)
    _warm_once()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: answer through the pipe, then leave without cleanup
        status = 0
        try:
            os.close(read)
            try:
                answer = (True, fn(*args))
            except BaseException as exc:  # every failure goes back
                answer = (False, exc)
            try:
                data = pickle.dumps(answer)
            except Exception as exc:  # an unpicklable answer
                data = pickle.dumps((False, EvaluationError(f"unpicklable result: {exc!r}")))
            with os.fdopen(write, "wb") as pipe:
                pipe.write(data)
        except BaseException:  # the pipe broke: say so by the exit status
            status = 1
        finally:
            os._exit(status)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        data = pipe.read()
    _, status = os.waitpid(pid, 0)
    if not data:
        raise EvaluationError(
            f"the task's process {pid} ended without an answer (wait status {status})"
        )
    ok, value = pickle.loads(data)
    if not ok:
        raise value
    return value


def plan_group(spec: TrialSpec) -> trial.PlannedGroup:
    """`trial.plan_group` in a fresh fork."""
    return in_fork(trial.plan_group, spec)


def run_trial(spec: TrialSpec, planned: trial.PlannedGroup) -> dict:
    """`trial.run_trial` in a fresh fork."""
    return in_fork(trial.run_trial, spec, planned)
