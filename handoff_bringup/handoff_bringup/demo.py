"""``demo``: the recorded end-to-end pipeline, from an object on the table to a lifted grasp.

1. Bring the graph up (``handoff_bringup.lifecycle``), recording everything to a bag;
   with ``--namespace NS`` the graph and the demo's client run under NS.
2. ``/reset_scene``: arms at home, the object resting on the table (scene's xy and yaw).
3. ``/plan_handoff`` with ``evaluate_pairs=true`` (all of Algorithm 1) for the object at
   its resting pose X_BO in the hander's base frame (frame ``hander_base``).
4. The hander publishes ``/handoff/ranked_grasps``; arm_motion_planner tries the grasps
   in rank order and publishes ``/hander/joint_trajectory`` for the first feasible one
   (pre-grasp, straight approach). The demo does not ask for a plan itself; it tells
   which rank was chosen by the palm pose at the trajectory's end, FK(q_T) = X_BO X_OG.
5. jaco_sim_driver executes it; the demo waits for its ``/hander/execution_result``.
6. ``/hander/gripper_command`` CLOSE: the fingers close until they stall on the object.
7. Lift: ``/plan_arm_trajectory`` GOAL_CARTESIAN with ``execute``: arm_motion_planner
   plans a straight vertical palm motion of ``--lift`` m from the measured joint state
   with the motion stack (`MotionPlanner.plan_cartesian`: Cartesian path, TOPP-RA at a
   mean palm speed of at most ``lift_speed``, dense check; ``holding_object``: the
   object in the hand is no obstacle) and publishes it on ``/hander/joint_trajectory``;
   its execution result must report finger contacts at the end.
8. Print the table of the ranked pairs and the bag's path; stop the graph.

Exit status: 0 when every step succeeded, 1 when the pipeline failed (the reason is on
stderr, with the report of any node that died), 2 for bad input (e.g. an unknown
object: the planner's reason is printed).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped

from handoff_bringup.bringup import add_graph_arguments, add_request_arguments, graph_options
from handoff_bringup.client import CallError, GraphClient, Received
from handoff_bringup.errors import BringupError
from handoff_bringup.lifecycle import Graph
from handoff_core.arm import load_arm
from handoff_core.errors import HandoffError
from handoff_core.gripper import load_gripper
from handoff_core.objects import KNOWN_OBJECT_IDS, GraspObject, load_object
from handoff_core.scene import DEFAULT_SCENE, WORLD_FRAME, Scene, load_scene
from handoff_core.transforms import invert_pose, make_pose, matrix_to_quat
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import GripperCommand, PlanArmTrajectory, PlanHandoff, ResetScene
from handoff_ros import graph as names
from handoff_ros.conversions import pose_to_matrix
from handoff_ros.graph import HANDER, MOTION, SIM
from handoff_ros.signals import StopSignal

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
POSITION_TOLERANCE = 0.005  # m: a trajectory ends at a grasp when its palm is this close
ROTATION_TOLERANCE = 0.05  # rad


@dataclass
class Step:
    """The outcome of one pipeline step."""

    name: str
    success: bool
    message: str


@dataclass
class PipelineReport:
    """Everything the demo learnt: the plan response, the chosen rank, each step."""

    object_name: str
    bag_path: Path | None = None
    response: PlanHandoff.Response | None = None
    chosen_rank: int | None = None
    trajectory: Received | None = None
    steps: list[Step] = field(default_factory=list)
    executed: bool = False
    bad_input: bool = False
    failure: str = ""

    def fail(self, message: str, bad_input: bool = False) -> PipelineReport:
        self.failure = message
        self.bad_input = bad_input
        return self

    @property
    def success(self) -> bool:
        return not self.failure and bool(self.steps) and all(s.success for s in self.steps)

    @property
    def exit_code(self) -> int:
        if self.success:
            return EXIT_OK
        return EXIT_BAD_INPUT if self.bad_input else EXIT_FAILED


@dataclass(frozen=True)
class DemoParams:
    """Request overrides (0 / -1: the node's parameter), timeouts [s] and the lift."""

    object_spec: str = ""
    scene: str = DEFAULT_SCENE
    n_hander: int = 0
    k_hander: int = 0
    n_receiver: int = 0
    k_receiver: int = 0
    seed: int = -1
    plan_timeout: float = 900.0
    motion_timeout: float = 120.0
    execution_timeout: float = 120.0
    lift: float = 0.10
    lift_speed: float = 0.05


# --------------------------------------------------------------------------- requests


def _set_pose(stamped: PoseStamped, X: np.ndarray, frame: str) -> None:
    stamped.header.frame_id = frame
    p = stamped.pose.position
    p.x, p.y, p.z = (float(v) for v in X[:3, 3])
    o = stamped.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in matrix_to_quat(X[:3, :3]))


