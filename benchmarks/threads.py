"""The annealing's batch steps split over threads, on one thread, or timed (issue 14).

`step_threads.ThreadChoice` picks, call by call, whether `batch_steps` splits a step's
rows over the threads or runs them on one; the plan is the same either way. This times
a cube hander plan (n_h = 70,000, K_h = 6, seed 1) in this process in each mode:

- `split`: every call split over `kernel_threads()` threads (stop 35's steps);
- `timed`: the process's `ThreadChoice` (the default);
- `one thread`: every call serial;

alternated, `ROUNDS` rounds, beside 0, 1 and 2 busy processes (a Python loop each: the
other core taken by another node, trial or simulator). Prints the medians, the share of
the timed calls that were split, and the yardstick before and after.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

from benchmarks.hander import print_yardstick
from handoff_core import annealing, step_threads
from handoff_core import annealing_block as ab
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import HanderParams
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose

ROUNDS = {0: 5, 1: 5, 2: 3}
"""Rounds per number of busy processes."""


class _Split(step_threads.ThreadChoice):
    def threads(self) -> int:
        return self.n_threads

    def record(self, used: int, steps: int, seconds: float) -> None:
        pass


class _Serial(_Split):
    def threads(self) -> int:
        return 1


class _Counted(step_threads.ThreadChoice):
    """The process's choice, counting the calls it split."""

    split_calls = 0
    calls = 0

    def record(self, used: int, steps: int, seconds: float) -> None:
        _Counted.calls += 1
        _Counted.split_calls += used > 1
        super().record(used, steps, seconds)


def main() -> None:
    n = ab.kernel_threads()
    print_yardstick()
    if n < 2:
        print(f"kernel_threads() = {n}: nothing to choose (NUMBA_NUM_THREADS, one core)")
        return
    scene = load_scene()
    obj = load_object("cube")
    planner = HanderPlanner.from_scene(scene)
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
    planner.plan(obj, X_BO, HanderParams(seed=1, n_iterations=2000))  # load the kernels
    timed = _Counted(n)
    modes = {"split": lambda _n: _Split(n), "timed": lambda _n: timed, "one thread": _Serial}
    original = annealing.process_choice
    try:
        for busy in sorted(ROUNDS):
            loops = [
                subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)
            ]
            try:
                times: dict[str, list[float]] = {m: [] for m in modes}
                grasps = set()
                _Counted.calls = _Counted.split_calls = 0
                for _ in range(ROUNDS[busy]):
                    for name, choice in modes.items():
                        annealing.process_choice = choice
                        t = time.perf_counter()
                        plan = planner.plan(obj, X_BO, HanderParams(seed=1))
                        times[name].append(time.perf_counter() - t)
                        grasps.add(tuple(round(g.hander.quality, 12) for g in plan.grasps))
            finally:
                for loop in loops:
                    loop.kill()
            medians = ", ".join(f"{m} {statistics.median(v):.3f} s" for m, v in times.items())
            share = _Counted.split_calls / max(1, _Counted.calls)
            print(
                f"{busy} busy: {medians} (medians of {ROUNDS[busy]}; max of split "
                f"{max(times['split']):.2f} s); timed calls split {100 * share:.0f} %; "
                f"{'the same grasps' if len(grasps) == 1 else 'DIFFERENT GRASPS'} in every mode"
            )
    finally:
        annealing.process_choice = original
    print_yardstick()
