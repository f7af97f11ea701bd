"""Full handoff per scene: JACO to JACO, JACO to Panda and Panda to JACO side by side (issue 11).

    python -m benchmarks.scenes [--scenes handoff,jaco_to_panda,panda_to_jaco]
                                [--seeds 1,2,3] [--objects cube,sphere,...] [--n 70000]
                                [--replan on|cold|off] [--placement optimize|fixed]
                                [--json out.json]

For every scene (config/scenes/<name>.yaml) each (object, seed) is planned with
Algorithm 1 (n_h = n_r = `--n`, by default the handoff_executive node's 20,000; K_h = K_r
= 6) for the object resting on the table, then executed in PyBullet from rank 1 down the
ranking (`handoff_core.execution`, the same run as `benchmarks.handoff`: hander grasp,
carry, receiver grasp, release and retreat, place), with the receivers re-planned and the
handoff pose chosen as `handoff execute` and the handoff_executive node do by default
(`--replan`, `--placement`). Prints per scene the object x seed table (ok with the hander
rank used, or the failure code and its phase) and the failure codes with
their reasons, then one summary row per scene (successes, failure codes, median wall
time of a handoff), and the machine's yardstick (`../shared/tools/yardstick.py`) beside
them. The default scene `handoff` is the JACO-to-JACO figure the other two are read
against. `main()` returns 0 (figures, never pass/fail).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import yaml

from benchmarks.hander import print_yardstick
from benchmarks.handoff import failures, table
from handoff_core.cli_defaults import EXECUTE
from handoff_core.execution import ExecutionParams, HandoffResult, run_handoff
from handoff_core.execution.cli import stdout_to_stderr
from handoff_core.execution.params import REPLAN_MODES, replan_fields
from handoff_core.objects import KNOWN_OBJECT_IDS
from handoff_core.paths import config_path

SCENES = ("handoff", "jaco_to_panda", "panda_to_jaco")
"""The scenes compared: the default JACO + KG-3 pair, then the two with the Panda."""


def scene_file(name: str) -> str:
    """The config-relative scene file of a scene name."""
    return name if name.endswith(".yaml") else f"scenes/{name}.yaml"


def run(
    scene: str,
    objects: Sequence[str],
    seeds: Sequence[int],
    n: int,
    progress=None,
    replan: str = EXECUTE.replan,
    placement: str = EXECUTE.placement,
) -> list[HandoffResult]:
    """One handoff per (object, seed) in `scene`, in order, from rank 1."""
    results = []
    for obj in objects:
        for seed in seeds:
            params = ExecutionParams(
                seed=seed,
                n_hander=n,
                n_receiver=n,
                rank=1,
                workers=1,
                scene=scene_file(scene),
                placement=placement,
                **replan_fields(replan),
            )
            with stdout_to_stderr():
                result = run_handoff(obj, params)
            results.append(result)
            if progress is not None:
                progress(scene, result)
    return results


def executive_n() -> int:
    """n_h of the handoff_executive node (config/handoff_executive.yaml): the n a handoff
    through the graph plans with (the thesis' 70,000 takes about 3x as long)."""
    doc = yaml.safe_load(config_path("handoff_executive.yaml").read_text())
    return int(doc["/**"]["ros__parameters"]["n_hander"])


def summary(by_scene: dict[str, list[HandoffResult]]) -> str:
    """One row per scene: successes, failure codes with counts, median handoff wall time."""
    lines = [
        "| scene | success | failure codes | median s per handoff |",
        "|---|---|---|---|",
    ]
    for scene, results in by_scene.items():
        ok = sum(r.success for r in results)
        codes = Counter(r.failure.name for r in results if not r.success)
        text = ", ".join(f"{k} {v}" for k, v in codes.most_common()) or "-"
        wall = statistics.median(r.timing.get("total", 0.0) for r in results) if results else 0.0
        lines.append(f"| {scene} | {ok}/{len(results)} | {text} | {wall:.0f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(prog="benchmarks.scenes", description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds")
    parser.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS))
    parser.add_argument(
        "--n", type=int, default=executive_n(), help="n_h = n_r (default: the executive node's)"
    )
    parser.add_argument("--replan", choices=REPLAN_MODES, default=EXECUTE.replan)
    parser.add_argument("--placement", choices=("optimize", "fixed"), default=EXECUTE.placement)
    parser.add_argument("--json", help="also write every HandoffResult to this JSON file")
    args = parser.parse_args([] if argv is None else argv)  # `python -m benchmarks scenes`
    scenes = [s for s in args.scenes.split(",") if s]
    objects = [o for o in args.objects.split(",") if o]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    start = time.perf_counter()

    def progress(scene: str, r: HandoffResult) -> None:
        status = "ok" if r.success else f"{r.failure.name}: {r.message[:160]}"
        print(
            f"  {scene} {r.object} seed {r.seed}: {status} ({r.timing.get('total', 0):.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    by_scene = {}
    for scene in scenes:
        by_scene[scene] = run(scene, objects, seeds, args.n, progress, args.replan, args.placement)
        print(
            f"## {scene}: full handoff from rank 1 (n_h = n_r = {args.n}, K_h = K_r = 6, "
            f"re-plan {args.replan}, placement {args.placement})\n"
        )
        print(table(by_scene[scene], objects, seeds))
        print()
        print(failures(by_scene[scene]))
        print(flush=True)
    print("## Scenes side by side (handoff = JACO + KG-3 to JACO + KG-3)\n")
    print(summary(by_scene))
    print()
    print_yardstick()
    n_runs = sum(len(r) for r in by_scene.values())
    print(f"\n{n_runs} handoffs in {time.perf_counter() - start:.0f} s")
    if args.json:
        doc = {s: [r.to_dict() for r in rs] for s, rs in by_scene.items()}
        Path(args.json).write_text(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
