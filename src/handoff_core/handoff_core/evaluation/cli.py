"""The `handoff evaluate` subcommand: the evaluation harness (see `handoff_core.evaluation`).

    handoff evaluate [--objects ID|MESH,...] [--seeds 1,2,3] [--ranks 1-6]
                     [--methods thesis,baseline,...] [--scene F] [--workers 2]
                     [--cluster ADDRESS] [--out DIR] [--n-hander N] [--n-receiver N]
                     [--k-hander K] [--k-receiver K] [--replan {on,cold,off}]
                     [--placement {optimize,fixed}] [--docs DIR] [--verbose] [--json]

Runs the trials not yet in DIR/results.jsonl (a killed run resumes), then writes
DIR/report.md and its figures (`report.write_report`; with `--docs`, the report goes to
DOCS/evaluation.md and the figures to DOCS/figures/). Progress bar on stderr; one line
per finished trial with --verbose; with --json stdout is exactly one JSON object (the
summary). Exit status 0 when every trial ran (a failed handoff is a result), 1 when a
trial ended in a harness error, 2 on bad input (a directory holding the same trials
run with other settings is bad input: two experiments are never mixed). Every method is
executed by the same executive: `--replan on --placement optimize` (the default, those of
`handoff execute` and the executive node) or `--replan cold --placement fixed`
(`ExecutionParams()`, the settings of the committed protocol run before stop 22).
Building the parser imports argparse-level modules only (the defaults come from
`cli_defaults`); `cmd_evaluate` imports the rest.
"""

from __future__ import annotations

import argparse
import json
import sys

from handoff_core.cli_defaults import (
    DEFAULT_SCENE,
    EXECUTE,
    EXECUTION,
    KNOWN_OBJECT_IDS,
    METHOD_NAMES,
    REPLAN_MODES,
)
from handoff_core.errors import HandoffError

