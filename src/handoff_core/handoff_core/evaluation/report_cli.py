"""The `handoff report` subcommand: the evaluation report regenerated from a results directory.

    handoff report --results DIR [--docs DOCS] [--seeds 1,2] [--no-renders]

Writes DIR/report.md and DIR/figures/ (with --docs: DOCS/evaluation.md and
DOCS/figures/) from DIR/results.jsonl alone (`report.write_report`). Exit status 0 when
written, 2 on bad input (no such directory, no trials).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from handoff_core.errors import HandoffError


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `report` to the `handoff` subcommands; returns its parser."""
    p = subparsers.add_parser("report", help="regenerate the evaluation report from results")
    p.add_argument("--results", required=True, help="results directory of handoff evaluate")
    p.add_argument("--docs", help="write DOCS/evaluation.md and DOCS/figures/ instead")
    p.add_argument("--no-renders", action="store_true", help="skip the renders of the pairs")
    p.add_argument("--seeds", help="report only these seeds, e.g. 1 or 1-2 (default: all)")
    p.set_defaults(func=cmd_report)
    return p


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report; 0 written, 2 bad input."""
    from handoff_core.evaluation.report import write_report
    from handoff_core.evaluation.spec import parse_ints
    from handoff_core.evaluation.store import RESULTS, ResultStore

    try:
        seeds = None if args.seeds is None else parse_ints(args.seeds, "--seeds")
        if not (Path(args.results) / RESULTS).is_file():
            raise HandoffError(f"no {RESULTS} in {args.results}")
        path = write_report(ResultStore(args.results), args.docs, not args.no_renders, seeds)
    except HandoffError as exc:
        print(f"handoff report: error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0
