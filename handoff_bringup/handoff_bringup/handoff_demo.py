"""``handoff_demo``: the whole handoff (thesis §1) executed through the graph, recorded.

1. Bring the graph up with the executive (``handoff_ros.graph.HANDOFF_NODES``),
   recording every topic and service event to a bag.
2. Send one goal to ``/execute_handoff`` (handoff_msgs/action/ExecuteHandoff): the
   object (default: the scene's) and the planning options. The executive plans
   (``/plan_handoff``), then runs the five phases with ``/plan_arm_trajectory`` and the
   simulator driver; its feedback is printed as it comes.
3. Print one line per phase (outcome, wall and simulated time, the smallest distance
   between the robots, the object's slip in the holding hand, its message), the final
   object pose error and the bag's path; stop the graph.

Exit status: 0 when the handoff succeeded (the object ended at the final pose, the
robots never touched, the object never touched a support between lift-off and place),
1 when it failed (its failure code and reason are printed), 2 when the goal was refused
as bad input, 130 when interrupted. ``--cancel-after S`` cancels the goal S seconds
after it was accepted (to see the arms stop) and exits 0 when the goal ended cancelled.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient

from handoff_bringup.bringup import add_graph_arguments, add_request_arguments, graph_options
from handoff_bringup.client import GraphClient
from handoff_bringup.errors import BringupError
from handoff_bringup.lifecycle import Graph
from handoff_core.errors import HandoffError
from handoff_core.execution.codes import HandoffFailure
from handoff_core.objects import KNOWN_OBJECT_IDS
from handoff_core.scene import DEFAULT_SCENE
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ObjectDescription
from handoff_ros import graph as names
from handoff_ros.graph import HANDOFF_NODES
from handoff_ros.signals import StopSignal

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


@dataclass
class Outcome:
    """How the goal ended: its status, its result (None if none came), the feedback."""

    status: int
    result: ExecuteHandoff.Result | None
    feedback: list[ExecuteHandoff.Feedback]
    accepted: bool = True
    cancel_seconds: float = math.nan  # from the cancel request to the goal's end [s]


def object_message(spec: str) -> ObjectDescription:
    """A known id, or a mesh file; '' for the scene's object (pose unset: on the table)."""
    msg = ObjectDescription()
    if spec and spec not in KNOWN_OBJECT_IDS and ("/" in spec or "." in spec):
        msg.source = ObjectDescription.SOURCE_MESH_FILE
        msg.mesh_path = spec
    else:
        msg.source = ObjectDescription.SOURCE_KNOWN_ID
        msg.id = spec
    msg.pose.pose.orientation.w = 0.0
    return msg


def goal_message(args: argparse.Namespace) -> ExecuteHandoff.Goal:
    """The goal of the command-line options (0 / -1: the executive's parameters)."""
    return ExecuteHandoff.Goal(
        object=object_message(args.object),
        n_hander=args.n_hander,
        k_hander=args.k_hander,
        n_receiver=args.n_receiver,
        k_receiver=args.k_receiver,
        seed=args.seed,
        rank=args.rank,
        planning_deadline=args.planning_deadline,
    )


class GoalClient:
    """Goals to /execute_handoff through ONE action client on the GraphClient's node.

    The action client lives as long as the node (`GraphClient.close` destroys both):
    destroying an action client while the GraphClient's thread spins the node can end
    that thread (rclpy: "action client pointer is invalid"), after which nothing is
    answered, so a program that sends several goals keeps one GoalClient.

    Every request (goal, result, cancel) is sent from the spin thread: rclpy's
    ActionClient records a request's sequence number only after sending it, without a
    lock, so an answer that the spin thread takes first is dropped as "unexpected" and
    the caller waits forever (the 200-goal soak lost one refusal this way, under load).
    """

    def __init__(self, client: GraphClient, wait: float = 60.0) -> None:
        """Wait at most `wait` [s] for the action server (HandoffError if none)."""
        self.executor = client.executor
        self.action = ActionClient(client.node, ExecuteHandoff, names.EXECUTE_HANDOFF)
        if not self.action.wait_for_server(timeout_sec=wait):
            raise HandoffError(f"action {names.EXECUTE_HANDOFF} is not available after {wait:g} s")

    def send(
        self,
        goal: ExecuteHandoff.Goal,
        timeout: float,
        cancel_after: float = math.nan,
        say=lambda _text: None,
    ) -> Outcome:
        """Send `goal`, wait for its end (at most `timeout` [s], else HandoffError).

        `cancel_after` [s]: request a cancel that long after acceptance (the Outcome
        then gives the seconds from the request to the end). `say` gets each feedback
        line.
        """
        feedback: list[ExecuteHandoff.Feedback] = []

        def on_feedback(msg) -> None:
            feedback.append(msg.feedback)
            say(f"[{msg.feedback.phase}] {msg.feedback.text}")

        sent = self._on_spin_thread(
            lambda: self.action.send_goal_async(goal, feedback_callback=on_feedback)
        )
        handle = wait_future(sent, 30.0, "goal response")
        if not handle.accepted:
            return Outcome(GoalStatus.STATUS_UNKNOWN, None, feedback, accepted=False)
        result_future = self._on_spin_thread(handle.get_result_async)
        t_cancel = math.nan
        if math.isfinite(cancel_after):
            done = threading.Event()
            result_future.add_done_callback(lambda _f: done.set())
            if not done.wait(cancel_after):
                say(f"cancelling the goal after {cancel_after:g} s")
                t_cancel = time.monotonic()
                self._on_spin_thread(handle.cancel_goal_async)
        answer = wait_future(result_future, timeout, "result")
        seconds = time.monotonic() - t_cancel if math.isfinite(t_cancel) else math.nan
        return Outcome(answer.status, answer.result, feedback, cancel_seconds=seconds)

    def _on_spin_thread(self, request):
        """The future `request()` returns, `request` run by the spin thread (class
        docstring): no answer can be taken before its future is recorded."""
        return wait_future(self.executor.create_task(request), 30.0, "request sent")


