"""``bringup``: starts the handoff graph as separate processes, watches them, stops them.

The processes are those of the default graph (handoff_ros.graph), in this order: the
recorder (unless ``--no-record``), hander_grasp_planner, receiver_grasp_planner
(``--receivers N`` instances; with N > 1 instance i runs in namespace ``receiver_i``
and serves ``receiver_i/evaluate_receiver_grasps``, and the hander gets their names in
its ``receiver_services`` parameter), arm_motion_planner and jaco_sim_driver. With
``--namespace /lab1`` the whole graph runs under /lab1 (``/lab1/plan_handoff``, ...)
and the recorder records the topics under it.

The graph is up when every node's services are advertised and, when recording, the
recorder has subscribed to the topics the nodes publish. While it runs, a node that dies
is reported with its exit status and its last output lines. On exit, Ctrl-C or SIGTERM
every node is stopped in reverse start order (SIGINT, then SIGTERM, then SIGKILL after
``--stop-timeout`` s each), so the recorder stops last and closes the bag.

    bringup [--nodes hander_grasp_planner,receiver_grasp_planner,...] [--receivers N]
            [--namespace NS] [--bag-dir bags] [--bag-name NAME] [--no-record]
            [--param NODE:NAME:=VALUE]

Exit status: 0 when no node died, 1 when one did, 2 when the graph could not come up.
The Python API (`handoff_bringup.lifecycle.Graph`) is what ``handoff_bringup.demo`` and
the integration tests use.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TextIO

from handoff_bringup.errors import BringupError
from handoff_bringup.lifecycle import Graph
from handoff_bringup.specs import GraphOptions
from handoff_bringup.supervisor import ChildExit
from handoff_core.scene import DEFAULT_SCENE
from handoff_ros.graph import EXECUTIVE, GRAPH_NODES
from handoff_ros.signals import StopSignal


def _parameter_option(values: list[str]) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for item in values:
        node, sep, assignment = item.partition(":")
        name, eq, value = assignment.partition(":=")
        if not sep or not eq or not node or not name:
            raise BringupError(f"--param {item!r} is not NODE:NAME:=VALUE")
        out.setdefault(node, {})[name] = value
    return out


def add_request_arguments(parser: argparse.ArgumentParser, whose: str) -> None:
    """The planning request's options shared by `demo` and `handoff_demo`: the object,
    the scene, n and K of both planners and the seed (0 and < 0: `whose` parameters),
    and --verbose."""
    parser.add_argument("--object", default="", help="known id or mesh path (default: scene's)")
    parser.add_argument("--scene", default=DEFAULT_SCENE, help="scene file (config-relative)")
    for name in ("n_hander", "k_hander", "n_receiver", "k_receiver"):
        parser.add_argument(
            f"--{name.replace('_', '-')}", type=int, default=0, help=f"{name} (0: {whose})"
        )
    parser.add_argument("--seed", type=int, default=-1, help=f"seed (< 0: {whose})")
    parser.add_argument("--verbose", action="store_true", help="echo the nodes' output")


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """The options shared by `bringup` and `demo`."""
    parser.add_argument(
        "--nodes",
        default=",".join(GRAPH_NODES),
        help=f"comma-separated nodes to start (default: all of {', '.join(GRAPH_NODES)}; "
        f"add {EXECUTIVE} for the /execute_handoff action)",
    )
    parser.add_argument("--receivers", type=int, default=1, help="receiver_grasp_planner instances")
    parser.add_argument(
        "--namespace", default="", help="namespace of the whole graph (default: none)"
    )
    parser.add_argument("--bag-dir", type=Path, default=Path("bags"), help="bag output directory")
    parser.add_argument("--bag-name", default="", help="bag directory name (default: timestamp)")
    parser.add_argument("--no-record", action="store_true", help="do not start the recorder")
    parser.add_argument(
        "--record-topics", default="", help="comma-separated topics to record (default: all)"
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="extra parameter for a node (label or package), e.g. "
        "hander_grasp_planner:n_hander:=20000; repeatable",
    )
    parser.add_argument(
        "--respawn",
        default="",
        metavar="NODE[,NODE]",
        help="nodes (labels or packages) started again when they die, as launch's respawn",
    )
    parser.add_argument(
        "--network",
        action="store_true",
        help="let the graph be discovered beyond this host (ROS_AUTOMATIC_DISCOVERY_RANGE as "
        "set, ROS's default SUBNET if unset); default: LOCALHOST only",
    )
    parser.add_argument(
        "--ready-timeout", type=float, default=120.0, help="seconds for the graph to come up"
    )
    parser.add_argument(
        "--stop-timeout", type=float, default=5.0, help="seconds per signal when stopping"
    )


DISCOVERY_RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def discovery_scope(network: bool, environ: dict[str, str] | None = None) -> str:
    """Set the discovery range of this process and the children it starts; a description.

    Without `network` the graph is discovered on this host only (LOCALHOST); with it the
    environment's range stands (ROS's default SUBNET when unset; ROS_STATIC_PEERS adds
    peers). Secure a graph on a network with SROS2 enclaves (README).
    """
    env = os.environ if environ is None else environ
    if network:
        return f"discovery range {env.get(DISCOVERY_RANGE, 'SUBNET (ROS default)')}"
    previous = env.get(DISCOVERY_RANGE)
    env[DISCOVERY_RANGE] = "LOCALHOST"
    if previous and previous != "LOCALHOST":
        return f"discovery range LOCALHOST (was {previous}; --network keeps it)"
    return "discovery range LOCALHOST (--network to be seen from other hosts)"


def graph_options(args: argparse.Namespace, echo: TextIO | None) -> GraphOptions:
    """GraphOptions of parsed `add_graph_arguments` options (BringupError if malformed).

    Also sets the discovery range (`discovery_scope`) before any node or client starts.
    """
    args.discovery = discovery_scope(getattr(args, "network", False))
    nodes = tuple(n.strip() for n in args.nodes.split(",") if n.strip())
    topics = tuple(t.strip() for t in args.record_topics.split(",") if t.strip())
    return replace(
        GraphOptions(),
        nodes=nodes,
        receivers=args.receivers,
        namespace=args.namespace,
        record=not args.no_record,
        bag_dir=args.bag_dir,
        bag_name=args.bag_name,
        record_topics=topics,
        parameters=_parameter_option(args.param),
        ready_timeout=args.ready_timeout,
        stop_timeout=args.stop_timeout,
        respawn=tuple(n.strip() for n in getattr(args, "respawn", "").split(",") if n.strip()),
        echo=echo,
    )


def say(text: str) -> None:
    """A bring-up message on stderr."""
    print(f"[bringup] {text}", file=sys.stderr, flush=True)


def report_exits(exits: Sequence[ChildExit]) -> None:
    """Print a line per stopped node and a paragraph per node that died."""
    for e in exits:
        say(e.describe(0 if e.expected else 15))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the graph until Ctrl-C / SIGTERM; exit status (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="bringup", description=__doc__.splitlines()[0])
    add_graph_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")
    args = parser.parse_args(argv)
    with StopSignal() as stop:
        graph = None
        try:
            graph = Graph(graph_options(args, None if args.quiet else sys.stdout))
            graph.start()
            say(f"started {', '.join(s.label for s in graph.specs)}; logs in {graph.log_dir}")
            say(args.discovery)
            graph.wait_ready()
        except BringupError as exc:
            say(f"error: {exc}")
            if graph is not None:
                report_exits([e for e in graph.stop() if not e.expected])
            return 2
        say("graph is up" + (f"; recording to {graph.bag_path}" if graph.bag_path else ""))
        died = False
        try:
            while not stop.wait(0.2):
                respawned = len(graph.respawned)
                for exit_ in graph.check():
                    died = True
                    say(exit_.describe())
                for label in graph.respawned[respawned:]:
                    say(f"started {label} again (--respawn)")
                if not graph.supervisor.running():
                    say("every node has exited")
                    break
        finally:
            say("stopping the graph")
            exits = graph.stop()
            report_exits(exits)
            if graph.bag_path is not None:
                say(f"bag: {graph.bag_path}")
    died = died or any(not e.expected for e in exits)
    return 1 if died else 0


if __name__ == "__main__":
    sys.exit(main())
