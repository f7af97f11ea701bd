"""Re-plan and placement benchmark (issue 10, thesis §6.3): full handoffs with each on or off.

    python -m benchmarks.replan [--seeds 1,2,3] [--objects cube,sphere] [--n 20000]
                                [--configs on/on,off/on,on/off,off/off] [--json out.json]
                                [--replan-only]

For each (object, seed) Algorithm 1 plans once (n_h = n_r = `--n`, K_h = K_r = 6) for the
object resting on the table, and the same plan is executed from rank 1 in every
configuration "replan/placement": replan on (the receivers re-planned on the held object,
warm-started from the plan's, with the receiver's IK in the search) or off (the plan's
receivers); placement optimize (on) or the scene's fixed pose (off). Prints the success
of each configuration with its failure codes, an object x seed table per configuration,
and, for every warm re-plan, the same search run cold (the whole n_r, no seeds, same held
grasp, same IK) beside it: wall time, cost evaluations until the cold run's best cost was
reached, and both best costs; then the yardstick of the run. `main()` returns 0 (figures,
never pass/fail).

`--replan-only` skips the executions: for each (object, seed) the hander's first grasp
planned at the scene's handoff pose and its receivers, the object then displaced in the
palm by `DISPLACEMENT` (10 mm, 10 deg: what the executed handoffs measure), and the
warm re-plan (a quarter of n_r, `replan_fraction`) against the cold one (n_r), both with
the receiver's IK at the handoff pose, timed as above.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmarks.hander import print_yardstick
from handoff_core.execution import ExecutionParams, HandoffResult
from handoff_core.execution.cli import stdout_to_stderr
from handoff_core.execution.executive import HandoffExecutive, plan_for_pose
from handoff_core.execution.receiver_port import (
    LocalReceivers,
    ReceiverReply,
    ReceiverRequest,
)
from handoff_core.objects import KNOWN_OBJECT_IDS
from handoff_core.obstacles import HanderObstacle
from handoff_core.receiver_planner import ReceiverPlanner as _Planner
from handoff_core.transforms import invert_pose, make_pose, rotvec_to_matrix

CONFIGS = ("on/on", "off/on", "on/off", "off/off")
"""replan/placement: both on, re-plan off, placement off, both off."""
DISPLACEMENT = make_pose(rotvec_to_matrix([0.0, math.radians(10.0), 0.0]), [0.006, -0.008, 0.0])
"""X_GO planned -> held of `--replan-only`: 10 mm and 10 deg."""


@dataclass
class ReplanTiming:
    """One warm re-plan and the same re-plan cold, on the same held grasp.

    warm_seconds / cold_seconds [s]: the whole evaluation (annealing with the receiver's
    IK checks, closing, GWS, hulls) warm (the executive's: seeded, `replan_fraction` of
    n_r) and cold (n_r); warm_pairs / cold_pairs: receivers found; warm_best_q /
    cold_best_q: the best pair quality q_r (-inf: none). Without IK checks (the cost
    landscape alone, as tests/core/test_replan.py): warm_to_cold_best / cold_to_cold_best,
    the cost evaluations each search (both with the whole n_r) took to reach the cold
    search's final best cost (-1: never), and the two best costs.
    """

    object: str
    seed: int
    warm_seconds: float
    cold_seconds: float
    warm_pairs: int
    cold_pairs: int
    warm_best_q: float
    cold_best_q: float
    warm_to_cold_best: int
    cold_to_cold_best: int
    warm_best: float
    cold_best: float


def evaluations_to(history_evaluations: np.ndarray, history_best: np.ndarray, cost: float) -> int:
    """Cost evaluations until the best cost first reached `cost` (-1: never)."""
    hit = np.flatnonzero(np.asarray(history_best) <= cost + 1e-12)
    return int(history_evaluations[hit[0]]) if hit.size else -1


def _best_q(reply: ReceiverReply) -> float:
    return max((p.pair_quality for p in reply.pairs), default=-math.inf)


class MeasuringReceivers:
    """A LocalReceivers that, for each warm request, also runs the re-plan cold and the
    two searches without IK (`ReplanTiming`); the executive gets the warm reply."""

    def __init__(self, inner: LocalReceivers, n_cold: int, out: list[ReplanTiming], tag):
        self.inner, self.n_cold, self.out, self.tag = inner, n_cold, out, tag

    def evaluate(self, request: ReceiverRequest) -> ReceiverReply:
        reply = self.inner.evaluate(request)
        if request.warm_start:
            self.out.append(self._compare(request, reply))
        return reply

    def _compare(self, request: ReceiverRequest, warm: ReceiverReply) -> ReplanTiming:
        cold_params = replace(request.params, n_iterations=self.n_cold)
        cold = self.inner.evaluate(replace(request, params=cold_params, warm_start=()))
        planner: _Planner = self.inner.planner
        held = request.held
        hander = HanderObstacle(self.inner.hander_gripper, held.X_OG, held.q_fingers)
        _, warm_search = planner.search(request.obj, hander, cold_params, None, request.warm_start)
        _, cold_search = planner.search(request.obj, hander, cold_params)
        cold_best = float(cold_search.costs[0]) if cold_search.costs.size else math.inf
        return ReplanTiming(
            *self.tag,
            warm.seconds,
            cold.seconds,
            len(warm.pairs),
            len(cold.pairs),
            _best_q(warm),
            _best_q(cold),
            evaluations_to(warm_search.history_evaluations, warm_search.history_best, cold_best),
            evaluations_to(cold_search.history_evaluations, cold_search.history_best, cold_best),
            float(warm_search.costs[0]) if warm_search.costs.size else math.inf,
            cold_best,
        )


def replan_only(
    objects: Sequence[str], seeds: Sequence[int], n: int, progress=None
) -> list[ReplanTiming]:
    """Warm against cold re-plans of displaced planned grasps, no execution (`--replan-only`)."""
    from handoff_core.execution.receiver_port import warm_seeds
    from handoff_core.hander_planner import HanderPlanner
    from handoff_core.motion.pipeline import MotionPlanner
    from handoff_core.objects import load_object
    from handoff_core.params import HanderParams, ReceiverParams
    from handoff_core.scene import load_scene

    scene = load_scene()
    hander = HanderPlanner.from_scene(scene, "hander")
    motion = MotionPlanner.from_scene(scene)
    inner = LocalReceivers(
        _Planner.from_scene(scene, "receiver"),
        hander.gripper,
        motion.arm("receiver").kinematics,
        scene.arm("receiver").X_WB,
    )
    fraction = ExecutionParams().replan_fraction
    timings: list[ReplanTiming] = []
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.X_WO_handoff
    for name in objects:
        obj = load_object(name)
        for seed in seeds:
            plan = hander.plan(obj, X_BO, HanderParams(n_iterations=n, k=1, seed=seed))
            grasp = plan.grasps[0].hander
            angle = scene.target_angle()
            params = ReceiverParams(n_iterations=n, k=6, seed=seed, target_angle=angle)
            pairs = inner.planner.evaluate(obj, grasp, hander.gripper, params).pairs
            held = replace(grasp, X_OG=invert_pose(invert_pose(grasp.X_OG) @ DISPLACEMENT))
            warm = warm_seeds(pairs, grasp.X_OG, held.X_OG)
            request = ReceiverRequest(
                obj, held, replace(params, n_iterations=int(fraction * n)), warm, scene.X_WO_handoff
            )
            measure = MeasuringReceivers(inner, n, timings, (name, seed))
            measure.evaluate(request)
            if progress is not None:
                progress(timings[-1])
    return timings


def config_params(config: str, seed: int, n: int) -> ExecutionParams:
    """ExecutionParams of one "replan/placement" configuration."""
    replan, placement = config.split("/")
    return ExecutionParams(
        seed=seed,
        n_hander=n,
        n_receiver=n,
        rank=1,
        replan_receivers=replan == "on",
        replan_warm=replan == "on",
        replan_ik=replan == "on",
        placement="optimize" if placement == "on" else "fixed",
    )


def run(
    objects: Sequence[str],
    seeds: Sequence[int],
    n: int,
    configs: Sequence[str],
    progress=None,
    timings: list[ReplanTiming] | None = None,
) -> tuple[dict[str, list[HandoffResult]], list[ReplanTiming]]:
    """Every configuration for every (object, seed), one plan per (object, seed); the
    warm/cold re-plan comparisons are appended to `timings` as they are made."""
    results: dict[str, list[HandoffResult]] = {c: [] for c in configs}
    timings = [] if timings is None else timings
    for obj in objects:
        for seed in seeds:
            plans: dict = {}
            for config in configs:
                params = config_params(config, seed, n)
                with stdout_to_stderr():
                    ex = HandoffExecutive(obj, params)
                    ex.receivers = MeasuringReceivers(ex.receivers, n, timings, (obj, seed))

                    def plan(X_WO, ex=ex, params=params, plans=plans):
                        if "plan" not in plans:  # the rest pose is the same in every run
                            plans["plan"] = plan_for_pose(ex.scene, ex.obj, X_WO, params)
                        return plans["plan"]

                    result = ex.run(plan)
                results[config].append(result)
                if progress is not None:
                    progress(config, result)
    return results, timings


def summary(results: dict[str, list[HandoffResult]]) -> str:
    """Success per configuration, with its failure codes."""
    lines = ["| replan / placement | success | failure codes |", "|---|---|---|"]
    for config, rs in results.items():
        ok = sum(r.success for r in rs)
        codes = Counter(r.failure.name for r in rs if not r.success)
        text = ", ".join(f"{k} {v}" for k, v in codes.most_common()) or "-"
        lines.append(f"| {config} | {ok}/{len(rs)} | {text} |")
    return "\n".join(lines)


def table(rs: list[HandoffResult], objects: Sequence[str], seeds: Sequence[int]) -> str:
    """One configuration: object x seed (ok with the receiver's source, or the failure)."""
    by = {(r.object, r.seed): r for r in rs}
    lines = [
        "| object | " + " | ".join(f"seed {s}" for s in seeds) + " |",
        "|" + "---|" * (len(seeds) + 1),
    ]
    for obj in objects:
        cells = []
        for s in seeds:
            r = by.get((obj, s))
            if r is None:
                cells.append("-")
            elif r.success:
                cells.append(f"ok ({r.receiver_source}, score {r.handoff_pose_score:.2f})")
            else:
                where = r.failed_phase.value if r.failed_phase else "-"
                cells.append(f"{r.failure.name} ({where})")
        lines.append(f"| {obj} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def shifts(results: dict[str, list[HandoffResult]]) -> str:
    """How far the object moved in the hander's palm (all runs that measured it)."""
    mm = [1e3 * r.object_shift_in_hand for rs in results.values() for r in rs]
    deg = [np.degrees(r.object_turn_in_hand) for rs in results.values() for r in rs]
    mm = [v for v in mm if np.isfinite(v)]
    deg = [v for v in deg if np.isfinite(v)]
    if not mm:
        return "no shift measured"
    return (
        f"object shift in the hander's palm: median {statistics.median(mm):.1f} mm "
        f"(max {max(mm):.1f}), turn median {statistics.median(deg):.1f} deg "
        f"(max {max(deg):.1f}) over {len(mm)} runs"
    )


def replan_times(timings: list[ReplanTiming]) -> str:
    """Warm against cold re-plans of the same held grasps."""
    if not timings:
        return "no warm re-plan ran"
    lines = [
        "| object | seed | warm s | cold s | pairs warm / cold | best q_r warm / cold "
        "| evals to the cold best, warm / cold (no IK) |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in timings:
        lines.append(
            f"| {t.object} | {t.seed} | {t.warm_seconds:.2f} | {t.cold_seconds:.2f} | "
            f"{t.warm_pairs} / {t.cold_pairs} | {t.warm_best_q:.3f} / {t.cold_best_q:.3f} | "
            f"{t.warm_to_cold_best} / {t.cold_to_cold_best} |"
        )
    ratio = [t.warm_seconds / t.cold_seconds for t in timings if t.cold_seconds > 0]
    reached = [t for t in timings if t.warm_to_cold_best >= 0]
    fewer = sum(t.warm_to_cold_best < t.cold_to_cold_best for t in reached)
    evals = [t.warm_to_cold_best / t.cold_to_cold_best for t in reached if t.cold_to_cold_best]
    lines.append(
        f"\nwarm / cold wall time of the re-plan: median {statistics.median(ratio):.2f} "
        f"(min {min(ratio):.2f}, max {max(ratio):.2f}, {len(timings)} re-plans); without IK "
        f"the warm search reached the cold search's best cost in {len(reached)} of "
        f"{len(timings)}, in fewer evaluations in {fewer}"
        + (f" (median {statistics.median(evals):.2f} of the cold's)" if evals else "")
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(prog="benchmarks.replan", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds")
    parser.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS))
    parser.add_argument("--n", type=int, default=20_000, help="n_h = n_r")
    parser.add_argument("--configs", default=",".join(CONFIGS), help="replan/placement pairs")
    parser.add_argument("--json", help="also write every result to this JSON file")
    parser.add_argument("--replan-only", action="store_true", help="time re-plans, no execution")
    args = parser.parse_args([] if argv is None else argv)  # `python -m benchmarks replan`
    objects = [o for o in args.objects.split(",") if o]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    configs = [c for c in args.configs.split(",") if c]
    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        parser.error(f"unknown configurations {bad}; choose from {', '.join(CONFIGS)}")
    start = time.perf_counter()
    timings: list[ReplanTiming] = []
    printed: list[ReplanTiming] = []
    if args.replan_only:
        timings = replan_only(objects, seeds, args.n, lambda t: print(t, file=sys.stderr))
        print(f"## Re-plan warm against cold, displaced planned grasps (n_r = {args.n})\n")
        print(replan_times(timings))
        print()
        print_yardstick()
        print(f"\n{len(timings)} re-plans in {time.perf_counter() - start:.0f} s")
        if args.json:
            Path(args.json).write_text(json.dumps([t.__dict__ for t in timings], indent=2))
        return 0

    def progress(config: str, r: HandoffResult) -> None:
        status = "ok" if r.success else f"{r.failure.name}: {r.message[:140]}"
        print(
            f"  [{config}] {r.object} seed {r.seed}: {status} ({r.timing.get('total', 0):.1f} s)"
            f" receiver {r.receiver_source or '-'}, pose score {r.handoff_pose_score:.2f}",
            file=sys.stderr,
            flush=True,
        )
        for t in timings[len(printed) :]:
            printed.append(t)
            print(
                f"  [{config}] {t.object} seed {t.seed} re-plan: warm {t.warm_seconds:.2f} s, "
                f"cold {t.cold_seconds:.2f} s; evaluations to the cold best: warm "
                f"{t.warm_to_cold_best}, cold {t.cold_to_cold_best}",
                file=sys.stderr,
                flush=True,
            )

    results, _ = run(objects, seeds, args.n, configs, progress, timings)
    print(f"## Re-plan and placement, rank 1 (n_h = n_r = {args.n}, K_h = K_r = 6)\n")
    print(summary(results))
    for config, rs in results.items():
        print(f"\n### replan / placement = {config}\n")
        print(table(rs, objects, seeds))
    print()
    print(shifts(results))
    print("\n### Re-plan: warm against cold on the same held grasp\n")
    print(replan_times(timings))
    print()
    print_yardstick()
    print(f"\n{sum(map(len, results.values()))} handoffs in {time.perf_counter() - start:.0f} s")
    if args.json:
        doc = {
            "results": {c: [r.to_dict() for r in rs] for c, rs in results.items()},
            "replans": [t.__dict__ for t in timings],
        }
        Path(args.json).write_text(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