def object_description(spec: str, X: np.ndarray, frame: str) -> ObjectDescription:
    """The ObjectDescription of a known id or a mesh path, at pose X in `frame`."""
    msg = ObjectDescription()
    if spec in KNOWN_OBJECT_IDS or not Path(spec).suffix:
        msg.source = ObjectDescription.SOURCE_KNOWN_ID
        msg.id = spec
    else:
        msg.source = ObjectDescription.SOURCE_MESH_FILE
        msg.id = Path(spec).stem
        msg.mesh_path = str(Path(spec).resolve())
    _set_pose(msg.pose, X, frame)
    return msg


def resting_pose(scene: Scene, obj: GraspObject | None) -> np.ndarray:
    """X_WO of the object resting on the table (the table top at the scene's xy if unknown)."""
    if obj is not None:
        return scene.object_pose_on_table(obj.vertices)
    top = scene.table.top_height
    return make_pose(np.eye(3), [scene.rest_xy[0], scene.rest_xy[1], top])


def plan_request(params: DemoParams, description: ObjectDescription) -> PlanHandoff.Request:
    """The /plan_handoff request of all of Algorithm 1 with the demo's overrides."""
    return PlanHandoff.Request(
        object=description,
        n_hander=params.n_hander,
        k_hander=params.k_hander,
        n_receiver=params.n_receiver,
        k_receiver=params.k_receiver,
        seed=params.seed,
        target_angle=math.nan,
        evaluate_pairs=True,
    )


# --------------------------------------------------------------------------- the pipeline


