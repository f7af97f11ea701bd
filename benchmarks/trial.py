"""Grasp-trial benchmark: rank-1 success of the six Table 5.1 objects over seeds 0..4.

    python -m benchmarks.trial [--seeds 5] [--objects cube,sphere] [--json out.json]

Each trial plans hander grasps (HanderPlanner, default n_h) for the object resting on the
table, plans every arm motion with the motion stack (OMPL transit, straight approach,
straight lift; TOPP-RA, dense check), executes the rank-1 grasp in PyBullet (approach,
close until stall, lift 10 cm, hold 2 s with a shake) and counts a success when the
object is still in the hand; a grasp with no motion plan fails at "transfer". Prints
an object x seed table, per-object success rates, the failure reasons and the physical
settings used; `main()` returns 0.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from handoff_core.objects import KNOWN_OBJECT_IDS
from handoff_core.sim.trial import TrialParams, TrialResult, run_trial


def run(objects: Sequence[str], seeds: Sequence[int], progress=None) -> list[TrialResult]:
    """One trial per (object, seed), in order."""
    results = []
    for obj in objects:
        for seed in seeds:
            result = run_trial(obj, TrialParams(seed=seed))
            results.append(result)
            if progress is not None:
                progress(result)
    return results


def table(results: list[TrialResult], objects: Sequence[str], seeds: Sequence[int]) -> str:
    """Markdown table: one row per object, one column per seed, then the success rate."""
    by = {(r.object, r.seed): r for r in results}
    head = "| object | " + " | ".join(f"seed {s}" for s in seeds) + " | success |"
    lines = [head, "|" + "---|" * (len(seeds) + 2)]
    total = 0
    for obj in objects:
        cells = []
        ok = 0
        for s in seeds:
            r = by[(obj, s)]
            ok += r.success
            cells.append("ok" if r.success else f"FAIL ({r.stage})")
        total += ok
        lines.append(f"| {obj} | " + " | ".join(cells) + f" | {ok}/{len(seeds)} |")
    lines.append(f"\nall: {total}/{len(objects) * len(seeds)} rank-1 trials succeeded")
    return "\n".join(lines)


def details(results: list[TrialResult]) -> str:
    """Per trial: mass, lift, slip, squeeze, planner clearance to the table, reason."""
    lines = [
        "| object | seed | mass kg | lifted cm | slip cm | squeeze N | table clearance mm | "
        "arm-table contact | reason |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        clearance = r.planned.get("table_clearance") if r.planned else None

        def f(x, scale=1.0, fmt=".1f"):
            return "-" if x is None or x != x else format(x * scale, fmt)

        squeeze = r.normal_force_final if r.success else r.normal_force_closed
        lines.append(
            f"| {r.object} | {r.seed} | {f(r.object_mass, fmt='.3f')} | {f(r.lift_achieved, 100)} "
            f"| {f(r.slip, 100)} | {f(squeeze)} "
            f"| {f(clearance, 1000)} | {'yes' if r.arm_table_contact else 'no'} "
            f"| {r.reason or '-'} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(prog="benchmarks.trial", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per object")
    parser.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS))
    parser.add_argument("--json", help="also write every TrialResult to this JSON file")
    args = parser.parse_args(argv)
    objects = [o for o in args.objects.split(",") if o]
    seeds = list(range(args.seeds))
    start = time.perf_counter()

    def progress(r: TrialResult) -> None:
        status = "ok" if r.success else f"FAILED at {r.stage}: {r.reason}"
        print(
            f"  {r.object} seed {r.seed}: {status} ({r.timing.get('total', 0):.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    results = run(objects, seeds, progress)
    p = TrialParams()
    r0 = results[0]
    print("## Grasp trial: rank-1 success (object still in the hand after lift + shake)\n")
    print(table(results, objects, seeds))
    print(
        f"\nsettings: pad-object friction {r0.friction_pad_object}, table-object friction "
        f"{r0.friction_table_object}, per-finger force limit {r0.finger_force:.2f} N, density "
        f"{p.sim.density} kg/m^3, physics step {p.sim.time_step:.5f} s, n_h {p.n_hander}, lift "
        f"{p.lift_height} m, hold {p.hold_time} s, shake {p.shake_amplitude} rad at "
        f"{p.shake_frequency} Hz on joints 1, 4, 6\n"
    )
    print(details(results))
    print(f"\n{len(results)} trials in {time.perf_counter() - start:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.to_dict() for r in results], fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
