"""The parser of `handoff execute`, importable without the executive (issue 14).

`handoff_core.execution` imports the executive (numpy, trimesh, Pinocchio, PyBullet) as
soon as any of its modules is imported, so the parser of its subcommand lives here, next
to the package: `register(subparsers)` adds `execute` to the `handoff` parser with the
defaults of `cli_defaults`, and its command, `handoff_core.execution.cli.cmd_execute`, is
imported when it runs. `handoff_core.execution.cli.register` is this function.
"""

from __future__ import annotations

import argparse

from handoff_core.cli_defaults import DEFAULT_SCENE, EXECUTE, EXECUTION, REPLAN_MODES, SIM
from handoff_core.trial_cli import add_sim_arguments


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `execute` to the `handoff` subcommands; returns its parser."""
    d, sim = EXECUTION, SIM
    p = subparsers.add_parser(
        "execute", help="plan and execute a whole handoff in PyBullet (thesis §1, steps 1-5)"
    )
    p.add_argument("--object", required=True, help="known object id or STL/OBJ/PLY mesh path")
    p.add_argument(
        "--mesh-scale", type=float, default=1.0, help="metres per mesh unit (0.001: millimetres)"
    )
    p.add_argument("--seed", type=int, default=d.seed, help="planner seed")
    p.add_argument("--scene", default=d.scene, help=f"scene file (default {DEFAULT_SCENE})")
    p.add_argument("--rank", type=int, default=d.rank, help="first hander rank tried")
    p.add_argument("--n-hander", type=int, default=d.n_hander, help="n_h")
    p.add_argument("--k-hander", type=int, default=d.k_hander, help="K_h")
    p.add_argument("--n-receiver", type=int, default=d.n_receiver, help="n_r")
    p.add_argument("--k-receiver", type=int, default=d.k_receiver, help="K_r")
    p.add_argument("--workers", type=int, default=d.workers, help="receiver processes")
    p.add_argument(
        "--plan-receivers",
        action="store_true",
        help="try the plan's receiver grasps instead of searching them again for the "
        "hander grasp as it is held",
    )
    p.add_argument(
        "--replan",
        choices=REPLAN_MODES,
        help="on: re-plan the receivers on the held object, warm-started, with the "
        "receiver's IK in the search; cold: re-plan from scratch; off: the plan's "
        f"receivers (default {EXECUTE.replan}, as the handoff_executive node)",
    )
    p.add_argument(
        "--placement",
        choices=("optimize", "fixed"),
        default=EXECUTE.placement,
        help="choose the handoff pose for the receiver, or use the scene's "
        f"(default {EXECUTE.placement}, as the handoff_executive node)",
    )
    add_sim_arguments(p, sim)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_cmd_execute)
    return p


def _cmd_execute(args: argparse.Namespace) -> int:
    """`handoff_core.execution.cli.cmd_execute`, imported now."""
    from handoff_core.execution.cli import cmd_execute

    return cmd_execute(args)
