"""Start-up and idle figures (issue 14): `handoff --help`, `plan --help`, the resting simulator.

- Wall time of `handoff --help` and `handoff plan --help` in a new process (median of
  5), target 0.3 s at a yardstick of 0.25 s, and whether PyBullet printed its banner.
- CPU share of a `SimDriver` at rest (the cube on the table, nothing commanded) over
  3 s, target under 5 % of a core.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

from benchmarks.hander import print_yardstick
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import SimDriver

TARGET_HELP = 0.3  # s at a yardstick of 0.25 s
RUNS = 5
BANNERS = ("pybullet build time", "argv[0]=")


def help_times(scale: float) -> None:
    print(f"{'command':>24} {'median [s]':>10} {'target [s]':>10} {'banner':>6}")
    for argv in (["--help"], ["plan", "--help"], ["trial", "--help"]):
        walls, banner = [], False
        for _ in range(RUNS):
            start = time.perf_counter()
            out = subprocess.run(
                [sys.executable, "-m", "handoff_core.cli", *argv],
                capture_output=True,
                text=True,
                check=True,
            )
            walls.append(time.perf_counter() - start)
            banner |= any(b in out.stdout + out.stderr for b in BANNERS)
        target = f"{TARGET_HELP * scale:.2f}" if argv[0] != "trial" else "-"
        print(
            f"{'handoff ' + ' '.join(argv):>24} {statistics.median(walls):>10.3f} "
            f"{target:>10} {'yes' if banner else 'no':>6}"
        )


def idle_simulator(seconds: float = 3.0) -> None:
    driver = SimDriver(load_scene(), obj=load_object("cube"))
    driver.start()
    try:
        end = time.monotonic() + 30.0
        while driver.idle_waits == 0 and time.monotonic() < end:
            time.sleep(0.05)
        steps = driver.steps
        t0, c0 = time.monotonic(), time.process_time()
        time.sleep(seconds)
        share = (time.process_time() - c0) / (time.monotonic() - t0)
        print(
            f"simulator at rest: {100 * share:.2f} % of a core over {seconds:.0f} s "
            f"(target < 5 %), {driver.steps - steps} physics steps meanwhile"
        )
    finally:
        driver.stop()


def main() -> None:
    scale = print_yardstick()
    help_times(scale)
    idle_simulator()


if __name__ == "__main__":
    main()
