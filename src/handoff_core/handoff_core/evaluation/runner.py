"""Runs an evaluation's trials in parallel and appends each to the store as it ends.

The work goes to a `concurrent.futures` executor: a local process pool (`workers`
spawned processes, the default), or, given `cluster` (a scheduler address such as
"tcp://10.0.0.5:8786"), an existing Dask distributed cluster through its
`concurrent.futures` interface (`Client.get_executor`). Dask rather than Ray: its
executor is the standard interface the local pool already uses, so one code path runs
both, and `distributed.LocalCluster` starts a real multi-process cluster in a test.

Each group (object, method, seed) is planned once (`trial.plan_group`, its plan written
to `DIR/plans/`), then its trials are submitted (`trial.run_trial`), each task in a fresh
fork of its worker (`isolated`), so a trial's outcome does not depend on the tasks its
worker ran before it. The main process
alone writes the store; at most two tasks per worker are in flight, trials of planned
groups before new plans, so results arrive from the start. Trials already in the store
are skipped (resumption); a group whose trials are all there is not planned again.
"""

from __future__ import annotations

import collections
import multiprocessing
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

from handoff_core.evaluation import isolated, trial
from handoff_core.evaluation.spec import EvaluationError, TrialSpec, groups
from handoff_core.evaluation.store import ResultStore
from handoff_core.evaluation.yardstick import yardstick
from handoff_core.paths import config_dir

RecordFn = Callable[[dict], None]
"""Called with every trial record once it is stored."""


@dataclass
class RunSummary:
    """What a run did: trials asked for, already stored (skipped), run now, wall time [s]."""

    requested: int
    skipped: int
    ran: int = 0
    errors: int = 0
    wall_time: float = 0.0
    records: list[dict] = field(default_factory=list)


def code_version() -> str | None:
    """The commit the planner's configuration comes from (`git describe --always
    --dirty` in the config directory's checkout), or None outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "-C", str(config_dir()), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def error_record(spec: TrialSpec, exc: BaseException) -> dict:
    """The record of a trial that could not run (its group's planning raised `exc`)."""
    return {
        **spec.to_dict(),
        "success": False,
        "failure": "ERROR",
        "failure_code": -1,
        "failed_phase": None,
        "message": f"{type(exc).__name__}: {exc}",
        "hander_success": False,
        "phases": [],
        "timing": {},
        "wall_time": 0.0,
        "finished_at": time.time(),
    }


def one_kernel_thread() -> None:
    """A local trial worker's annealing steps on one thread (`numba.set_num_threads`, read
    by `annealing_block.kernel_threads`): the workers already share the cores, and a
    step split over threads would take a core from the other worker's physics."""
    import numba

    numba.set_num_threads(1)


class _Executors:
    """The executor of a run and how many tasks to keep in flight; closes what it opened."""

    def __init__(self, workers: int, cluster: str | None) -> None:
        self.client = None
        if cluster is None:
            if workers < 1:
                raise EvaluationError(f"workers must be >= 1, got {workers}")
            context = multiprocessing.get_context("spawn")
            self.executor: Executor = ProcessPoolExecutor(
                workers, mp_context=context, initializer=one_kernel_thread
            )
            self.slots = 2 * workers
            return
        try:
            from distributed import Client

            self.client = Client(cluster, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise EvaluationError(
                f"cannot connect to the Dask scheduler {cluster!r}: {exc}"
            ) from None
        threads = sum(self.client.nthreads().values()) or 1
        self.executor = self.client.get_executor(pure=False)
        self.slots = 2 * threads

    def close(self) -> None:
        self.executor.shutdown(wait=True)
        if self.client is not None:
            self.client.close()


def run(
    specs: Sequence[TrialSpec],
    store: ResultStore,
    workers: int = 2,
    cluster: str | None = None,
    on_record: RecordFn | None = None,
    progress: bool = True,
    measure_yardstick: bool = True,
) -> RunSummary:
    """Run every trial of `specs` not yet in `store`; returns what was done.

    `progress`: a tqdm bar on stderr (trials done, rate, time left). A trial that raises
    in its worker, or whose group's planning raises, is stored with failure "ERROR".
    The run's summary goes to DIR/runs.jsonl with the yardstick measured before and
    after it (`measure_yardstick`, when the tool is there).
    """
    from tqdm import tqdm

    store.check_resumable(specs)
    before = yardstick() if measure_yardstick else None
    started = time.time()
    start = time.perf_counter()
    done = store.done()
    todo = [s for s in specs if s.key not in done]
    summary = RunSummary(requested=len(specs), skipped=len(specs) - len(todo))
    waiting_groups = collections.deque(groups(todo).values())
    ready: collections.deque = collections.deque()
    executors = _Executors(workers, cluster) if todo else None
    pending: dict[Future, tuple[str, object]] = {}
    bar = tqdm(total=len(todo), desc="trials", unit="trial", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)  # fmt: skip

    def store_record(record: dict) -> None:
        store.append(record)
        summary.ran += 1
        summary.errors += record["failure"] == "ERROR"
        summary.records.append(record)
        bar.update(1)
        if on_record is not None:
            on_record(record)

    try:
        while waiting_groups or ready or pending:
            while len(pending) < (executors.slots if executors else 0) and (
                ready or waiting_groups
            ):
                if ready:
                    spec, planned = ready.popleft()
                    f = executors.executor.submit(isolated.run_trial, spec, planned)
                    pending[f] = ("trial", spec)
                else:
                    members = waiting_groups.popleft()
                    pending[executors.executor.submit(isolated.plan_group, members[0])] = (
                        "plan",
                        members,
                    )
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for f in finished:
                kind, payload = pending.pop(f)
                exc = f.exception()
                if kind == "plan":
                    if exc is not None:
                        for spec in payload:
                            store_record(error_record(spec, exc))
                        continue
                    planned = f.result()
                    store.write_plan(payload[0], trial.plan_document(payload[0], planned))
                    ready.extend((spec, planned) for spec in payload)
                else:
                    store_record(f.result() if exc is None else error_record(payload, exc))
    finally:
        bar.close()
        if executors is not None:
            for f in pending:
                f.cancel()
            executors.close()
    summary.wall_time = time.perf_counter() - start
    if summary.ran:
        store.append_run(
            {
                "started": started,
                "wall_time": summary.wall_time,
                "requested": summary.requested,
                "skipped": summary.skipped,
                "ran": summary.ran,
                "errors": summary.errors,
                "workers": None if cluster else workers,
                "cluster": cluster,
                "yardstick_before": before,
                "yardstick_after": yardstick() if measure_yardstick else None,
                "code": code_version(),
            }
        )
    return summary
