"""Full-handoff benchmark: the five phases executed in PyBullet for the six Table 5.1 objects.

    python -m benchmarks.handoff [--seeds 1,2,3] [--objects cube,sphere] [--n 70000]
                                 [--json out.json]

Each run plans with Algorithm 1 (n_h = n_r = `--n`, K_h = K_r = 6, the thesis' settings
by default) for the object resting on the table, then executes the handoff from rank 1
(`handoff_core.execution`: hander grasp, carry, receiver grasp, release and retreat,
place). Prints an object x seed table (ok, or the failure code and its phase), the
success count, the failure codes of the rest with their reasons, the wall time of each
phase, and the machine's yardstick (`../shared/tools/yardstick.py`, through
`benchmarks.hander.print_yardstick`) beside them;
`main()` returns 0 (figures, never pass/fail).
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

from benchmarks.hander import print_yardstick
from handoff_core.execution import PHASES, ExecutionParams, HandoffResult, run_handoff
from handoff_core.execution.cli import stdout_to_stderr
from handoff_core.objects import KNOWN_OBJECT_IDS


def run(objects: Sequence[str], seeds: Sequence[int], n: int, progress=None) -> list[HandoffResult]:
    """One handoff per (object, seed), in order, from rank 1."""
    results = []
    for obj in objects:
        for seed in seeds:
            params = ExecutionParams(seed=seed, n_hander=n, n_receiver=n, rank=1)
            with stdout_to_stderr():
                result = run_handoff(obj, params)
            results.append(result)
            if progress is not None:
                progress(result)
    return results


def table(results: list[HandoffResult], objects: Sequence[str], seeds: Sequence[int]) -> str:
    """Markdown table: one row per object, one column per seed, then the success count."""
    by = {(r.object, r.seed): r for r in results}
    lines = [
        "| object | " + " | ".join(f"seed {s}" for s in seeds) + " | success |",
        "|" + "---|" * (len(seeds) + 2),
    ]
    for obj in objects:
        cells, ok = [], 0
        for s in seeds:
            r = by[(obj, s)]
            ok += r.success
            where = r.failed_phase.value if r.failed_phase else "-"
            cells.append(
                f"ok (rank {r.hander_rank})" if r.success else f"{r.failure.name} ({where})"
            )
        lines.append(f"| {obj} | " + " | ".join(cells) + f" | {ok}/{len(seeds)} |")
    total = sum(r.success for r in results)
    lines.append(f"\nall: {total}/{len(results)} handoffs succeeded")
    return "\n".join(lines)


def failures(results: list[HandoffResult]) -> str:
    """Failure codes with their counts, then one line per failed handoff."""
    failed = [r for r in results if not r.success]
    if not failed:
        return "no failures"
    counts = Counter(r.failure.name for r in failed)
    lines = ["failure codes: " + ", ".join(f"{k} {v}" for k, v in counts.most_common())]
    for r in failed:
        lines.append(
            f"- {r.object} seed {r.seed} rank {r.hander_rank}: {r.failure.name} in "
            f"{r.failed_phase.value if r.failed_phase else '-'}: {r.message[:240]}"
        )
    return "\n".join(lines)


def phase_times(results: list[HandoffResult]) -> str:
    """Wall time [s] per phase (planning included): median, max and count of runs reaching it."""
    lines = ["| phase | runs | median s | max s | median sim s |", "|---|---|---|---|---|"]
    plan = [r.timing["plan"] for r in results if "plan" in r.timing]
    if plan:
        lines.append(
            f"| plan (Algorithm 1) | {len(plan)} | {statistics.median(plan):.1f} | "
            f"{max(plan):.1f} | - |"
        )
    for phase in PHASES:
        recs = [rec for r in results for rec in r.phases if rec.phase is phase]
        if not recs:
            continue
        wall = [rec.wall_time for rec in recs]
        sim = [rec.sim_time for rec in recs]
        lines.append(
            f"| {phase.value} | {len(recs)} | {statistics.median(wall):.1f} | {max(wall):.1f} "
            f"| {statistics.median(sim):.1f} |"
        )
    total = [r.timing.get("total", 0.0) for r in results]
    lines.append(
        f"| whole handoff | {len(total)} | {statistics.median(total):.1f} | {max(total):.1f} | - |"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(prog="benchmarks.handoff", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds")
    parser.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS))
    parser.add_argument("--n", type=int, default=ExecutionParams().n_hander, help="n_h = n_r")
    parser.add_argument("--json", help="also write every HandoffResult to this JSON file")
    args = parser.parse_args([] if argv is None else argv)  # `python -m benchmarks handoff`
    objects = [o for o in args.objects.split(",") if o]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    start = time.perf_counter()

    def progress(r: HandoffResult) -> None:
        status = "ok" if r.success else f"{r.failure.name}: {r.message[:160]}"
        print(
            f"  {r.object} seed {r.seed}: {status} ({r.timing.get('total', 0):.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    results = run(objects, seeds, args.n, progress)
    print(f"## Full handoff, rank 1 (n_h = n_r = {args.n}, K_h = K_r = 6)\n")
    print(table(results, objects, seeds))
    print()
    print(failures(results))
    print("\n### Wall time per phase\n")
    print(phase_times(results))
    print()
    print_yardstick()
    print(f"\n{len(results)} handoffs in {time.perf_counter() - start:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps([r.to_dict() for r in results], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
