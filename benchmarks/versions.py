"""Two versions of the planner timed against each other (issue 14): the ratio of a change.

    git worktree add /tmp/before <commit>
    python -m benchmarks.versions /tmp/before/src/handoff_core src/handoff_core

- Each round runs, object by object, one process per version, alternated (`--rounds`,
  default 3), with its `handoff_core` tree first on PYTHONPATH: the hander plan
  (n_h = 70,000, K_h = 6, seed 0; the median of `--hander-runs` after one warm-up
  plan of the object) and all of Algorithm 1 (n_r = 70,000, K_r = 6, 2 workers; the
  median of `--alg1-runs`, after one short warm-up of the process) for the six
  Table 5.1 objects and the 1,280-face mesh (`hander.mesh_object`).
- Prints, per object, the medians over the rounds for both versions and their ratio
  (second / first), whether both planned the same ranked grasps (their Q_p and hander
  palm poses to 1e-9), and the yardstick before and after.
Machines of one kind drift in speed within minutes (the yardstick read 0.10-0.19 s in
one hour; one process per version for all objects gave ratios scattered by +-30 %),
so the versions alternate every few seconds, and only the ratios of one run mean
anything.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.hander import print_yardstick

ROOT = Path(__file__).resolve().parents[1]
OBJECTS = "small_box,large_box,small_cylinder,large_cylinder,cube,sphere,mesh"


def measure(objects: list[str], hander_runs: int, alg1_runs: int) -> dict:
    """{object: {hander, alg1 [s], grasps: [(Q_p, p_OG)]}} in this process's handoff_core."""
    import numpy as np

    from benchmarks.hander import mesh_object, object_pose
    from handoff_core.algorithm1 import plan_handoff
    from handoff_core.hander_planner import HanderParams, HanderPlanner
    from handoff_core.objects import load_object
    from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
    from handoff_core.scene import load_scene

    scene = load_scene()
    hander = HanderPlanner.from_scene(scene, "hander")
    receiver = ReceiverPlanner.from_scene(scene, "receiver")

    def hander_params(n: int = 70_000) -> HanderParams:
        return HanderParams(n_iterations=n, k=6, seed=0)

    def receiver_params(n: int = 70_000) -> ReceiverParams:
        return ReceiverParams(n_iterations=n, k=6, seed=0, target_angle=scene.target_angle())

    cube = load_object("cube")  # warm-up: a tree's first use compiles its kernels
    plan_handoff(hander, receiver, cube, object_pose(scene, cube), hander_params(2_000),
                 receiver_params(2_000), workers=2)  # fmt: skip
    out = {}
    for name in objects:
        obj = mesh_object() if name == "mesh" else load_object(name)
        X_BO = object_pose(scene, obj)

        hander.plan(obj, X_BO, hander_params())  # warm-up: the object's first plan
        walls = []
        for _ in range(hander_runs):
            start = time.perf_counter()
            hander.plan(obj, X_BO, hander_params())
            walls.append(time.perf_counter() - start)
        alg1, plan = [], None
        for _ in range(alg1_runs):
            start = time.perf_counter()
            plan = plan_handoff(
                hander, receiver, obj, X_BO, hander_params(), receiver_params(), workers=2
            )
            alg1.append(time.perf_counter() - start)
        grasps = [(g.Q_p, np.asarray(g.hander.X_OG)[:3, 3].tolist()) for g in plan.grasps]
        out[name] = {
            "hander": statistics.median(walls),
            "alg1": statistics.median(alg1),
            "grasps": grasps,
        }
    return out


def _run(core: Path, objects: str, args: argparse.Namespace) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(core.resolve()), str(ROOT), env.get("PYTHONPATH", "")])
    command = [
        *(sys.executable, "-m", "benchmarks.versions", "--measure", objects),
        *("--hander-runs", str(args.hander_runs), "--alg1-runs", str(args.alg1_runs)),
    ]
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{core}: exit {done.returncode}\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _same(a: list, b: list) -> bool:
    if len(a) != len(b):
        return False
    for (q_a, p_a), (q_b, p_b) in zip(a, b, strict=True):
        if abs(q_a - q_b) > 1e-9 * max(1.0, abs(q_a)):
            return False
        if max(abs(x - y) for x, y in zip(p_a, p_b, strict=True)) > 1e-9:
            return False
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.versions", description=__doc__)
    parser.add_argument("first", nargs="?", type=Path, help="handoff_core tree (the baseline)")
    parser.add_argument("second", nargs="?", type=Path, help="handoff_core tree (the change)")
    parser.add_argument("--objects", default=OBJECTS, help="comma-separated ids ('mesh')")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--hander-runs", type=int, default=3)
    parser.add_argument("--alg1-runs", type=int, default=2)
    parser.add_argument("--measure", metavar="OBJECTS", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args.measure.split(","), args.hander_runs, args.alg1_runs)))
        return 0
    if args.first is None or args.second is None:
        parser.error("give two handoff_core trees")
    for core in (args.first, args.second):
        if not (core / "handoff_core" / "__init__.py").is_file():
            parser.error(f"{core} holds no handoff_core package")
    print_yardstick()
    objects = args.objects.split(",")
    runs: dict[str, list[dict]] = {k: [{} for _ in range(args.rounds)] for k in ("first", "second")}
    for r in range(args.rounds):
        for name in objects:  # one short process per version and object: the machine's
            for key, core in (("first", args.first), ("second", args.second)):  # drift
                print(f"round {r + 1}/{args.rounds}: {name}, {core}", file=sys.stderr, flush=True)
                runs[key][r].update(_run(core, name, args))
    print(f"medians of {args.rounds} rounds; second / first")
    print(
        f"{'object':>16} {'hander [s]':>17} {'ratio':>6} {'Algorithm 1 [s]':>17} {'ratio':>6} same"
    )
    for name in objects:
        h = [statistics.median(run[name]["hander"] for run in runs[k]) for k in runs]
        a = [statistics.median(run[name]["alg1"] for run in runs[k]) for k in runs]
        same = all(
            _same(x[name]["grasps"], y[name]["grasps"])
            for x, y in zip(runs["first"], runs["second"], strict=True)
        )
        print(
            f"{name:>16} {h[0]:>8.2f} {h[1]:>8.2f} {h[1] / h[0]:>5.2f}x "
            f"{a[0]:>8.2f} {a[1]:>8.2f} {a[1] / a[0]:>5.2f}x {same}"
        )
    print_yardstick()
    return 0


if __name__ == "__main__":
    sys.exit(main())
