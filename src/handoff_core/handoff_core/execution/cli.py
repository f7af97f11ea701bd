"""The `handoff execute` subcommand: the five phases of a handoff in PyBullet, without ROS.

    handoff execute --object ID|MESH [--mesh-scale S] [--seed S] [--scene F]
                    [--replan {on,cold,off}] [--placement {optimize,fixed}] [--json]

Plans with Algorithm 1 (n_h, K_h, n_r, K_r: the thesis' 70,000 and 6 by default), then
executes the hander grasp, carry, receiver grasp, release and retreat, and place
(`executive.HandoffExecutive`). `--replan on` re-plans the receivers on the object as
held, warm-started from the plan's and with the receiver's IK in the search (the
default); `cold` re-plans from scratch; `off` uses the plan's receivers. `--placement
optimize` (the default) chooses the handoff pose for the receiver (`placement`); `fixed`
uses the scene's. The defaults are the handoff_executive node's
(`cli_defaults.EXECUTE`); `--replan cold --placement fixed` is `ExecutionParams()`, the
evaluation's baseline. `--mesh-scale` converts a mesh file's units to metres (0.001 for
millimetres), as for `handoff plan`; the mesh's repair and unit warnings go to stderr and,
with `--json`, into the JSON (`object_mesh`, as `handoff plan` gives them). Progress goes
to stderr. With `--json` stdout is exactly one JSON object (`HandoffResult.to_dict()` and
`object_mesh`): what PyBullet's C library prints on file descriptor 1 while connecting is
moved to stderr (`stdout_to_stderr`). Exit status 0 when the handoff succeeded, 1 when it
failed (the failure code and its reason are printed), 2 on bad input.
`register(subparsers)` adds the subcommand to the `handoff` parser (it lives in
`handoff_core.execution_args`, which `handoff execute --help` imports instead of
this module and the executive).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator

from handoff_core.cli_defaults import EXECUTE
from handoff_core.errors import HandoffError
from handoff_core.execution.executive import HandoffExecutive
from handoff_core.execution.params import ExecutionParams, replan_fields
from handoff_core.execution.records import HandoffResult
from handoff_core.execution_args import register as register
from handoff_core.gripper import reaches_of
from handoff_core.objects import GraspObject, check_reach, load_object
from handoff_core.scene import load_scene
from handoff_core.sim.world import SimParams


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Point file descriptor 1 at stderr for the block (C libraries' prints included)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def execution_params(args: argparse.Namespace) -> ExecutionParams:
    """ExecutionParams of the parsed arguments (validated by the executive)."""
    replan = args.replan
    if args.plan_receivers and replan not in (None, "off"):
        raise HandoffError(f"--plan-receivers and --replan {replan} contradict each other")
    if replan is None:
        replan = "off" if args.plan_receivers else EXECUTE.replan
    return ExecutionParams(
        seed=args.seed,
        n_hander=args.n_hander,
        k_hander=args.k_hander,
        n_receiver=args.n_receiver,
        k_receiver=args.k_receiver,
        workers=args.workers,
        rank=args.rank,
        **replan_fields(replan),
        placement=args.placement,
        scene=args.scene,
        sim=SimParams(gui=args.gui, density=args.density, finger_force=args.finger_force),
    )


def execution_object(args: argparse.Namespace) -> GraspObject:
    """The object of `--object` and `--mesh-scale` (ObjectError for a bad mesh or scale, or
    one wider than every gripper of the scene opens); its repair and warnings on stderr."""
    scale = getattr(args, "mesh_scale", 1.0)
    if not (math.isfinite(scale) and scale > 0):
        raise HandoffError(f"--mesh-scale must be a positive finite number, got {scale!r}")
    obj = load_object(args.object, scale=scale)
    scene = load_scene(args.scene)
    check_reach(obj, reaches_of({name: arm.gripper for name, arm in scene.arms.items()}))
    for note in obj.notes:
        print(f"handoff execute: {note}", file=sys.stderr)
    return obj


def format_result(r: HandoffResult) -> str:
    """One line per phase (outcome, wall and simulated time, the numbers), then the verdict."""
    lines = []
    for rec in r.phases:
        d = rec.min_robot_distance
        lines.append(
            f"{rec.phase.value:<16} {'ok' if rec.success else 'FAILED':<6} "
            f"{rec.wall_time:6.1f} s wall {rec.sim_time:6.1f} s sim  "
            f"arms {'>1 m' if not math.isfinite(d) else f'{100 * d:.1f} cm'} apart at least, "
            f"slip {100 * rec.object_displacement:.1f} cm, "
            f"arm contacts {rec.robot_contact_steps}, support contacts "
            f"{rec.support_contact_steps}: {rec.message}"
        )
    verdict = "SUCCESS" if r.success else f"FAILED {r.failure.name} ({r.failure.value})"
    lines.append(
        f"handoff {r.object} seed {r.seed}: {verdict}; hander rank {r.hander_rank}, receiver "
        f"grasp {r.receiver_index} ({r.receiver_source or 'none'}); object "
        f"{100 * r.final_position_error:.1f} cm, "
        f"{math.degrees(r.final_rotation_error):.1f} deg from the final pose; "
        f"{r.timing.get('total', 0.0):.1f} s"
    )
    if not r.success:
        lines.append(f"  {r.message}")
    return "\n".join(lines)


def cmd_execute(args: argparse.Namespace) -> int:
    """Run the handoff; 0 success, 1 failed handoff, 2 bad input."""

    def progress(phase: str, text: str) -> None:
        if not args.quiet:
            print(f"  [{phase}] {text}", file=sys.stderr, flush=True)

    try:
        with stdout_to_stderr():
            obj = execution_object(args)
            executive = HandoffExecutive(obj, execution_params(args), progress)
            result = executive.run()
    except HandoffError as exc:
        print(f"handoff execute: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({**result.to_dict(), "object_mesh": obj.notes_dict()}, indent=2))
    else:
        print(format_result(result))
    return 0 if result.success else 1
