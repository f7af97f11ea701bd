"""Conversions between handoff_msgs / geometry_msgs / trajectory_msgs / sensor_msgs and
handoff_core types (the one place every node converts messages).

Every function that reads a request validates it and raises a HandoffError with
the reason, which the nodes answer as `success=false`.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from handoff_core.errors import HandoffError, ObjectError, TrajectoryError
from handoff_core.mesh_policy import MeshPolicy
from handoff_core.motion.trajectory import Trajectory
from handoff_core.objects import KNOWN_OBJECT_IDS, GraspObject, load_object, object_from_mesh
from handoff_core.results import (
    Contact,
    GraspResult,
    HandoffPlan,
    ReceiverEvaluation,
    ReceiverPair,
    RejectionCode,
)
from handoff_core.results import RankedGrasp as CoreRankedGrasp
from handoff_core.scene import WORLD_FRAME, Scene
from handoff_core.transforms import make_pose, matrix_to_quat, quat_to_matrix
from handoff_msgs.msg import Contact as ContactMsg
from handoff_msgs.msg import (
    ExecutionResult,
    GraspCandidate,
    GraspPair,
    ObjectDescription,
    RankedGrasp,
    RankedGrasps,
)
from handoff_msgs.srv import EvaluateReceiverGrasps, PlanHandoff
from handoff_ros.serialized import SerializedStream

if TYPE_CHECKING:  # the simulator's types, without importing PyBullet at run time
    from handoff_core.algorithm1 import ReceiverJob
    from handoff_core.sim.driver import DriverEvent
    from handoff_core.sim.robot import JointStateSnapshot

QUATERNION_TOLERANCE = 1e-3


def duration_msg(seconds: float) -> Duration:
    """builtin_interfaces/Duration of a non-negative time [s] (nanosecond rounding)."""
    ns = round(float(seconds) * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_seconds(d: Duration) -> float:
    """Seconds of a builtin_interfaces/Duration."""
    return d.sec + d.nanosec * 1e-9


def pose_to_matrix(pose: Pose, what: str = "pose") -> np.ndarray:
    """`X` from a geometry_msgs/Pose; HandoffError for NaN or a non-unit quaternion."""
    p = np.array([pose.position.x, pose.position.y, pose.position.z])
    q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
    if not np.all(np.isfinite(p)):
        raise HandoffError(f"{what}: position has NaN or infinite values")
    if not np.all(np.isfinite(q)):
        raise HandoffError(f"{what}: orientation has NaN or infinite values")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise HandoffError(f"{what}: orientation quaternion is not normalized (norm {norm:.6g})")
    return make_pose(quat_to_matrix(q), p)


def matrix_to_pose(X: np.ndarray) -> Pose:
    """geometry_msgs/Pose of a 4x4 pose."""
    x, y, z, w = (float(v) for v in matrix_to_quat(X[:3, :3]))
    return Pose(
        position=Point(x=float(X[0, 3]), y=float(X[1, 3]), z=float(X[2, 3])),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
    )


def object_from_msg(msg: ObjectDescription, policy: MeshPolicy | None = None) -> GraspObject:
    """The object a request names: a known id, a mesh file, or an inline mesh.

    Mesh files are read only as `policy` allows (`handoff_core.mesh_policy`: under its
    roots, within its size limit; default `MeshPolicy.default()`), inline meshes only
    within its face and vertex limits (files: within its face limit once read). A mesh
    that is not watertight is repaired (`GraspObject.repair`, `GraspObject.notes` for the
    response message). mesh_scale: 0 means 1; otherwise a finite number > 0.
    """
    policy = policy if policy is not None else MeshPolicy.default()
    if msg.mesh_scale == 0.0:
        scale = 1.0
    elif math.isfinite(msg.mesh_scale) and msg.mesh_scale > 0.0:
        scale = msg.mesh_scale
    else:
        raise ObjectError(
            f"object.mesh_scale must be 0 (1.0) or a finite number > 0, got {msg.mesh_scale!r}"
        )
    if msg.source == ObjectDescription.SOURCE_KNOWN_ID:
        if not msg.id:
            raise ObjectError("object.id is empty (source SOURCE_KNOWN_ID)")
        if msg.id not in KNOWN_OBJECT_IDS:
            raise ObjectError(
                f"unknown object id {msg.id[:64]!r}: known ids are {', '.join(KNOWN_OBJECT_IDS)} "
                "(a mesh file is source SOURCE_MESH_FILE)"
            )
        return load_object(msg.id)
    if msg.source == ObjectDescription.SOURCE_MESH_FILE:
        if not msg.mesh_path:
            raise ObjectError("object.mesh_path is empty (source SOURCE_MESH_FILE)")
        return load_object(policy.resolve(msg.mesh_path), scale=scale, max_faces=policy.max_faces)
    if msg.source == ObjectDescription.SOURCE_INLINE_MESH:
        policy.check_inline(len(msg.mesh.vertices), len(msg.mesh.triangles))
        vertices = np.array([[v.x, v.y, v.z] for v in msg.mesh.vertices], dtype=float) * scale
        faces = np.array([list(t.vertex_indices) for t in msg.mesh.triangles], dtype=np.int64)
        return object_from_mesh(
            vertices.reshape(-1, 3),
            faces.reshape(-1, 3),
            msg.id or "mesh",
            max_faces=policy.max_faces,
        )
    raise ObjectError(f"object.source {msg.source} is not one of 0 (id), 1 (mesh file), 2 (mesh)")


def contact_to_msg(contact: Contact) -> ContactMsg:
    """handoff_msgs/Contact of a core contact."""
    p, n = contact.p_OC, contact.n_OC
    return ContactMsg(
        point=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        normal=Vector3(x=float(n[0]), y=float(n[1]), z=float(n[2])),
        link=contact.link,
    )


def contact_from_msg(msg: ContactMsg) -> Contact:
    """Core contact of a handoff_msgs/Contact."""
    return Contact(
        p_OC=np.array([msg.point.x, msg.point.y, msg.point.z]),
        n_OC=np.array([msg.normal.x, msg.normal.y, msg.normal.z]),
        link=msg.link,
    )


def grasp_to_msg(grasp: GraspResult) -> GraspCandidate:
    """handoff_msgs/GraspCandidate of a core grasp."""
    return GraspCandidate(
        gripper=grasp.gripper,
        pose=matrix_to_pose(grasp.X_OG),
        eigengrasp_amplitudes=[float(v) for v in grasp.amplitudes],
        finger_joint_names=list(grasp.finger_joint_names),
        finger_joint_positions=[float(v) for v in grasp.q_fingers],
        contacts=[contact_to_msg(c) for c in grasp.contacts],
        cost=float(grasp.cost),
        epsilon=float(grasp.epsilon),
        volume=float(grasp.volume),
        quality=float(grasp.quality),
        ik_feasible=bool(grasp.ik_feasible),
        arm_joint_names=list(grasp.arm_joint_names),
        arm_joint_positions=[] if grasp.q_arm is None else [float(v) for v in grasp.q_arm],
        rejection_code=int(grasp.rejection_code),
        rejection_reason=grasp.rejection_reason,
    )


def grasp_from_msg(msg: GraspCandidate, what: str = "grasp") -> GraspResult:
    """Core grasp of a handoff_msgs/GraspCandidate (pose validated)."""
    q_fingers = np.asarray(msg.finger_joint_positions, dtype=float)
    if not np.all(np.isfinite(q_fingers)):
        raise HandoffError(f"{what}: finger_joint_positions has NaN or infinite values")
    if len(msg.finger_joint_names) != len(q_fingers):
        raise HandoffError(
            f"{what}: {len(msg.finger_joint_names)} finger joint names "
            f"but {len(q_fingers)} positions"
        )
    return GraspResult(
        gripper=msg.gripper,
        X_OG=pose_to_matrix(msg.pose, f"{what}.pose"),
        amplitudes=np.asarray(msg.eigengrasp_amplitudes, dtype=float),
        finger_joint_names=list(msg.finger_joint_names),
        q_fingers=q_fingers,
        contacts=[contact_from_msg(c) for c in msg.contacts],
        cost=msg.cost,
        epsilon=msg.epsilon,
        volume=msg.volume,
        quality=msg.quality,
        ik_feasible=msg.ik_feasible,
        arm_joint_names=list(msg.arm_joint_names),
        q_arm=np.asarray(msg.arm_joint_positions, dtype=float) if msg.arm_joint_positions else None,
        rejection_code=rejection_code_from_msg(msg.rejection_code, f"{what}.rejection_code"),
        rejection_reason=msg.rejection_reason,
    )


def rejection_code_from_msg(value: int, what: str = "rejection_code") -> RejectionCode:
    """The core RejectionCode of a handoff_msgs/RejectionCode value; HandoffError if unknown."""
    try:
        return RejectionCode(value)
    except ValueError:
        raise HandoffError(
            f"{what}: {value} is not a handoff_msgs/RejectionCode value "
            f"({', '.join(f'{c.name}={int(c)}' for c in RejectionCode)})"
        ) from None


def pair_to_msg(pair: ReceiverPair) -> GraspPair:
    """handoff_msgs/GraspPair of a core receiver pair."""
    return GraspPair(
        receiver=grasp_to_msg(pair.receiver),
        hull_intersects=bool(pair.hull_intersects),
        final_cost=float(pair.final_cost),
        pair_quality=float(pair.pair_quality),
    )


def pair_from_msg(msg: GraspPair) -> ReceiverPair:
    """Core receiver pair of a handoff_msgs/GraspPair."""
    return ReceiverPair(
        receiver=grasp_from_msg(msg.receiver, "receiver"),
        hull_intersects=msg.hull_intersects,
        final_cost=msg.final_cost,
        pair_quality=msg.pair_quality,
    )


def ranked_grasp_to_msg(ranked: CoreRankedGrasp) -> RankedGrasp:
    """handoff_msgs/RankedGrasp of a core ranked grasp (Q_r, Q_p in the lower-case fields)."""
    return RankedGrasp(
        rank=ranked.rank,
        hander=grasp_to_msg(ranked.hander),
        q_h=float(ranked.q_h),
        q_r=float(ranked.Q_r),
        q_p=float(ranked.Q_p),
        receivers=[pair_to_msg(r) for r in ranked.receivers],
        rejected_receivers=[grasp_to_msg(r) for r in ranked.rejected_receivers],
        receivers_code=int(ranked.receivers_code),
        receivers_reason=ranked.receivers_reason,
    )


def plan_to_msg(plan: HandoffPlan, request: ObjectDescription, hander_arm: str) -> RankedGrasps:
    """handoff_msgs/RankedGrasps of a plan (header left for the node to stamp)."""
    return RankedGrasps(
        object=request,
        hander_arm=hander_arm,
        grasps=[ranked_grasp_to_msg(g) for g in plan.grasps],
        pairs_evaluated=plan.pairs_evaluated,
        stage_names=list(plan.timing),
        stage_seconds=[float(v) for v in plan.timing.values()],
        rejected=[grasp_to_msg(r) for r in plan.rejected],
    )


def receiver_request_msg(
    job: ReceiverJob, request: PlanHandoff.Request
) -> EvaluateReceiverGrasps.Request:
    """The EvaluateReceiverGrasps request of one receiver job of a PlanHandoff request.

    The job fixes the hander grasp, the seed and the GWS parameters (the hander's
    quality scale); n_r, K_r and the target angle G are the plan request's (0 / NaN:
    the receiver node's parameters).
    """
    return EvaluateReceiverGrasps.Request(
        object=request.object,
        hander_grasp=grasp_to_msg(job.hander),
        n_receiver=request.n_receiver,
        k_receiver=request.k_receiver,
        seed=job.seed,
        target_angle=request.target_angle,
        gws_mu=float(job.gws.mu),
        gws_cone_edges=int(job.gws.cone_edges),
    )


def evaluation_to_response(
    evaluation: ReceiverEvaluation, response: EvaluateReceiverGrasps.Response
) -> EvaluateReceiverGrasps.Response:
    """Fill the pairs, Q_r, rejected candidates and the search's code of a receiver response."""
    response.pairs = [pair_to_msg(pair) for pair in evaluation.pairs]
    response.q_r = float(evaluation.Q_r)
    response.rejected = [grasp_to_msg(r) for r in evaluation.rejected]
    response.rejection_code = int(evaluation.rejection_code)
    response.rejection_reason = evaluation.reason
    return response


