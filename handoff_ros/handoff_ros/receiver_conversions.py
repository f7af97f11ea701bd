"""The re-plan on the held object over /evaluate_receiver_grasps (thesis §6.3).

Client side (the executive's `RosReceiverPort`): a core `ReceiverRequest` (the hander
grasp as held, the search parameters, the warm-start receivers, the object's pose for
the receiver's IK) as an EvaluateReceiverGrasps request, and the response as a
`ReceiverReply`. Server side (receiver_grasp_planner): the request's `warm_start`
grasps and, with `receiver_ik`, the object's pose in the receiver arm's base frame (any
frame id of the graph's convention, `Scene.resolve_pose`) as the planner's `ReceiverIK`.

The service carries n_r, K_r, the seed, G and the GWS parameters of `ReceiverParams`;
the other fields (pool, weights, hull_penalized, avoid_hander) are the receiver node's
parameters.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from handoff_core.arm import ArmModel
from handoff_core.errors import HandoffError
from handoff_core.execution.receiver_port import ReceiverReply, ReceiverRequest
from handoff_core.receiver_planner import ReceiverIK
from handoff_core.results import GraspResult
from handoff_core.scene import WORLD_FRAME, Scene
from handoff_msgs.msg import GraspCandidate, ObjectDescription
from handoff_msgs.srv import EvaluateReceiverGrasps
from handoff_ros.conversions import (
    grasp_from_msg,
    grasp_to_msg,
    matrix_to_pose,
    pair_from_msg,
    pose_to_matrix,
)


def replan_request_msg(
    request: ReceiverRequest, object_msg: ObjectDescription
) -> EvaluateReceiverGrasps.Request:
    """The EvaluateReceiverGrasps request of a re-plan; `object_msg` names the object (id,
    mesh file or inline mesh), its pose is set to `request.X_WO` (world) for the IK."""
    p = request.params
    obj = ObjectDescription(
        source=object_msg.source,
        id=object_msg.id,
        mesh_path=object_msg.mesh_path,
        mesh_scale=object_msg.mesh_scale,
        mesh=object_msg.mesh,
    )
    obj.pose.header.frame_id = WORLD_FRAME
    if request.X_WO is not None:
        obj.pose.pose = matrix_to_pose(np.asarray(request.X_WO, dtype=float))
    return EvaluateReceiverGrasps.Request(
        object=obj,
        hander_grasp=grasp_to_msg(request.held),
        n_receiver=int(p.n_iterations),
        k_receiver=int(p.k),
        seed=int(p.seed),
        target_angle=float(p.target_angle),
        gws_mu=float(p.gws_mu),
        gws_cone_edges=int(p.gws_cone_edges),
        warm_start=[grasp_to_msg(g) for g in request.warm_start],
        receiver_ik=request.X_WO is not None,
    )


def reply_from_response(response: EvaluateReceiverGrasps.Response) -> ReceiverReply:
    """The core reply of a response: its pairs, or none and the node's message."""
    if not response.success:
        return ReceiverReply([], f"receiver node refused: {response.message}", response.seconds)
    return ReceiverReply(
        [pair_from_msg(m) for m in response.pairs],
        response.rejection_reason,
        response.seconds,
    )


def warm_start_grasps(
    msgs: Sequence[GraspCandidate], n_amplitudes: int | None = None
) -> list[GraspResult]:
    """The warm-start receiver grasps of a request; HandoffError naming the grasp unless
    each has a valid pose and fingers (`grasp_from_msg`) and `n_amplitudes` finite
    eigengrasp amplitudes (the receiver gripper's eigengrasps; None: as many as the first)."""
    warm = [grasp_from_msg(m, f"warm_start[{i}]") for i, m in enumerate(msgs)]
    for i, grasp in enumerate(warm):
        a = np.asarray(grasp.amplitudes, dtype=float).reshape(-1)
        if n_amplitudes is None:
            n_amplitudes = a.size
        if a.size != n_amplitudes:
            raise HandoffError(
                f"warm_start[{i}].eigengrasp_amplitudes has {a.size} values; the receiver "
                f"gripper has {n_amplitudes} eigengrasps"
            )
        if not np.all(np.isfinite(a)):
            raise HandoffError(f"warm_start[{i}].eigengrasp_amplitudes has NaN or infinite values")
    return warm


def replan_inputs(
    request: EvaluateReceiverGrasps.Request,
    scene: Scene,
    arm_name: str,
    arm: ArmModel | None,
    n_amplitudes: int | None = None,
) -> tuple[list[GraspResult], ReceiverIK | None]:
    """(warm-start grasps, receiver IK) of a request, for the planner's `evaluate`.

    `arm`: the receiver arm (tip at its palm), needed only with `receiver_ik`;
    `n_amplitudes`: the receiver gripper's eigengrasp count (`warm_start_grasps`). Raises
    HandoffError naming the field for a malformed warm-start grasp or object pose.
    """
    warm = warm_start_grasps(request.warm_start, n_amplitudes)
    if not request.receiver_ik:
        return warm, None
    if arm is None:
        raise HandoffError("receiver_ik: this receiver node has no arm model")
    X = pose_to_matrix(request.object.pose.pose, "object.pose (receiver_ik)")
    X_BO = scene.resolve_pose(
        request.object.pose.header.frame_id,
        X,
        f"{arm_name}_base",
        default="hander_base",
        what="object.pose.header.frame_id",
    )
    return warm, ReceiverIK(arm, X_BO)
