"""IK figures (issue 14): the compiled descent (`ik_kernel`) against the Pinocchio reference.

    python -m benchmarks.ik [--objects cube,sphere] [--runs 3]

- Per IK query, both backends on the same 90 targets and random starts (the JACO and the
  Panda, a third of the targets moved off into unreachable poses, 4 restarts): median
  time per query and per LM iteration, and whether both gave the same outcome.
- A whole hander plan (n_h = 70,000, K_h = 6, `handoff plan`'s path, IK at the pick and at
  the handoff pose) with each backend: median wall time of `--runs` runs, their ratio,
  and whether the ranked grasps are the same.
The yardstick of the run is printed first; `main()` returns 0 (figures, never pass/fail).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from benchmarks.hander import object_pose, print_yardstick
from handoff_core.arm import ArmModel, load_arm
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.scene import load_scene

TARGETS = 90


def scene_arm(scene: str, role: str, backend: str) -> ArmModel:
    placement = load_scene(scene).arm(role)
    return load_arm(placement.urdf, load_gripper(placement.gripper).palm_link, backend)


def ik_queries(scene: str, role: str) -> None:
    arms = {b: scene_arm(scene, role, b) for b in ("numba", "pinocchio")}
    arm = arms["numba"]
    rng = np.random.default_rng(0)
    targets = []
    for i in range(TARGETS):
        X = arm.fk(arm.random_configuration(rng))
        if i % 3 == 1:
            X[:3, 3] += rng.normal(0.0, 0.15, 3)
        targets.append(X)
    rest = 0.5 * (arm.lower + arm.upper) if arm.nq > 6 else None
    results = {}
    for backend, model in arms.items():
        model.ik(targets[0], restarts=0, rest=rest)  # compiled / warmed
        times, out = [], []
        for i, X in enumerate(targets):
            t = time.perf_counter()
            out.append(model.ik(X, restarts=4, rng=np.random.default_rng(i), rest=rest))
            times.append(time.perf_counter() - t)
        results[backend] = (times, out)
    (tn, rn), (tp, rp) = results["numba"], results["pinocchio"]
    same = sum(
        a.success == b.success and a.iterations == b.iterations for a, b in zip(rn, rp, strict=True)
    )
    per_it = {b: sum(t) / max(1, sum(r.iterations for r in res)) for b, (t, res) in results.items()}
    print(
        f"  {role:8s} {arm.nq} joints ({scene}): median {1e3 * statistics.median(tn):.3f} ms "
        f"compiled, {1e3 * statistics.median(tp):.3f} ms Pinocchio (ratio "
        f"{statistics.median(tn) / statistics.median(tp):.2f}); per LM iteration "
        f"{1e6 * per_it['numba']:.1f} / {1e6 * per_it['pinocchio']:.1f} us; same outcome "
        f"and iterations {same}/{TARGETS} (solved {sum(r.success for r in rn)})"
    )


def plan_time(object_id: str, backend: str, runs: int) -> tuple[float, list]:
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene)
    planner.arm.backend = backend
    obj = load_object(object_id)
    X_BO = object_pose(scene, obj)
    times, grasps = [], []
    for _ in range(runs):
        t = time.perf_counter()
        result = planner.plan(obj, X_BO, HanderParams(n_iterations=70_000, k=6, seed=0))
        times.append(time.perf_counter() - t)
        grasps = [np.round(g.hander.X_OG, 9).tobytes() for g in result.grasps]
    return statistics.median(times), grasps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.ik", description=__doc__)
    parser.add_argument("--objects", default="cube,sphere")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args([] if argv is None else argv)  # `python -m benchmarks ik`
    print_yardstick()
    print("IK queries, the same targets and starts for both backends:")
    ik_queries("scenes/handoff.yaml", "hander")
    ik_queries("scenes/jaco_to_panda.yaml", "receiver")
    print(f"hander plan (n_h = 70,000, K_h = 6, seed 0), median of {args.runs}:")
    for object_id in args.objects.split(","):
        fast, fast_grasps = plan_time(object_id, "numba", args.runs)
        ref, ref_grasps = plan_time(object_id, "pinocchio", args.runs)
        print(
            f"  {object_id:15s} compiled IK {fast:6.2f} s, Pinocchio IK {ref:6.2f} s: ratio "
            f"{fast / ref:.2f}; same ranked grasps: {fast_grasps == ref_grasps}"
        )
    print_yardstick()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
