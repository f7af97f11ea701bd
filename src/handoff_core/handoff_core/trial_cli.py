"""The `handoff trial` subcommand: plan hander grasps, then try the chosen one in PyBullet.

    handoff trial --object ID [--rank 1] [--seed S] [--n-hander N] [--json] [--gui]

Exit status: 0 when the object is still in the hand after the lift and the shake, 1 when
the trial failed (the reason is printed), 2 on bad input (unknown object, parameters out
of range), with the reason on stderr. `register(subparsers)` adds the subcommand to the
`handoff` parser (importing argparse-level modules only: the defaults come from
`cli_defaults`); `cmd_trial(args)` runs it, importing the planner and PyBullet then.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from handoff_core.cli_defaults import DEFAULT_SCENE, HANDER, SIM, TRIAL
from handoff_core.errors import HandoffError

if TYPE_CHECKING:
    from types import SimpleNamespace

    from handoff_core.sim.trial import TrialParams, TrialResult
    from handoff_core.sim.world import SimParams


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add `trial` to the `handoff` subcommands; returns its parser."""
    defaults, sim = TRIAL, SIM
    p = subparsers.add_parser(
        "trial", help="plan hander grasps and test one in PyBullet (grasp, lift, shake)"
    )
    p.add_argument("--object", required=True, help="known object id or STL/OBJ/PLY mesh path")
    p.add_argument("--rank", type=int, default=defaults.rank, help="rank of the grasp to try")
    p.add_argument("--seed", type=int, default=defaults.seed, help="planner seed")
    p.add_argument(
        "--n-hander", type=int, default=HANDER.n_iterations, help="annealing iterations n_h"
    )
    p.add_argument(
        "--scene",
        default=DEFAULT_SCENE,
        help="scene file (config-relative; or a file name of config/scenes/)",
    )
    p.add_argument("--arm", default=defaults.arm, help="scene arm of the hander")
    add_sim_arguments(p, sim)
    p.add_argument("--mu-table", type=float, default=sim.mu_table, help="table-object friction")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_trial)
    return p


def add_sim_arguments(p: argparse.ArgumentParser, sim: SimParams | SimpleNamespace) -> None:
    """The simulator options every PyBullet command takes: finger force, density, GUI
    (defaults from `sim`: a SimParams, or `cli_defaults.SIM`)."""
    p.add_argument(
        "--finger-force",
        type=float,
        default=None,
        help="per-finger force limit [N] (default: the gripper's rated grip force / fingers)",
    )
    p.add_argument("--density", type=float, default=sim.density, help="object density [kg/m^3]")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI")


def trial_params(args: argparse.Namespace) -> TrialParams:
    """TrialParams of the parsed arguments (validated by the trial)."""
    from handoff_core.sim.trial import TrialParams
    from handoff_core.sim.world import SimParams

    return TrialParams(
        rank=args.rank,
        seed=args.seed,
        n_hander=args.n_hander,
        scene=args.scene,
        arm=args.arm,
        sim=SimParams(
            gui=args.gui,
            density=args.density,
            mu_table=args.mu_table,
            finger_force=args.finger_force,
        ),
    )


def format_result(r: TrialResult) -> str:
    """A few human-readable lines."""
    head = f"trial {r.object} rank {r.rank} seed {r.seed}: {'SUCCESS' if r.success else 'FAILED'}"
    lines = [head if r.success else f"{head} at {r.stage}: {r.reason}"]
    lines.append(
        f"  object {r.object_mass:.3f} kg; friction pad-object {r.friction_pad_object:.2f}, "
        f"table-object {r.friction_table_object:.2f}; finger force limit {r.finger_force:.2f} N"
    )
    if r.planned:
        lines.append(
            f"  planned grasp: epsilon {r.planned['epsilon']:.3f}, "
            f"volume {r.planned['volume']:.3g}, {r.planned['contacts']} contacts"
        )
    if r.contacts_closed:
        lines.append(f"  closed on {len(r.contacts_closed)} links: {', '.join(r.contacts_closed)}")
    if r.lift_achieved == r.lift_achieved:
        lines.append(
            f"  lifted {r.lift_achieved * 100:.1f} cm, slip in the hand {r.slip * 100:.1f} cm"
        )
    if r.arm_table_contact:
        lines.append(f"  arm touched the table: {', '.join(r.arm_table_contact)}")
    lines.append(f"  {r.sim_time:.1f} s simulated, {r.timing.get('total', 0.0):.1f} s wall")
    return "\n".join(lines)


def cmd_trial(args: argparse.Namespace) -> int:
    """Run the trial; 0 success, 1 failed trial, 2 bad input."""
    from handoff_core.sim.trial import run_trial

    try:
        result = run_trial(args.object, trial_params(args))
    except HandoffError as exc:
        print(f"handoff trial: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(format_result(result))
    return 0 if result.success else 1