DEFAULT_OUT = "evaluation"


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `evaluate` to the `handoff` subcommands; returns its parser."""
    d = EXECUTION
    p = subparsers.add_parser(
        "evaluate", help="execute every rank, seed, object and method; the Chapter 5 report"
    )
    p.add_argument("--objects", default=",".join(KNOWN_OBJECT_IDS), help="ids or mesh paths")
    p.add_argument("--seeds", default="1,2,3", help="planner seeds, e.g. 1,2,3 or 1-3")
    p.add_argument("--ranks", default=f"1-{d.k_hander}", help="hander ranks executed, e.g. 1-6")
    p.add_argument("--methods", default="thesis,baseline", help=f"of {', '.join(METHOD_NAMES)}")
    p.add_argument("--scene", default=d.scene, help=f"scene file (default {DEFAULT_SCENE})")
    p.add_argument("--workers", type=int, default=2, help="local worker processes")
    p.add_argument("--cluster", help="address of a Dask distributed scheduler to run on")
    p.add_argument("--out", default=DEFAULT_OUT, help="results directory (resumed if present)")
    p.add_argument("--n-hander", type=int, default=d.n_hander, help="n_h")
    p.add_argument("--n-receiver", type=int, default=d.n_receiver, help="n_r")
    p.add_argument("--k-hander", type=int, default=d.k_hander, help="K_h")
    p.add_argument("--k-receiver", type=int, default=d.k_receiver, help="K_r")
    p.add_argument(
        "--replan", choices=REPLAN_MODES, default=EXECUTE.replan,
        help=f"receivers for the grasp as held, every method (default {EXECUTE.replan})",
    )  # fmt: skip
    p.add_argument(
        "--placement", choices=("optimize", "fixed"), default=EXECUTE.placement,
        help=f"the handoff pose, every method (default {EXECUTE.placement})",
    )  # fmt: skip
    p.add_argument("--docs", help="also write DOCS/evaluation.md and DOCS/figures/")
    p.add_argument("--no-report", action="store_true", help="only run the trials")
    p.add_argument("--verbose", action="store_true", help="one line per finished trial")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)
    return p


def specs_from(args: argparse.Namespace) -> list:
    """The trials the arguments ask for; EvaluationError (or HandoffError) on bad input."""
    from handoff_core.evaluation.methods import method
    from handoff_core.evaluation.spec import EvaluationError, parse_ints, parse_list, protocol
    from handoff_core.execution.params import ExecutionParams, replan_fields
    from handoff_core.objects import load_object
    from handoff_core.scene import load_scene

    objects = parse_list(args.objects, "--objects")
    methods = parse_list(args.methods, "--methods")
    for name in methods:
        method(name)
    seeds = parse_ints(args.seeds, "--seeds", low=0)
    ranks = parse_ints(args.ranks, "--ranks", low=1)
    budget = dict(
        n_hander=args.n_hander,
        k_hander=args.k_hander,
        n_receiver=args.n_receiver,
        k_receiver=args.k_receiver,
        scene=args.scene,
        replan=args.replan,
        placement=args.placement,
    )
    load_scene(args.scene)
    for spec in objects:
        load_object(spec)  # ObjectError now, not in every worker
    for name in methods:  # every method's parameters are valid with this budget
        m = method(name)
        m.hander_params(n_iterations=args.n_hander, k=args.k_hander).validate()
        m.receiver_params(n_iterations=args.n_receiver, k=args.k_receiver).validate()
        ExecutionParams(
            n_hander=args.n_hander,
            k_hander=args.k_hander,
            n_receiver=args.n_receiver,
            k_receiver=args.k_receiver,
            receiver_overrides=dict(m.receiver),
            placement=args.placement,
            **replan_fields(args.replan),
        ).validate()
    if args.workers < 1:
        raise EvaluationError(f"--workers must be >= 1, got {args.workers}")
    return protocol(objects, seeds, ranks, methods, **budget)


def trial_line(r: dict) -> str:
    """One line of --verbose: the trial and its outcome."""
    outcome = "ok" if r["success"] else f"{r['failure']} ({r.get('failed_phase') or '-'})"
    return (
        f"{r['method']:<10} {r['object']:<15} seed {r['seed']} rank {r['rank']}: {outcome}"
        f"  {r.get('wall_time', 0.0):.1f} s"
    )


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run the evaluation; 0 done, 1 harness errors, 2 bad input."""
    from tqdm import tqdm

    from handoff_core.evaluation import runner
    from handoff_core.evaluation.spec import EvaluationError
    from handoff_core.evaluation.store import ResultStore
    from handoff_core.execution.cli import stdout_to_stderr

    try:
        specs = specs_from(args)
        store = ResultStore(args.out)
    except HandoffError as exc:
        print(f"handoff evaluate: error: {exc}", file=sys.stderr)
        return 2

    def on_record(r: dict) -> None:
        if args.verbose:
            tqdm.write(trial_line(r), file=sys.stderr)

    try:
        with stdout_to_stderr():
            summary = runner.run(
                specs, store, args.workers, args.cluster, on_record, not args.quiet
            )
            report = None
            if not args.no_report:
                from handoff_core.evaluation.report import write_report

                report = write_report(store, args.docs)
    except EvaluationError as exc:
        print(f"handoff evaluate: error: {exc}", file=sys.stderr)
        return 2
    records = list(store.records())
    wanted = {s.key for s in specs}
    mine = [r for r in records if (r["object"], r["method"], r["seed"], r["rank"]) in wanted]
    out = {
        "results": str(store.path),
        "report": None if report is None else str(report),
        "requested": summary.requested,
        "skipped": summary.skipped,
        "ran": summary.ran,
        "errors": summary.errors,
        "wall_time": summary.wall_time,
        "success": {
            m: sum(r["success"] for r in mine if r["method"] == m)
            for m in dict.fromkeys(s.method for s in specs)
        },
        "trials": {
            m: sum(r["method"] == m for r in mine) for m in dict.fromkeys(s.method for s in specs)
        },
    }
    if args.json:
        print(json.dumps(out))
    else:
        rates = ", ".join(f"{m} {out['success'][m]}/{out['trials'][m]}" for m in out["trials"])
        print(
            f"{summary.ran} trials run, {summary.skipped} already in {store.path} "
            f"({summary.wall_time:.0f} s); success: {rates}"
            + (f"; report {report}" if report else "")
        )
    return 1 if summary.errors else 0