def evaluation_from_response(
    response: EvaluateReceiverGrasps.Response, job: ReceiverJob, what: str = "receiver"
) -> ReceiverEvaluation:
    """The core evaluation of a successful receiver response to `job` (GWS of the job)."""
    return ReceiverEvaluation(
        pairs=[pair_from_msg(m) for m in response.pairs],
        Q_r=response.q_r,
        rejected=[grasp_from_msg(m, f"{what}.rejected") for m in response.rejected],
        timing={"seconds": response.seconds},
        gws=job.gws,
        k=len(response.pairs),
        rejection_code=rejection_code_from_msg(response.rejection_code, f"{what}.rejection_code"),
        reason=response.rejection_reason,
    )


# --------------------------------------------------------------------------- trajectories
# One pair of converters between handoff_core.motion.trajectory.Trajectory (the one
# trajectory type) and trajectory_msgs/JointTrajectory, for the motion planner, the
# driver and every client. Joint order: messages carry joint names; core arrays follow
# them, or `joint_names` when given.


def trajectory_to_msg(traj: Trajectory, frame_id: str = "") -> JointTrajectory:
    """JointTrajectory with one point per sample (header stamp zero: "start on receipt").

    Velocities and accelerations are filled when the trajectory has them, else empty.
    """
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = list(traj.joint_names)
    v, a = traj.velocities, traj.accelerations
    msg.points = [
        JointTrajectoryPoint(
            positions=[float(x) for x in traj.positions[k]],
            velocities=[] if v is None else [float(x) for x in v[k]],
            accelerations=[] if a is None else [float(x) for x in a[k]],
            time_from_start=duration_msg(traj.times[k]),
        )
        for k in range(len(traj.times))
    ]
    return msg


