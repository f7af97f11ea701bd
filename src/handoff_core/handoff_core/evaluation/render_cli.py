"""The `handoff render` subcommand: a plan's grasp pairs as a PNG (`render.render_plan_file`).

    handoff render --plan PLAN.json --out pairs.png [--ranks 1,6] [--object ID|MESH]

PLAN.json: an evaluation's DIR/plans/*.json or `handoff plan --pairs --json` output.
Exit status 0 when written (its size is printed), 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys

from handoff_core.errors import HandoffError


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `render` to the `handoff` subcommands; returns its parser."""
    p = subparsers.add_parser("render", help="draw a plan's grasp pairs (two views) to a PNG")
    p.add_argument("--plan", required=True, help="plan JSON file")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--ranks", help="ranks to draw, e.g. 1,6 or 1-3 (default: all)")
    p.add_argument("--object", help="object id or mesh (default: the plan's)")
    p.set_defaults(func=cmd_render)
    return p


def cmd_render(args: argparse.Namespace) -> int:
    """Render; 0 written, 2 bad input."""
    from handoff_core.evaluation.render import render_plan_file
    from handoff_core.evaluation.spec import parse_ints

    try:
        ranks = None if args.ranks is None else parse_ints(args.ranks, "--ranks", low=1)
        width, height = render_plan_file(args.plan, args.out, ranks, args.object)
    except HandoffError as exc:
        print(f"handoff render: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: {width} x {height} px")
    return 0