class Pipeline:
    """The demo's steps on a running graph (see the module docstring)."""

    def __init__(
        self,
        graph: Graph,
        client: GraphClient,
        params: DemoParams,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        self.graph = graph
        self.progress = progress or (lambda _text: None)
        self.client = client
        self.params = params
        self.scene = load_scene(params.scene)
        self.arm = "hander"
        self.base_frame = f"{self.arm}_base"
        self.X_WB = self.scene.arm(self.arm).X_WB
        nodes = set(graph.options.nodes)
        self.executes = MOTION in nodes and SIM in nodes
        placement = self.scene.arm(self.arm)
        self.kinematics = load_arm(placement.urdf, load_gripper(placement.gripper).palm_link)
        self._mark = 0

    def run(self) -> PipelineReport:
        p = self.params
        spec = p.object_spec or self.scene.object_spec
        report = PipelineReport(object_name=spec, bag_path=self.graph.bag_path)
        try:
            obj: GraspObject | None = load_object(spec)
            local_error = ""
        except HandoffError as exc:
            obj, local_error = None, str(exc)
        X_WO = resting_pose(self.scene, obj)
        X_BO = self.scene.resolve_pose(WORLD_FRAME, X_WO, self.base_frame)
        self._wait_recorded()
        try:
            if self.executes and obj is not None:
                self._reset(spec, X_WO, report)
            response = self._plan(spec, X_BO, report)
            if response is None:
                return report.fail(report.steps[-1].message, bad_input=bool(local_error))
            if not self.executes:
                return report
            report.executed = True
            self._execute(X_BO, report)
        except CallError as exc:
            report.steps.append(Step("pipeline", False, str(exc)))
            return report.fail(str(exc))
        failed = [s for s in report.steps if not s.success]
        return report.fail(f"{failed[0].name}: {failed[0].message}") if failed else report

    def _wait_recorded(self) -> None:
        """Make the clients' service events known to the recorder before using them."""
        services = [(PlanHandoff, names.PLAN_HANDOFF)]
        if self.executes:
            services += [
                (ResetScene, names.RESET_SCENE),
                (GripperCommand, names.gripper_command(self.arm)),
                (PlanArmTrajectory, names.PLAN_ARM_TRAJECTORY),
            ]
        for srv_type, name in services:
            self.client.client(srv_type, name)
        self.graph.wait_recorded([names.service_event(name) for _, name in services])

    def _reset(self, spec: str, X_WO: np.ndarray, report: PipelineReport) -> None:
        self.progress(f"{self.graph.name(names.RESET_SCENE)}: arms home, {spec} on the table")
        request = ResetScene.Request(object=object_description(spec, X_WO, WORLD_FRAME))
        response = self.client.call(
            ResetScene, names.RESET_SCENE, request, 60.0, self.graph, server=SIM
        )
        report.steps.append(Step("reset", response.success, response.message))
        if not response.success:
            raise CallError(f"{self.graph.name(names.RESET_SCENE)} refused: {response.message}")

    def _plan(
        self, spec: str, X_BO: np.ndarray, report: PipelineReport
    ) -> PlanHandoff.Response | None:
        request = plan_request(self.params, object_description(spec, X_BO, self.base_frame))
        service = self.graph.name(names.PLAN_HANDOFF)
        self.progress(f"{service}: Algorithm 1 for {spec} (hander and receiver grasps)")
        self._mark = self.client.mark()
        response = self.client.call(
            PlanHandoff,
            names.PLAN_HANDOFF,
            request,
            self.params.plan_timeout,
            self.graph,
            server=HANDER,
        )
        report.response = response
        report.steps.append(Step("plan", response.success, response.message))
        self.progress(f"plan: {response.message}")
        return response if response.success else None

    def _chosen_rank(
        self, X_BO: np.ndarray, q_end: np.ndarray, response: PlanHandoff.Response
    ) -> int | None:
        """Rank of the first grasp whose palm pose X_BO X_OG is FK(q_end), or None."""
        X_BG = self.kinematics.fk(q_end)
        for ranked in response.result.grasps:
            X = X_BO @ pose_to_matrix(ranked.hander.pose)
            dp = float(np.linalg.norm(X[:3, 3] - X_BG[:3, 3]))
            cos = (np.trace(X[:3, :3].T @ X_BG[:3, :3]) - 1.0) / 2.0
            if dp < POSITION_TOLERANCE and math.acos(max(-1.0, min(1.0, cos))) < ROTATION_TOLERANCE:
                return int(ranked.rank)
        return None

    def _joint_order(self, names: Sequence[str], positions: Sequence[float]) -> np.ndarray:
        order = self.kinematics.joint_names
        index = {n: i for i, n in enumerate(names)}
        missing = [n for n in order if n not in index]
        if missing:
            raise CallError(f"joint values lack {missing}")
        return np.array([positions[index[n]] for n in order], dtype=float)

    def _execution(self, after: int, what: str, in_hand: bool = False) -> Step:
        """The step of the first trajectory execution result after arrival number `after`.

        `in_hand`: success also needs finger-object contacts at the end.
        """

        def find() -> Received | None:
            for r in self.client.results.after(after):
                if r.msg.action == "trajectory":
                    return r
            return None

        got = self.client.wait_for(
            find, self.params.execution_timeout, f"{what} execution result", self.graph, (SIM,)
        )
        msg = got.msg
        text = f"{msg.message} ({msg.contact_count} finger contacts)"
        if in_hand and msg.success and msg.contact_count == 0:
            return Step(what, False, text + ": the object is not in the hand")
        return Step(what, bool(msg.success), text)

    def _execute(self, X_BO: np.ndarray, report: PipelineReport) -> None:
        client, p = self.client, self.params

        def first_trajectory() -> Received | None:
            new = client.trajectories.after(self._mark)
            return new[0] if new else None

        self.progress("waiting for arm_motion_planner's trajectory to the first feasible grasp")
        traj = client.wait_for(
            first_trajectory,
            p.motion_timeout,
            f"trajectory on {self.graph.name(names.joint_trajectory(self.arm))} (did "
            "arm_motion_planner find none "
            "of the ranked grasps feasible? see its log)",
            self.graph,
            (MOTION,),
        )
        report.trajectory = traj
        q_end = self._joint_order(traj.msg.joint_names, traj.msg.points[-1].positions)
        report.chosen_rank = self._chosen_rank(X_BO, q_end, report.response)
        if report.chosen_rank is None:
            report.steps.append(Step("approach", False, "trajectory ends at no ranked grasp"))
            return
        self.progress(f"executing the approach to rank {report.chosen_rank}")
        step = self._execution(traj.seq, "approach")
        report.steps.append(step)
        if not step.success:
            return
        self.progress("closing the gripper")
        close = client.call(
            GripperCommand,
            names.gripper_command(self.arm),
            GripperCommand.Request(arm=self.arm, command=GripperCommand.Request.CLOSE),
            p.execution_timeout,
            self.graph,
            server=SIM,
        )
        ok = bool(close.success) and close.contact_count > 0
        message = close.message or ("closed" if close.success else "failed")
        report.steps.append(Step("close", ok, f"{message} ({close.contact_count} contacts)"))
        if not ok:
            return
        self._lift(report)

    def _lift(self, report: PipelineReport) -> None:
        """Straight up by `lift` [m]: arm_motion_planner's Cartesian move, executed."""
        state = self.client.states.last()
        if state is None:
            report.steps.append(Step("lift", False, f"no /{self.arm}/joint_states received"))
            return
        p = self.params
        q0 = self._joint_order(state.msg.name, state.msg.position)
        X_BU = self.kinematics.fk(q0)  # U: the palm frame raised by the lift
        X_BU[:3, 3] += p.lift * (invert_pose(self.X_WB)[:3, :3] @ [0.0, 0.0, 1.0])
        request = PlanArmTrajectory.Request(
            arm=self.arm,
            goal_type=PlanArmTrajectory.Request.GOAL_CARTESIAN,
            execute=True,
            holding_object=True,
            max_palm_speed=p.lift_speed,
        )
        _set_pose(request.palm_pose, X_BU, self.base_frame)
        self.progress(f"lifting by {p.lift:.2f} m")
        mark = self.client.mark()
        response = self.client.call(
            PlanArmTrajectory,
            names.PLAN_ARM_TRAJECTORY,
            request,
            p.motion_timeout,
            self.graph,
            server=MOTION,
        )
        if not response.success:
            report.steps.append(Step("lift", False, f"no lift motion: {response.message}"))
            return
        report.steps.append(self._execution(mark, "lift", in_hand=True))


# --------------------------------------------------------------------------- output


def format_table(report: PipelineReport) -> str:
    """The ranked pairs: rank, q_h, Q_r, Q_p, IK, execution result."""
    response = report.response
    if response is None or not response.result.grasps:
        return f"object {report.object_name}: no ranked grasps"
    grasps = response.result.grasps
    executed = {s.name: s for s in report.steps if s.name in ("approach", "close", "lift")}
    lines = [
        f"object {report.object_name}: {len(grasps)} hander grasps ranked by Q_p",
        f"{'rank':>4} {'q_h':>7} {'Q_r':>7} {'Q_p':>7} {'IK':>3}  execution",
    ]
    for g in grasps:
        if not report.executed:
            outcome = "not executed"
        elif report.chosen_rank is None:
            outcome = "no trajectory" if report.trajectory is None else "-"
        elif g.rank < report.chosen_rank:
            outcome = "no motion plan"
        elif g.rank == report.chosen_rank:
            outcome = (
                ", ".join(
                    f"{name} {'ok' if s.success else 'FAILED'}" for name, s in executed.items()
                )
                or "planned"
            )
        else:
            outcome = "-"
        lines.append(
            f"{g.rank:>4} {g.q_h:>7.3f} {g.q_r:>7.3f} {g.q_p:>7.3f} "
            f"{'yes' if g.hander.ik_feasible else 'no':>3}  {outcome}"
        )
    return "\n".join(lines)


def format_steps(report: PipelineReport) -> str:
    """One line per step with its message."""
    return "\n".join(
        f"  {s.name:<9} {'ok' if s.success else 'FAILED':<6} {s.message}" for s in report.steps
    )


def build_parser() -> argparse.ArgumentParser:
    """The demo's options (the graph's, plus the request and the lift)."""
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    add_request_arguments(parser, "node's")
    parser.add_argument("--plan-timeout", type=float, default=900.0, help="s for /plan_handoff")
    parser.add_argument("--lift", type=float, default=0.10, help="lift height [m]")
    add_graph_arguments(parser)
    return parser


def run(args: argparse.Namespace) -> PipelineReport:
    """Bring the graph up, run the pipeline, stop the graph; the report (BringupError too)."""
    params = DemoParams(
        object_spec=args.object,
        scene=args.scene,
        n_hander=args.n_hander,
        k_hander=args.k_hander,
        n_receiver=args.n_receiver,
        k_receiver=args.k_receiver,
        seed=args.seed,
        plan_timeout=args.plan_timeout,
        lift=args.lift,
    )
    options = graph_options(args, sys.stderr if args.verbose else None)
    client = GraphClient(namespace=options.namespace)
    try:
        graph = Graph(options, node=client.node)
        try:
            graph.start()
            say(f"started {', '.join(s.label for s in graph.specs)}; waiting for the graph")
            graph.wait_ready()
            report = Pipeline(graph, client, params, progress=say).run()
        except KeyboardInterrupt:
            say("interrupted; stopping the graph")
            raise
        finally:
            exits = graph.stop()
    finally:
        client.close()
    for e in exits:
        if not e.expected:
            say(e.describe())
    report.bag_path = graph.bag_path
    return report


def say(text: str) -> None:
    """A progress line on stderr."""
    print(f"demo: {text}", file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    args = build_parser().parse_args(argv)
    # SIGINT and SIGTERM interrupt the pipeline; run() then stops the graph in order.
    with StopSignal(interrupt=True):
        try:
            report = run(args)
        except (BringupError, HandoffError) as exc:
            say(f"error: {exc}")
            return EXIT_FAILED
        except KeyboardInterrupt:
            say("the graph was stopped")
            return EXIT_INTERRUPTED
    print(format_table(report))
    print(format_steps(report))
    if report.bag_path is not None:
        print(f"bag: {report.bag_path}")
    if report.failure:
        say(f"failed: {report.failure}")
    return report.exit_code


def console() -> None:
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())


if __name__ == "__main__":
    console()
