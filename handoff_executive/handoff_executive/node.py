"""handoff_executive: the whole handoff (thesis §1) executed over the graph, as an action.

Names are relative (handoff_ros.graph), shown here as in the default graph:

- topic /handoff/markers (visualization_msgs/MarkerArray, RESULT_QOS): with placement
  "optimize", the handoff pose chosen and the candidates' scores (handoff_ros.markers);
- action /execute_handoff (handoff_msgs/action/ExecuteHandoff): goal = the object and
  planning options (n, K, seed, first rank, planning deadline); feedback = the phase and a
  line of text; result = success, the failure code (handoff_msgs/HandoffFailure), the
  phase records, the hander rank and receiver grasp used, the final object pose. One goal
  at a time (there is one simulator): a goal that arrives while another runs is rejected.
  A bad goal (an object that cannot be loaded; n, K or seed out of the planners' ranges; a
  first rank beyond K_h; a planning deadline not in [0, 86400] s) ends ABORTED with
  "refused: <reason>" before anything moves.
  A goal whose handoff failed ends ABORTED with the result filled; a succeeded one
  SUCCEEDED; a cancelled one CANCELED once both arms have stopped where they were (the
  running trajectories are cancelled at once, within one driver step).

The node runs the core's five phases (`handoff_core.execution.HandoffExecutive`) and
only converts: the world is jaco_sim_driver (/reset_scene, /<arm>/execute_trajectory,
/<arm>/gripper_command, /handoff/sim_monitor: `driver_port.DriverWorldPort`), every arm
motion is planned by arm_motion_planner (/plan_arm_trajectory: `motion_port.RosMotionPort`),
the plan by hander_grasp_planner (/plan_handoff, for the object as it settled on the
table, read from the simulator). The object's pose during the handoff is read from the
simulator in place of perception.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from handoff_core.deadline import check_deadline
from handoff_core.errors import ExecutionCancelledError, HandoffError, PlanningError
from handoff_core.execution import ExecutionParams, HandoffExecutive
from handoff_core.objects import GraspObject
from handoff_core.params import HanderParams, ReceiverParams
from handoff_core.results import HandoffPlan
from handoff_core.scene import load_scene
from handoff_executive.cancel import Cancellable, HandoffCancelledError
from handoff_executive.driver_port import DriverWorldPort
from handoff_executive.motion_port import RosMotionPort
from handoff_executive.receiver_port import RosReceiverPort
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import PlanHandoff
from handoff_ros import graph
from handoff_ros.calls import call_service
from handoff_ros.conversions import matrix_to_pose, object_from_msg
from handoff_ros.execution_conversions import failure_result, plan_from_msg, result_to_msg
from handoff_ros.markers import MarkerKey, placement_markers
from handoff_ros.parameters import (
    ParameterSpec,
    declare,
    mesh_policy_from,
    mesh_policy_specs,
    values,
)
from handoff_ros.runtime import spin_node

_DEFAULTS = ExecutionParams()
PARAMETERS = [
    ParameterSpec(
        "scene", "scenes/handoff.yaml", "Scene file (relative to the config dir).", read_only=True
    ),
    ParameterSpec("n_hander", _DEFAULTS.n_hander, "Hander annealing iterations n_h.", 1, 10**7),
    ParameterSpec("k_hander", _DEFAULTS.k_hander, "Hander grasps kept K_h.", 1, 100),
    ParameterSpec("n_receiver", _DEFAULTS.n_receiver, "Receiver iterations n_r.", 1, 10**7),
    ParameterSpec("k_receiver", _DEFAULTS.k_receiver, "Receiver grasps kept K_r.", 1, 100),
    ParameterSpec("seed", _DEFAULTS.seed, "Seed of planning and motion planning.", 0, 2**31 - 1),
    ParameterSpec(
        "replan_warm",
        _DEFAULTS.replan_warm,
        "Seed the receiver re-plan on the held object with the planned receivers (§6.3).",
    ),
    ParameterSpec(
        "replan_ik",
        _DEFAULTS.replan_ik,
        "Check the receiver arm's IK inside the re-plan's search (an avoid list, §3.2.2).",
    ),
    ParameterSpec(
        "placement",
        _DEFAULTS.placement,
        "Handoff pose: 'fixed' (the scene's handoff.X_WO) or 'optimize' (chosen, §6.3).",
        choices=("fixed", "optimize"),
    ),
    ParameterSpec("plan_timeout", 600.0, "Longest wait for /plan_handoff [s].", 1.0, 86400.0),
    ParameterSpec(
        "service_timeout",
        120.0,
        "Longest wait for one driver or motion-planner call [s] (read at start).",
        1.0,
        3600.0,
        read_only=True,
    ),
    *mesh_policy_specs(),
]


class HandoffExecutiveNode(Node):
    """ROS 2 shell around handoff_core.execution.HandoffExecutive (module docstring)."""

    executor_threads = 6

    def __init__(self) -> None:
        super().__init__("handoff_executive")
        declare(self, PARAMETERS)
        p = values(self, PARAMETERS)
        self._scene_file = p["scene"]
        self._scene = load_scene(self._scene_file)
        self._group = ReentrantCallbackGroup()
        self._plan_client = self.create_client(
            PlanHandoff, graph.PLAN_HANDOFF, callback_group=self._group
        )
        self._busy = threading.Lock()
        self._cancel = threading.Event()
        self._world = DriverWorldPort(self, timeout=p["service_timeout"])
        self._motion = RosMotionPort(
            self, timeout=p["service_timeout"], scene=self._scene, stop=self._cancel
        )
        self._receivers = RosReceiverPort(self, timeout=p["plan_timeout"], stop=self._cancel)
        self._markers = self.create_publisher(MarkerArray, graph.MARKERS, graph.RESULT_QOS)
        self._drawn: list[MarkerKey] = []
        self._server = ActionServer(
            self,
            ExecuteHandoff,
            graph.EXECUTE_HANDOFF,
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel,
            callback_group=self._group,
        )
        self.get_logger().info(
            f"serving {self.resolve_service_name(graph.EXECUTE_HANDOFF)} for scene "
            f"{self._scene.name!r}"
        )

    # ------------------------------------------------------------------ action callbacks
    def _on_goal(self, _goal: ExecuteHandoff.Goal) -> GoalResponse:
        if self._busy.locked():
            self.get_logger().warning("goal rejected: a handoff is being executed")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel(self, _goal_handle) -> CancelResponse:
        self.get_logger().info("cancel requested: stopping both arms")
        self._cancel.set()
        try:
            self._world.cancel()
        except HandoffError as exc:
            self.get_logger().warning(f"stopping the arms: {exc}")
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle) -> ExecuteHandoff.Result:
        if not self._busy.acquire(blocking=False):
            goal_handle.abort()
            return failure_result("a handoff is being executed", self._stamp())
        try:
            self._cancel.clear()
            return self._run(goal_handle)
        finally:
            self._busy.release()

    # ------------------------------------------------------------------ the run
    def _stamp(self):
        return self.get_clock().now().to_msg()

    def _params(self, goal: ExecuteHandoff.Goal) -> ExecutionParams:
        """The goal's planning options over the parameters; HandoffError when one is out
        of the planners' ranges (`handoff_core.params.RANGES`), the first rank is beyond
        the K_h grasps planned, or the planning deadline is not in [0, MAX_DEADLINE] s."""
        check_deadline(goal.planning_deadline, "planning_deadline")
        p = values(self, PARAMETERS)
        params = ExecutionParams(
            scene=self._scene_file,
            seed=int(goal.seed) if goal.seed >= 0 else int(p["seed"]),
            n_hander=int(goal.n_hander or p["n_hander"]),
            k_hander=int(goal.k_hander or p["k_hander"]),
            n_receiver=int(goal.n_receiver or p["n_receiver"]),
            k_receiver=int(goal.k_receiver or p["k_receiver"]),
            rank=int(goal.rank or 1),
            replan_warm=bool(p["replan_warm"]),
            replan_ik=bool(p["replan_ik"]),
            placement=str(p["placement"]),
        )
        params.validate()
        if params.rank > params.k_hander:
            raise PlanningError(
                f"rank {params.rank} is beyond the k_hander = {params.k_hander} grasps planned"
            )
        HanderParams(n_iterations=params.n_hander, k=params.k_hander, seed=params.seed).validate()
        ReceiverParams(
            n_iterations=params.n_receiver, k=params.k_receiver, seed=params.seed
        ).validate()
        return params

    def _run(self, goal_handle) -> ExecuteHandoff.Result:
        goal: ExecuteHandoff.Goal = goal_handle.request
        t0 = time.monotonic()
        log = self.get_logger()

        def progress(phase: str, text: str) -> None:
            feedback = ExecuteHandoff.Feedback(
                phase=phase, text=text, elapsed=time.monotonic() - t0
            )
            goal_handle.publish_feedback(feedback)
            log.info(f"[{phase}] {text}")

        try:  # bad input: refused before anything moves
            params = self._params(goal)
            params.validate()
            object_msg = goal.object
            if object_msg.source == ObjectDescription.SOURCE_KNOWN_ID and not object_msg.id:
                object_msg = _with_pose(object_msg, None)
                object_msg.id = self._scene.object_spec  # '': the scene's object
            obj = object_from_msg(object_msg, mesh_policy_from(values(self, PARAMETERS)))
            self._motion.object_msg = object_msg
            self._receivers.object_msg = object_msg
            executive = HandoffExecutive(
                obj,
                params,
                progress,
                motion=Cancellable(self._motion, self._cancel),
                receivers=Cancellable(self._receivers, self._cancel),
                cancelled=self._cancel.is_set,
                on_placement=lambda placement: self._draw(obj, placement),
            )
        except HandoffError as exc:
            log.warning(f"goal refused: {exc}")
            goal_handle.abort()
            return failure_result(f"refused: {exc}", self._stamp())
        try:
            progress("setup", f"resetting the scene with {obj.name}")
            self._world.reset(_with_pose(object_msg, None))
            result = executive.run(
                lambda X_WO: self._plan(object_msg, obj, params, X_WO, goal.planning_deadline),
                Cancellable(self._world, self._cancel),
            )
        except (HandoffCancelledError, ExecutionCancelledError):
            phase, phases = executive.stopped("cancelled")
            log.info(f"handoff cancelled in {phase}; both arms stopped")
            goal_handle.canceled()
            return failure_result("cancelled", self._stamp(), phase, phases)
        except HandoffError as exc:
            phase, phases = executive.stopped(str(exc))
            log.warning(f"handoff stopped in {phase}: {exc}")
            goal_handle.abort()
            return failure_result(str(exc), self._stamp(), phase, phases)
        except Exception as exc:  # keep serving: the goal fails with the reason
            reason = f"internal error: {type(exc).__name__}: {exc}"
            phase, phases = executive.stopped(reason)
            log.error(f"goal failed in {phase}: {type(exc).__name__}: {exc}")
            goal_handle.abort()
            return failure_result(reason, self._stamp(), phase, phases)
        msg = result_to_msg(result, self._stamp())
        if result.success:
            log.info(f"handoff succeeded in {result.timing.get('total', 0.0):.1f} s")
            goal_handle.succeed()
        else:
            log.warning(f"handoff failed: {result.failure.name}: {result.message}")
            goal_handle.abort()
        return msg

    def _draw(self, obj: GraspObject, placement) -> None:
        """The chosen handoff pose and the candidates' scores on /handoff/markers."""
        markers, self._drawn = placement_markers(obj, placement, self._stamp(), self._drawn)
        self._markers.publish(markers)
        best = placement.best
        self.get_logger().info(
            f"handoff pose chosen at {np.round(best.X_WO[:3, 3], 3).tolist()} m, wrist "
            f"{np.degrees(best.angle):+.0f} deg: score {best.score:.3f} (fixed pose "
            f"{placement.fixed.score:.3f}, {len(placement.candidates)} candidates)"
        )

    def _plan(
        self,
        object_msg: ObjectDescription,
        obj: GraspObject,
        params: ExecutionParams,
        X_WO: np.ndarray,
        deadline: float = 0.0,
    ) -> HandoffPlan:
        """/plan_handoff for the object where it settled (X_WO, world frame)."""
        request = PlanHandoff.Request()
        request.object = _with_pose(object_msg, X_WO)
        request.n_hander = params.n_hander
        request.k_hander = params.k_hander
        request.n_receiver = params.n_receiver
        request.k_receiver = params.k_receiver
        request.seed = params.seed
        request.target_angle = float("nan")
        request.evaluate_pairs = True
        request.deadline = float(deadline)
        timeout = float(values(self, PARAMETERS)["plan_timeout"])
        response = call_service(
            self._plan_client, request, timeout, graph.PLAN_HANDOFF, self._cancel
        )
        if not response.success:
            raise HandoffError(f"/plan_handoff refused: {response.message}")
        return plan_from_msg(response.result, obj.name)


def _with_pose(msg: ObjectDescription, X_WO: np.ndarray | None) -> ObjectDescription:
    """A copy of the object description at X_WO in the world frame (None: an unset
    pose, all-zero orientation: at rest on the table for /reset_scene)."""
    out = ObjectDescription(
        source=msg.source,
        id=msg.id,
        mesh_path=msg.mesh_path,
        mesh_scale=msg.mesh_scale,
        mesh=msg.mesh,
    )
    out.pose.header.frame_id = "world"
    if X_WO is None:
        out.pose.pose.orientation.w = 0.0
    else:
        out.pose.pose = matrix_to_pose(X_WO)
    return out


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run handoff_executive handoff_executive`."""
    spin_node(HandoffExecutiveNode, args)


if __name__ == "__main__":
    main()
