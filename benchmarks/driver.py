"""The simulator driver's step cost with and without the step monitor (issue 9).

A `SimDriver` with both arms of the scene and the cube on the table, stepping as fast as
it can (`real_time=False`) through a `WaitTask` of `SIM_SECONDS` of simulated time: wall
time per physics step [ms] and the real-time factor (simulated / wall seconds; the
driver keeps up with real time at 480 Hz while it is above 1) with the `StepMonitor`
(robot-robot contacts and distance, support contacts, slip, after every step) and
without it. Medians of `RUNS` runs, monitor and no monitor interleaved in the same run
so that the ratio is measured under the same load.
"""

from __future__ import annotations

import statistics
import time

from benchmarks.hander import print_yardstick
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import SimDriver
from handoff_core.sim.tasks import WaitTask

SIM_SECONDS = 2.0
RUNS = 5


def step_cost(monitor: bool) -> tuple[float, float]:
    """(wall time per step [s], real-time factor) of one busy run."""
    driver = SimDriver(
        load_scene(),
        ["hander", "receiver"],
        obj=load_object("cube"),
        real_time=False,
        monitor=monitor,
    )
    driver.start()
    try:
        driver.run_task(WaitTask(0.5))  # the object settles first
        steps, start = driver.steps, time.perf_counter()
        driver.run_task(WaitTask(SIM_SECONDS))
        wall = time.perf_counter() - start
        return wall / (driver.steps - steps), SIM_SECONDS / wall
    finally:
        driver.stop()


def main() -> None:
    print_yardstick()
    figures: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    for _ in range(RUNS):
        for monitor in (False, True):
            figures[monitor].append(step_cost(monitor))
    print(f"{'step monitor':>12} {'ms / step':>10} {'real-time factor':>17}")
    medians = {}
    for monitor in (False, True):
        per_step = statistics.median(f[0] for f in figures[monitor])
        factor = statistics.median(f[1] for f in figures[monitor])
        medians[monitor] = per_step
        print(f"{'on' if monitor else 'off':>12} {1e3 * per_step:>10.3f} {factor:>17.2f}")
    print(f"monitor / no monitor step cost: {medians[True] / medians[False]:.2f}")


if __name__ == "__main__":
    main()
