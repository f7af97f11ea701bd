"""Motion planning figures: IK success and time, OMPL planning time and success.

- IK: 1,000 random reachable palm poses X_BG = fk(q), q uniform within the JACO's joint
  limits, solved from a random start (ArmModel.ik, multi-start Levenberg-Marquardt).
  Anchor: TRAC-IK's published ~99 % success at about a millisecond on 6-DOF arms.
- Planning: 100 random reachable pre-grasp goals in the handoff scene (table, cube at
  rest, receiver at home): palm poses fk(q) of random collision-free configurations
  (1 cm clearance) whose palm lies above the table, planned from the hander's home by
  the full pipeline (IK -> OMPL RRTConnect -> simplification -> TOPP-RA -> dense check of
  the executed cubic curve). Reported: OMPL search time (median, p95), pipeline success,
  whole request time, failures by RejectionCode.

Targets: IK success >= 99 %, planning median <= 100 ms, planning success >= 99 %.
Run: `python -m benchmarks.motion` (or `run(report)` from a driver).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from handoff_core.motion import CheckMode, MotionPlanner
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose

N_IK = 1000
N_PLAN = 100
SEED = 20240605

Report = Callable[[str, float, str], None]


def _print_report(name: str, value: float, unit: str) -> None:
    print(f"{name:<34} {value:10.3f} {unit}")


def ik_figures(planner: MotionPlanner, n: int, rng: np.random.Generator) -> dict[str, float]:
    """IK success rate and median / p95 time [s] on n random reachable poses."""
    kin = planner.arm("hander").kinematics
    times, ok = [], 0
    for _ in range(n):
        X = kin.fk(kin.random_configuration(rng))
        t0 = time.perf_counter()
        result = kin.ik(X, rng=rng)
        times.append(time.perf_counter() - t0)
        ok += bool(result.success)
    return {
        "ik_success_rate": ok / n,
        "ik_median_s": float(np.median(times)),
        "ik_p95_s": float(np.percentile(times, 95)),
    }


def planning_figures(
    planner: MotionPlanner, n: int, rng: np.random.Generator
) -> tuple[dict[str, float], Counter]:
    """OMPL time (median, p95) [s], success rate and request time on n random goals."""
    scene = planner.scene
    cube = load_object(scene.object_spec)
    world = planner.home_world(cube.mesh, scene.object_pose_on_table(cube.vertices))
    checker = planner.checker("hander", world)
    entry = planner.arm("hander")
    kin = entry.kinematics
    X_WT, size = scene.table.X_WT, scene.table.size
    goals = []
    while len(goals) < n:
        q = kin.random_configuration(rng)
        X_BG = kin.fk(q)
        p_W = (entry.X_WB @ np.append(X_BG[:3, 3], 1.0))[:3]
        p_T = (invert_pose(X_WT) @ np.append(p_W, 1.0))[:3]
        over_table = np.all(np.abs(p_T[:2]) <= size[:2] / 2) and p_T[2] > size[2] / 2 + 0.05
        if over_table and checker.is_valid(q, CheckMode.FREE):
            goals.append(X_BG)
    ompl, total, ok, reasons = [], [], 0, Counter()
    for X_BG in goals:
        t0 = time.perf_counter()
        result = planner.plan_to_pose("hander", X_BG, world)
        total.append(time.perf_counter() - t0)
        if "planning" in result.stage_seconds:
            ompl.append(result.planning_seconds)
        ok += bool(result.success)
        reasons[result.code.name] += 1
    return (
        {
            "planning_success_rate": ok / n,
            "planning_median_s": float(np.median(ompl)) if ompl else float("nan"),
            "planning_p95_s": float(np.percentile(ompl, 95)) if ompl else float("nan"),
            "request_median_s": float(np.median(total)),
            "request_p95_s": float(np.percentile(total, 95)),
        },
        reasons,
    )


def run(report: Report | None = None) -> dict[str, float]:
    """Measure everything; report(name, value, unit) per figure (default: print)."""
    report = report or _print_report
    planner = MotionPlanner.from_scene(load_scene())
    rng = np.random.default_rng(SEED)
    figures = ik_figures(planner, N_IK, rng)
    report(f"IK success ({N_IK} poses)", 100 * figures["ik_success_rate"], "%")
    report("IK median time", 1e3 * figures["ik_median_s"], "ms")
    report("IK p95 time", 1e3 * figures["ik_p95_s"], "ms")
    plan, reasons = planning_figures(planner, N_PLAN, rng)
    figures.update(plan)
    report(f"planning success ({N_PLAN} goals)", 100 * plan["planning_success_rate"], "%")
    report("OMPL planning median", 1e3 * plan["planning_median_s"], "ms")
    report("OMPL planning p95", 1e3 * plan["planning_p95_s"], "ms")
    report("whole request median", 1e3 * plan["request_median_s"], "ms")
    report("whole request p95", 1e3 * plan["request_p95_s"], "ms")
    failures = {k: v for k, v in reasons.items() if k != RejectionCode.NONE.name}
    if failures:
        print(f"failures by rejection code: {failures}")
    return figures


def main() -> None:
    """Print the figures and the targets."""
    figures = run()
    print(
        "targets: IK success >= 99 %, planning median <= 100 ms, planning success >= 99 %: "
        + (
            "met"
            if figures["ik_success_rate"] >= 0.99
            and figures["planning_median_s"] <= 0.1
            and figures["planning_success_rate"] >= 0.99
            else "NOT met"
        )
    )


if __name__ == "__main__":
    main()
