"""The `handoff` command: everything the nodes do, without ROS.

    handoff plan --object cube [--n-hander 70000] [--k-hander 6] [--seed 0]
                 [--handoff-ik {on,off}] [--physics-trial {on,off}] [--json]
    handoff demo

Exit status: 0 on success, 1 when planning found no grasp, 2 on bad input
(unknown object, bad mesh, parameters out of range), with the reason on stderr.

A command imports what it needs when it runs. Building the parser imports argparse-level
modules only (the option defaults come from `cli_defaults`), so `handoff --help` and
`handoff <command> --help` load neither numpy nor the planners nor PyBullet; the
subcommands of other modules (`SUBCOMMANDS`) are registered only when they are the
command given, and their heavy imports happen in their command functions.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from handoff_core.cli_defaults import DEFAULT_SCENE, HANDER, RECEIVER, WEIGHTS
from handoff_core.errors import HandoffError

if TYPE_CHECKING:
    from handoff_core.objects import GraspObject
    from handoff_core.params import HanderParams
    from handoff_core.results import HandoffPlan, RankedGrasp

SUBCOMMANDS = {
    "trial": (
        "handoff_core.trial_cli",
        "plan hander grasps and test one in PyBullet (grasp, lift, shake)",
    ),
    "execute": (
        "handoff_core.execution_args",
        "plan and execute a whole handoff in PyBullet (thesis §1, steps 1-5)",
    ),
    "evaluate": (
        "handoff_core.evaluation.cli",
        "execute every rank, seed, object and method; the Chapter 5 report",
    ),
    "evaluate-planning": (
        "handoff_core.evaluation.planning_cli",
        "Figs 5.1-5.3: annealing cost against iterations, plan time against n and K",
    ),
    "report": (
        "handoff_core.evaluation.report_cli",
        "regenerate the evaluation report from results",
    ),
    "render": (
        "handoff_core.evaluation.render_cli",
        "draw a plan's grasp pairs (two views) to a PNG",
    ),
}
"""Subcommand -> (module whose `register(subparsers)` adds its parser, one-line help).