def trajectory_from_msg(
    msg: JointTrajectory, joint_names: Sequence[str] | None = None
) -> Trajectory:
    """Core Trajectory of a JointTrajectory (times from time_from_start [s]).

    Every point needs one position per joint name. Velocities (accelerations) are used
    when every point gives one per joint, and absent when no point gives any (the
    trajectory's interpolation then estimates velocities); anything else is refused.
    Efforts are ignored. joint_names: reorder the columns to that order (every one must
    be in the message). TrajectoryError names the problem.
    """
    names = list(msg.joint_names)
    n = len(names)
    if not msg.points:
        raise TrajectoryError("trajectory has no points")
    columns: dict[str, list[list[float]]] = {"positions": [], "velocities": [], "accelerations": []}
    for i, pt in enumerate(msg.points):
        for what, values in columns.items():
            got = list(getattr(pt, what))
            if len(got) not in ((n,) if what == "positions" else (0, n)):
                raise TrajectoryError(f"point {i} has {len(got)} {what} for {n} joint names")
            values.append(got)
    arrays: dict[str, np.ndarray | None] = {}
    for what, values in columns.items():
        given = [len(v) == n for v in values]
        if any(given) and not all(given):
            raise TrajectoryError(f"{what} must be given on every point or on none")
        arrays[what] = np.array(values, dtype=float).reshape(len(values), n) if all(given) else None
    times = np.array([duration_seconds(p.time_from_start) for p in msg.points])
    order = list(range(n))
    if joint_names is not None:
        missing = [j for j in joint_names if j not in names]
        if missing:
            raise TrajectoryError(f"trajectory lacks joints {missing}")
        order = [names.index(j) for j in joint_names]
        names = list(joint_names)

    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[:, order]

    return Trajectory(
        names,
        times,
        pick(arrays["positions"]),
        pick(arrays["velocities"]),
        pick(arrays["accelerations"]),
    )


