"""The executive's motion port over DDS: `MotionPort.plan` as a /plan_arm_trajectory call.

`RosMotionPort(node, object_msg, timeout)` sends each `MotionRequest` as the
PlanArmTrajectory request of `handoff_ros.motion_conversions` (palm targets and the
object pose in the world frame, the object as the executive was given it) to
arm_motion_planner, which plans it with the same `LocalMotion` as `handoff execute`, and
turns the answer into a `MotionResult` (q_goal: the trajectory's last configuration).

Threading: the client lives on `node` in a `ReentrantCallbackGroup`; `plan` is called
from a worker thread (an action's execute callback) while `node` spins on a
`MultiThreadedExecutor`, and waits for the answer (`handoff_ros.calls.call_service`). It
never hangs and never raises for a bad request: a service that is not up within
`timeout` [s], an answer that does not come within `timeout` (the request is then
dropped), or a request that the message cannot carry is a failed result saying so (code
PLANNING_TIMEOUT for the first two, INVALID_GOAL for the last). Setting `stop` abandons
the wait within 50 ms with `CallCancelledError` (a cancelled goal).

Make one port per node and set `object_msg` per goal: a client that calls right after
it was created can lose its first answer (README, "Concurrency"), and every port holds a
client until `close()`.
"""

from __future__ import annotations

import math
import threading

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from handoff_core.errors import HandoffError
from handoff_core.execution.ports import MotionRequest
from handoff_core.motion.types import MotionResult
from handoff_core.results import RejectionCode
from handoff_core.scene import Scene, load_scene
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros import graph
from handoff_ros.calls import CallCancelledError, call_service
from handoff_ros.motion_conversions import motion_request_to_msg, result_from_response

MOTION_TIMEOUT = 60.0
"""Default longest wait for the service and for one plan [s] (a plan takes 0.1-5 s)."""


class RosMotionPort:
    """MotionPort over /plan_arm_trajectory (module docstring).

    object_msg: the object as the executive was given it (id, mesh file or inline mesh;
    its pose is set per request), None for requests that never need it; timeout: the
    longest wait for the service to be up and then for its answer [s]; scene: the
    frames of the arms' bases for world-frame palm targets (default: the default scene;
    pass the executive's); service: the service name (relative names resolve in
    `node`'s namespace); stop: abandons a wait when set.
    """

    def __init__(
        self,
        node: Node,
        object_msg: ObjectDescription | None = None,
        timeout: float = MOTION_TIMEOUT,
        scene: Scene | None = None,
        service: str = graph.PLAN_ARM_TRAJECTORY,
        stop: threading.Event | None = None,
    ) -> None:
        if not (math.isfinite(timeout) and timeout > 0):
            raise HandoffError(f"motion port timeout must be a finite number > 0 s, got {timeout}")
        self.node = node
        self.object_msg = object_msg
        self.timeout = float(timeout)
        self.scene = scene if scene is not None else load_scene()
        self.stop = stop
        self.client = node.create_client(
            PlanArmTrajectory,
            service,
            qos_profile=graph.SERVICE_QOS,
            callback_group=ReentrantCallbackGroup(),
        )

    def plan(self, request: MotionRequest) -> MotionResult:
        """The planned motion, or a failed result saying why there is none."""
        try:
            msg = motion_request_to_msg(request, self.scene, self.object_msg)
        except HandoffError as exc:
            return MotionResult(False, RejectionCode.INVALID_GOAL, str(exc))
        name = self.client.service_name
        try:
            response = call_service(
                self.client, msg, self.timeout, f"motion planner {name}", self.stop
            )
        except CallCancelledError:
            raise
        except HandoffError as exc:
            return MotionResult(False, RejectionCode.PLANNING_TIMEOUT, str(exc))
        return result_from_response(response)

    def close(self) -> None:
        """Destroy the client."""
        self.node.destroy_client(self.client)