Each module imports, at its top, only what its parser needs; its command function imports
the rest when it runs."""


def _add_plan_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `plan` and `demo`; their defaults from `cli_defaults` (no numpy)."""
    hander, receiver, weights = HANDER, RECEIVER, WEIGHTS
    parser.add_argument(
        "--object", help="known object id or STL/OBJ/PLY mesh path (default: the scene's object)"
    )
    parser.add_argument("--mesh-scale", type=float, default=1.0, help="metres per mesh unit")
    parser.add_argument(
        "--scene",
        default=DEFAULT_SCENE,
        help="scene file (config-relative; or a file name of config/scenes/)",
    )
    parser.add_argument("--arm", default="hander", help="scene arm of the hander")
    integers = {  # option -> (default, help)
        "n_hander": (hander.n_iterations, "n_h"),
        "k_hander": (hander.k, "K_h"),
        "n_chains": (hander.n_chains, "annealing chains evaluated as one batch"),
        "seed": (hander.seed, "seed of the annealers (receiver run i: seed + i)"),
        "n_receiver": (receiver.n_iterations, "n_r (with --pairs)"),
        "k_receiver": (receiver.k, "K_r (with --pairs)"),
        "workers": (min(2, os.cpu_count() or 1), "receiver processes (with --pairs)"),
        "max_tip_fingers": (
            hander.max_tip_fingers,
            "refuse closed grasps (the hander's, and with --pairs the receiver's) in which more "
            "under-actuated fingers than this touch the object with their tips alone "
            f"(TIP_GRIP; {hander.max_tip_fingers}: off)",
        ),
    }
    for dest, (default, text) in integers.items():
        parser.add_argument(f"--{dest.replace('_', '-')}", type=int, default=default, help=text)
    for name in WEIGHT_OPTIONS:
        parser.add_argument(
            f"--{name.replace('_', '-')}",
            type=float,
            default=getattr(weights, name),
            help=f"weight {name} of eq 3.1",
        )
    parser.add_argument(
        "--pairs",
        action="store_true",
        help="evaluate receiving grasps for each hander grasp (all of Algorithm 1)",
    )
    parser.add_argument(
        "--handoff-ik",
        choices=("on", "off"),
        default="on" if hander.handoff_ik else "off",
        help="require the hander arm's IK at the scene's handoff pose too, in the search and "
        "the final filter (off: at the pick only, as in the thesis)",
    )
    parser.add_argument(
        "--physics-trial",
        choices=("on", "off"),
        default="on" if hander.physics_trial else "off",
        help="try each grasp in the simulator before accepting it: the hand alone closes on the "
        "object on a table top and lifts it (off: the planner's checks alone)",
    )
    parser.add_argument(
        "--target-angle",
        type=float,
        default=None,
        help="G of eq 3.8 [rad] (default: from the scene's arm placement)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


HANDER_OPTIONS = {
    "n_iterations": "n_hander",
    "k": "k_hander",
    "n_chains": "n_chains",
    "seed": "seed",
    "max_tip_fingers": "max_tip_fingers",
}
"""HanderParams field -> `handoff plan` option (dest) that sets it."""
RECEIVER_OPTIONS = {
    "n_iterations": "n_receiver",
    "k": "k_receiver",
    "seed": "seed",
    "max_tip_fingers": "max_tip_fingers",
}
"""ReceiverParams field -> `handoff plan` option (dest) that sets it."""
WEIGHT_OPTIONS = ("k_d", "k_a", "k_c", "k_o")
"""The eq 3.1 weights the CLI sets (same names as HeuristicWeights)."""


def _options(args: argparse.Namespace, table: dict[str, str]) -> dict:
    return {field: getattr(args, option) for field, option in table.items()}


def hander_params(args: argparse.Namespace) -> HanderParams:
    """HanderParams from parsed CLI arguments (validated by the planner)."""
    from handoff_core.heuristics import HeuristicWeights
    from handoff_core.params import HanderParams

    weights = HeuristicWeights(**_options(args, {w: w for w in WEIGHT_OPTIONS}))
    return HanderParams(
        **_options(args, HANDER_OPTIONS),
        weights=weights,
        handoff_ik=args.handoff_ik == "on",
        physics_trial=args.physics_trial == "on",
    )


def plan_object(args: argparse.Namespace) -> GraspObject:
    """The object to plan for (`--object`, `--mesh-scale`; default the scene's), refused
    when it is wider than every scene gripper opens; its repair and warnings on stderr."""
    from handoff_core.gripper import reaches_of
    from handoff_core.objects import check_reach, load_object
    from handoff_core.scene import load_scene

    scene = load_scene(args.scene)
    obj = load_object(args.object or scene.object_spec, scale=args.mesh_scale)
    check_reach(obj, reaches_of({name: arm.gripper for name, arm in scene.arms.items()}))
    for note in obj.notes:
        print(f"handoff: {note}", file=sys.stderr)
    return obj


def run_plan(args: argparse.Namespace, obj: GraspObject | None = None) -> HandoffPlan:
    """Plan for the requested object (`plan_object`, unless given) on the scene's table."""
    from handoff_core.algorithm1 import plan_handoff
    from handoff_core.hander_planner import HanderPlanner
    from handoff_core.params import ReceiverParams
    from handoff_core.receiver_planner import ReceiverPlanner
    from handoff_core.scene import load_scene
    from handoff_core.transforms import invert_pose

    scene = load_scene(args.scene)
    obj = plan_object(args) if obj is None else obj
    X_WO = scene.object_pose_on_table(obj.vertices)
    X_BO = invert_pose(scene.arm(args.arm).X_WB) @ X_WO
    params = hander_params(args)
    params.validate()
    planner = HanderPlanner.from_scene(scene, args.arm)

    def progress(stage: str, fraction: float, best: float) -> None:
        if not args.quiet:
            label = "Q_r" if stage == "receivers" else "best cost"
            print(f"  {stage}: {100 * fraction:5.1f}%  {label} {best:.4g}", file=sys.stderr)

    if not getattr(args, "pairs", False):
        return planner.plan(obj, X_BO, params, progress=progress)
    angle = scene.target_angle() if args.target_angle is None else args.target_angle
    receiver_params = ReceiverParams(**_options(args, RECEIVER_OPTIONS), target_angle=angle)
    receiver = ReceiverPlanner.from_scene(scene, "receiver")
    return plan_handoff(
        planner, receiver, obj, X_BO, params, receiver_params, progress, args.workers
    )


def _table(plan: HandoffPlan, what: str, header: str, row: Callable[[RankedGrasp], str]) -> str:
    """Title, `header`, one `row` per ranked grasp, and the rejected hander candidates by code."""
    from handoff_core.results import rejection_summary

    lines = [
        f"object {plan.object_name}: {len(plan.grasps)} {what} "
        f"({plan.timing.get('total', float('nan')):.2f} s)",
        header,
        *(row(g) for g in plan.grasps),
    ]
    if plan.rejected:
        lines.append(f"rejected: {len(plan.rejected)} ({rejection_summary(plan.rejected)})")
    if plan.stats.get("handoff_ik_rejected"):
        lines.append(
            f"of which {plan.stats['handoff_ik_rejected']:.0f} NO_IK at the handoff pose "
            "(--handoff-ik on)"
        )
    if plan.stats.get("physics_trials"):
        lines.append(
            f"tried in the simulator: {plan.stats['physics_trials']:.0f}, of which "
            f"{plan.stats.get('physics_dropped', 0):.0f} dropped the object "
            f"({plan.timing.get('physics_trial', 0.0):.2f} s; --physics-trial on)"
        )
    if plan.shortfall:
        lines.append(plan.shortfall)
    return "\n".join(lines)


def format_table(plan: HandoffPlan) -> str:
    """The ranked grasps as a fixed-width table."""
    import numpy as np

    if plan.pairs_evaluated:
        return format_pairs_table(plan)

    def row(g: RankedGrasp) -> str:
        h = g.hander
        return (
            f"{g.rank:>4} {h.cost:>9.4f} {h.epsilon:>9.4f} {h.volume:>9.2e} {g.q_h:>7.4f} "
            f"{'yes' if h.ik_feasible else 'no':>3} {len(h.contacts):>8}  "
            f"{np.array2string(h.X_OG[:3, 3], precision=3, suppress_small=True)}"
        )

    header = (
        f"{'rank':>4} {'cost':>9} {'epsilon':>9} {'volume':>9} {'q_h':>7} {'IK':>3} "
        f"{'contacts':>8}  position X_OG [m]"
    )
    return _table(plan, "grasps", header, row)


def format_pairs_table(plan: HandoffPlan) -> str:
    """Hander grasps ranked by Q_p with their receivers (Algorithm 1) as a table."""

    def row(g: RankedGrasp) -> str:
        free = sum(not r.hull_intersects for r in g.receivers)
        best = max((r.pair_quality for r in g.receivers), default=float("nan"))
        return (
            f"{g.rank:>4} {g.q_h:>7.3f} {g.Q_r:>7.3f} {g.Q_p:>7.3f} "
            f"{'yes' if g.hander.ik_feasible else 'no':>3} {len(g.receivers):>9} "
            f"{free:>10} {best:>8.3f} {len(g.rejected_receivers):>8}"
        )

    header = (
        f"{'rank':>4} {'q_h':>7} {'Q_r':>7} {'Q_p':>7} {'IK':>3} {'receivers':>9} "
        f"{'hulls free':>10} {'best q_r':>8} {'rejected':>8}"
    )
    return _table(plan, "hander grasps ranked by Q_p", header, row)


def cmd_plan(args: argparse.Namespace) -> int:
    obj = plan_object(args)
    plan = run_plan(args, obj)
    if args.json:
        print(json.dumps({**plan.to_dict(), "object_mesh": obj.notes_dict()}, indent=2))
    else:
        print(format_table(plan))
    return 0 if plan.grasps else 1


def cmd_demo(args: argparse.Namespace) -> int:
    from handoff_core.scene import load_scene

    start = time.perf_counter()
    scene = load_scene(args.scene)
    print(f"scene {scene.name}: planning hander grasps for {scene.object_spec!r}", file=sys.stderr)
    args.object = None
    plan = run_plan(args)
    print(format_table(plan))
    print(f"demo finished in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0 if plan.grasps and plan.grasps[0].hander.epsilon > 0 else 1


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand named in `argv`: its first word that is not an option."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser of `handoff`.

    Only the command that `argv` names (default sys.argv[1:]) gets its options (and
    imports what they need: the planners' parameters, a `SUBCOMMANDS` module); the
    others are listed with their help line. `argv=()` gives plan and demo their options.
    """
    command = _command(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="handoff", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text, func in (
        ("plan", "plan hander grasps (Algorithm 1)", cmd_plan),
        ("demo", "plan for the default scene and print the table", cmd_demo),
    ):
        if name == command or argv == ():
            _add_plan_arguments(sub.add_parser(name, help=text))
            sub.choices[name].set_defaults(func=func)
        else:
            sub.add_parser(name, help=text, add_help=False)
    for name, (module, text) in SUBCOMMANDS.items():
        if name == command:
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser(argv).parse_args(argv)
    try:
        return args.func(args)
    except HandoffError as exc:
        print(f"handoff: error: {exc}", file=sys.stderr)
        return 2


def console() -> None:
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())


if __name__ == "__main__":
    console()