# --------------------------------------------------------------------------- joint states


def joint_positions(msg: JointState, joint_names: Sequence[str]) -> np.ndarray | None:
    """The named joints' positions [rad] from a JointState, or None if any is missing/NaN."""
    index = {n: i for i, n in enumerate(msg.name)}
    if any(n not in index or index[n] >= len(msg.position) for n in joint_names):
        return None
    q = np.array([msg.position[index[n]] for n in joint_names], dtype=float)
    return q if all(math.isfinite(v) for v in q) else None


def joint_state_msg(snapshot: JointStateSnapshot, stamp: Time) -> JointState:
    """sensor_msgs/JointState of a simulator snapshot: rad, rad/s, N m."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(snapshot.names)
    # array('d') is what the message stores: its setter takes one without a per-item check
    msg.position = array("d", np.asarray(snapshot.positions, dtype=float).tolist())
    msg.velocity = array("d", np.asarray(snapshot.velocities, dtype=float).tolist())
    msg.effort = array("d", np.asarray(snapshot.efforts, dtype=float).tolist())
    return msg


def joint_state_stream(names: Sequence[str]) -> SerializedStream:
    """`joint_state_msg` of joints `names`, kept serialized: `fill(stamp_ns, (positions,
    velocities, efforts))` gives its bytes (a stream's period, without a conversion)."""
    from handoff_core.sim.robot import JointStateSnapshot

    names = list(names)

    def make(sec: int, nanosec: int, blocks: Sequence[np.ndarray]) -> JointState:
        stamp = Time(sec=sec, nanosec=nanosec)
        return joint_state_msg(JointStateSnapshot(names, *blocks), stamp)

    return SerializedStream(make, [len(names)] * 3)


# --------------------------------------------------------------------------- simulated driver


def execution_result_msg(event: DriverEvent, stamp: Time) -> ExecutionResult:
    """handoff_msgs/ExecutionResult of a driver event."""
    msg = ExecutionResult()
    msg.header.stamp = stamp
    msg.header.frame_id = "world"
    msg.arm = event.arm
    msg.action = event.action
    msg.success = bool(event.success)
    msg.message = event.message
    msg.final_tracking_error = float(event.final_tracking_error)
    msg.contact_count = len(event.contact_links)
    msg.contact_links = list(event.contact_links)
    return msg


def reset_request(
    msg: ObjectDescription,
    scene: Scene,
    hander: str = "hander",
    policy: MeshPolicy | None = None,
) -> tuple[GraspObject, np.ndarray | None]:
    """(object, X_WO) of a ResetScene request.

    The object: as ObjectDescription says (mesh files and inline meshes as `policy`
    allows); a known-id request with an empty id means the scene's default object. The
    pose: in the frame named by pose.header.frame_id, in the frame-id convention of
    handoff_core.scene ("world", "<arm>" or "<arm>_base", "" the `hander` arm's base, as
    for plan_handoff). An all-zero orientation (an unset pose)
    puts the object at rest on the table at the scene's rest position instead.
    """
    if msg.source == ObjectDescription.SOURCE_KNOWN_ID and not msg.id:
        obj = load_object(scene.object_spec)
    else:
        obj = object_from_msg(msg, policy)
    o = msg.pose.pose.orientation
    if o.x == 0.0 and o.y == 0.0 and o.z == 0.0 and o.w == 0.0:
        return obj, None
    X = pose_to_matrix(msg.pose.pose, "object.pose")
    X_WO = scene.resolve_pose(
        msg.pose.header.frame_id,
        X,
        WORLD_FRAME,
        default=f"{hander}_base",
        what="object.pose.header.frame_id",
    )
    return obj, X_WO
