"""The `handoff evaluate-planning` subcommand: thesis Figs 5.1-5.3 (`planning_figures`).

    handoff evaluate-planning [--objects ID|MESH,...] [--seeds 1,2,3]
                              [--trace-iterations 140000] [--trace-step 500]
                              [--n-grid 10000,...,70000] [--k-fixed 3]
                              [--k-grid 1-6] [--n-fixed 20000] [--timing-object cube]
                              [--timing-seeds 1] [--scene F] [--out DIR] [--docs DIR]
                              [--no-report] [--verbose] [--json]

Measures what is not yet in DIR/planning.jsonl (a stopped run resumes), in this process,
one plan at a time: the hander's best-cost trace for every object and seed (Fig 5.1),
then Algorithm 1 timed over the n grid at K = k-fixed (Fig 5.2) and over the K grid at
n = n-fixed (Fig 5.3). Then, unless --no-report, the evaluation report is rewritten
(`report.write_report`: DIR/report.md, or with --docs DOCS/evaluation.md; DIR's trials,
if any, and the planning section). A subcommand of its own, not an option of `handoff
evaluate`: it executes nothing, takes none of its methods, ranks or workers, and its
timed plans must run alone, not beside a pool of trials. Exit status 0 when done, 2 on
bad input; with --json stdout is exactly one JSON object (the summary). Building the
parser imports argparse-level modules only (the defaults come from `cli_defaults`, whose
`PLANNING_FIGURES` repeats the constants of `planning_figures`); the commands import the
rest.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from handoff_core.cli_defaults import DEFAULT_SCENE, KNOWN_OBJECT_IDS, PLANNING_FIGURES
from handoff_core.errors import HandoffError

if TYPE_CHECKING:
    from handoff_core.evaluation.planning_figures import Spec


def _ints(values) -> str:
    return ",".join(map(str, values))


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `evaluate-planning` to the `handoff` subcommands; returns its parser."""
    d = PLANNING_FIGURES
    p = subparsers.add_parser(
        "evaluate-planning",
        help="Figs 5.1-5.3: annealing cost against iterations, plan time against n and K",
    )
    p.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS), help="Fig 5.1's objects")
    p.add_argument("--seeds", default="1,2,3", help="Fig 5.1's seeds per object")
    p.add_argument(
        "--trace-iterations",
        type=int,
        default=d.DEFAULT_TRACE_ITERATIONS,
        help="n_h of each Fig 5.1 run",
    )
    p.add_argument("--trace-step", type=int, default=d.TRACE_STEP, help="iterations per point")
    p.add_argument("--n-grid", default=_ints(d.DEFAULT_N_GRID), help="Fig 5.2's n = n_h = n_r")
    p.add_argument("--k-fixed", type=int, default=d.DEFAULT_K_FIXED, help="Fig 5.2's K")
    p.add_argument("--k-grid", default="1-6", help="Fig 5.3's K = K_h = K_r")
    p.add_argument("--n-fixed", type=int, default=d.DEFAULT_N_FIXED, help="Fig 5.3's n")
    p.add_argument("--timing-object", default="cube", help="object of the timed plans")
    p.add_argument("--timing-seeds", default="1", help="seeds of the timed plans (median)")
    p.add_argument("--scene", default=DEFAULT_SCENE, help="scene file")
    p.add_argument("--out", default="evaluation", help="results directory (resumed if present)")
    p.add_argument("--docs", help="write the report to DOCS/evaluation.md and DOCS/figures/")
    p.add_argument("--no-report", action="store_true", help="only measure")
    p.add_argument("--no-renders", action="store_true", help="report without the pair renders")
    p.add_argument("--verbose", action="store_true", help="one line per measurement")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate_planning)
    return p


def specs_from(args: argparse.Namespace) -> list[Spec]:
    """The measurements the arguments ask for; HandoffError on bad input."""
    from handoff_core.evaluation import planning_figures as pf
    from handoff_core.evaluation.spec import parse_ints, parse_list
    from handoff_core.objects import load_object
    from handoff_core.params import HanderParams, ReceiverParams
    from handoff_core.scene import load_scene

    objects = parse_list(args.objects, "--objects")
    load_scene(args.scene)
    for spec in [*objects, args.timing_object]:
        load_object(spec)  # ObjectError now, not after an hour of measuring
    specs = pf.protocol(
        objects=objects,
        seeds=parse_ints(args.seeds, "--seeds"),
        trace_iterations=args.trace_iterations,
        trace_step=args.trace_step,
        n_grid=parse_ints(args.n_grid, "--n-grid", low=1),
        k_grid=parse_ints(args.k_grid, "--k-grid", low=1),
        k_fixed=args.k_fixed,
        n_fixed=args.n_fixed,
        timing_object=args.timing_object,
        timing_seeds=parse_ints(args.timing_seeds, "--timing-seeds"),
        scene=args.scene,
    )
    for spec in specs:  # every budget valid now, not after an hour of measuring
        if isinstance(spec, pf.TraceSpec):
            HanderParams(n_iterations=spec.n_iterations, seed=spec.seed).validate()
        else:
            HanderParams(n_iterations=spec.n, k=spec.k, seed=spec.seed).validate()
            ReceiverParams(n_iterations=spec.n, k=spec.k, seed=spec.seed).validate()
    return specs


def line(r: dict) -> str:
    """One line of --verbose."""
    if r["kind"] == "cost_trace":
        return (
            f"trace {r['object']:<15} seed {r['seed']}: best {r['best'][-1]:.4g} after "
            f"{r['n_iterations']} ({r['wall_time']:.1f} s)"
        )
    return (
        f"plan  {r['object']:<15} seed {r['seed']} n {r['n']} K {r['k']}: "
        f"{r['wall_time']:.2f} s wall, {r['cpu_time']:.2f} s CPU"
    )


def cmd_evaluate_planning(args: argparse.Namespace) -> int:
    """Measure, then write the report; 0 done, 2 bad input."""
    from tqdm import tqdm

    from handoff_core.evaluation import planning_figures as pf
    from handoff_core.execution.cli import stdout_to_stderr

    try:
        specs = specs_from(args)
        store = pf.PlanningStore(args.out)
    except HandoffError as exc:
        print(f"handoff evaluate-planning: error: {exc}", file=sys.stderr)
        return 2

    def on_record(r: dict) -> None:
        if args.verbose:
            tqdm.write(line(r), file=sys.stderr)

    try:
        with stdout_to_stderr():
            summary = pf.run(specs, store, on_record, show_progress=not args.quiet)
            report = None
            if not args.no_report:
                from handoff_core.evaluation.report import write_report
                from handoff_core.evaluation.store import ResultStore

                report = write_report(ResultStore(args.out), args.docs, not args.no_renders)
    except HandoffError as exc:
        print(f"handoff evaluate-planning: error: {exc}", file=sys.stderr)
        return 2
    out = {
        "planning": str(store.path),
        "report": None if report is None else str(report),
        "requested": summary.requested,
        "skipped": summary.skipped,
        "ran": summary.ran,
        "wall_time": summary.wall_time,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{summary.ran} measurements made, {summary.skipped} already in {store.path} "
            f"({summary.wall_time:.0f} s)" + (f"; report {report}" if report else "")
        )
    return 0