def wait_future(future, timeout: float, what: str):
    """The future's result once done (it is completed by the GraphClient's spin thread);
    HandoffError after `timeout` [s]."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise HandoffError(f"no {what} from {names.EXECUTE_HANDOFF} within {timeout:g} s")
    return future.result()


def format_phases(result: ExecuteHandoff.Result) -> str:
    """One line per phase: outcome, wall / sim time, robot distance, slip, message."""
    lines = []
    for p in result.phases:
        d = "inf" if not math.isfinite(p.min_robot_distance) else f"{p.min_robot_distance:.3f}"
        lines.append(
            f"  {p.phase:<16} {'ok' if p.success else 'FAILED':<6} {p.wall_time:6.1f} s wall "
            f"{p.sim_time:5.1f} s sim  robots >= {d} m  slip {1000 * p.object_displacement:5.1f}"
            f" mm  {p.message}"
        )
    return "\n".join(lines)


def format_result(result: ExecuteHandoff.Result) -> str:
    """The summary line of the result."""
    if result.success:
        return (
            f"handoff succeeded: hander rank {result.hander_rank}, receiver grasp "
            f"{result.receiver_index}; object {100 * result.final_position_error:.1f} cm and "
            f"{math.degrees(result.final_rotation_error):.1f} deg from the final pose; "
            f"{result.total_seconds:.0f} s in all ({result.planning_seconds:.0f} s planning)"
        )
    code = HandoffFailure(result.failure.code).name
    where = f" in {result.failed_phase}" if result.failed_phase else ""
    return f"handoff failed{where}: {code}: {result.message}"


def build_parser() -> argparse.ArgumentParser:
    """The demo's options (the graph's, plus the goal)."""
    parser = argparse.ArgumentParser(prog="handoff_demo", description=__doc__.splitlines()[0])
    add_request_arguments(parser, "the executive's")
    parser.add_argument("--rank", type=int, default=0, help="first hander rank (0: 1)")
    parser.add_argument("--planning-deadline", type=float, default=0.0, help="s (0: planner's)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="s for the whole goal")
    parser.add_argument("--cancel-after", type=float, default=math.nan, help="cancel after S s")
    parser.add_argument(
        "--real-time",
        action="store_true",
        help="simulate in real time between commands too (default: lockstep, flat out)",
    )
    add_graph_arguments(parser)
    parser.set_defaults(nodes=",".join(HANDOFF_NODES))
    return parser


def run(args: argparse.Namespace) -> tuple[Outcome, Graph]:
    """Bring the graph up, send the goal, stop the graph (BringupError, HandoffError)."""
    if not args.real_time:  # simulated time advances only while a command runs
        args.param[:0] = [f"{names.SIM}:lockstep:=true", f"{names.SIM}:real_time:=false"]
    if args.scene != DEFAULT_SCENE:
        for node in (names.HANDER, names.RECEIVER, names.MOTION, names.SIM, names.EXECUTIVE):
            args.param.append(f"{node}:scene:={args.scene}")
    options = graph_options(args, sys.stderr if args.verbose else None)
    client = GraphClient(namespace=options.namespace)
    try:
        graph = Graph(options, node=client.node)
        try:
            graph.start()
            say(f"started {', '.join(s.label for s in graph.specs)}; waiting for the graph")
            graph.wait_ready()
            say(f"sending the goal to {graph.name(names.EXECUTE_HANDOFF)}")
            outcome = GoalClient(client).send(
                goal_message(args), args.timeout, args.cancel_after, say
            )
        finally:
            exits = graph.stop()
    finally:
        client.close()
    for e in exits:
        if not e.expected:
            say(e.describe())
    return outcome, graph


def say(text: str) -> None:
    """A progress line on stderr."""
    print(f"handoff_demo: {text}", file=sys.stderr, flush=True)


def exit_status(outcome: Outcome, cancel: bool) -> int:
    """The exit status of a goal's outcome (module docstring)."""
    if not outcome.accepted or outcome.result is None:
        return EXIT_FAILED
    if cancel:
        return EXIT_OK if outcome.status == GoalStatus.STATUS_CANCELED else EXIT_FAILED
    if outcome.result.success:
        return EXIT_OK
    refused = not outcome.result.phases and not outcome.result.failed_phase
    return EXIT_BAD_INPUT if refused else EXIT_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    args = build_parser().parse_args(argv)
    with StopSignal(interrupt=True):
        try:
            outcome, graph = run(args)
        except (BringupError, HandoffError) as exc:
            say(f"error: {exc}")
            return EXIT_FAILED
        except KeyboardInterrupt:
            say("the graph was stopped")
            return EXIT_INTERRUPTED
    if not outcome.accepted:
        say("the goal was rejected")
    elif outcome.result is not None:
        print(format_phases(outcome.result))
        print(format_result(outcome.result))
        if math.isfinite(outcome.cancel_seconds):
            print(f"cancelled: the goal ended {outcome.cancel_seconds:.2f} s after the request")
    if graph.bag_path is not None:
        print(f"bag: {graph.bag_path}")
    return exit_status(outcome, math.isfinite(args.cancel_after))


def console() -> None:
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())


if __name__ == "__main__":
    console()
