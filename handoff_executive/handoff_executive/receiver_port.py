"""The executive's receiver port over DDS: the re-plan on the held object (thesis §6.3) as
an /evaluate_receiver_grasps call.

`RosReceiverPort(node, object_msg, timeout)` sends each core `ReceiverRequest` (the
hander grasp as held, the warm-start receivers, the object's world pose when the
receiver's IK is asked) as the EvaluateReceiverGrasps request of
`handoff_ros.receiver_conversions` to receiver_grasp_planner, which runs the same
`ReceiverPlanner.evaluate` as `handoff execute`, so receivers on other hosts work the
same; the answer becomes a `ReceiverReply`.

Threading: the client lives on `node` in a `ReentrantCallbackGroup`; `evaluate` is called
from a worker thread (an action's execute callback) while `node` spins on a
`MultiThreadedExecutor`, and waits for the answer (`handoff_ros.calls.call_service`:
call_async and an Event, bounded by `timeout`). It never hangs and never raises for a
failed search: a service that is not up within `timeout` [s], an answer that does not
come within it (the request is then dropped), a request the message cannot carry or a
refusal by the node is an empty reply saying why. Setting `stop` abandons the wait
within 50 ms with `CallCancelledError` (a cancelled goal).
"""

from __future__ import annotations

import math
import threading
import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from handoff_core.errors import HandoffError
from handoff_core.execution.receiver_port import ReceiverReply, ReceiverRequest
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import EvaluateReceiverGrasps
from handoff_ros import graph
from handoff_ros.calls import CallCancelledError, call_service
from handoff_ros.receiver_conversions import replan_request_msg, reply_from_response

RECEIVER_TIMEOUT = 120.0
"""Default longest wait for the service and for one search [s] (a re-plan takes 2-30 s)."""


class RosReceiverPort:
    """ReceiverPort over /evaluate_receiver_grasps (module docstring).

    object_msg: the object as the executive was given it (id, mesh file or inline mesh;
    its pose is set per request); timeout: the longest wait for the service to be up and
    then for its answer [s]; service: the service name (relative names resolve in
    `node`'s namespace); stop: abandons a wait when set.
    """

    def __init__(
        self,
        node: Node,
        object_msg: ObjectDescription | None = None,
        timeout: float = RECEIVER_TIMEOUT,
        service: str = graph.EVALUATE_RECEIVER_GRASPS,
        stop: threading.Event | None = None,
    ) -> None:
        if not (math.isfinite(timeout) and timeout > 0):
            raise HandoffError(
                f"receiver port timeout must be a finite number > 0 s, got {timeout}"
            )
        self.node = node
        self.object_msg = object_msg
        self.timeout = float(timeout)
        self.stop = stop
        self.client = node.create_client(
            EvaluateReceiverGrasps,
            service,
            qos_profile=graph.SERVICE_QOS,
            callback_group=ReentrantCallbackGroup(),
        )

    def evaluate(self, request: ReceiverRequest) -> ReceiverReply:
        """The receivers of the node, or an empty reply saying why there are none."""
        t = time.perf_counter()
        if self.object_msg is None:
            return ReceiverReply([], "receiver port: no object message was given")
        try:
            msg = replan_request_msg(request, self.object_msg)
        except HandoffError as exc:
            return ReceiverReply([], f"receiver request: {exc}")
        name = self.client.service_name
        try:
            response = call_service(
                self.client, msg, self.timeout, f"receiver planner {name}", self.stop
            )
            return reply_from_response(response)
        except CallCancelledError:
            raise
        except HandoffError as exc:
            return ReceiverReply([], str(exc), time.perf_counter() - t)

    def close(self) -> None:
        """Destroy the client."""
        self.node.destroy_client(self.client)
