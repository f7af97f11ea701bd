"""Conversions between the handoff executive's motion requests and /plan_arm_trajectory.

`handoff_core.execution.ports.MotionRequest` <-> handoff_msgs/srv/PlanArmTrajectory
request, `attached.HandState` <-> handoff_msgs/msg/HandState, `WorldState` <-> the
request's `start` (handoff_msgs/msg/ArmSnapshot[]) and object, and the response ->
`MotionResult`. The client (`handoff_executive.motion_port.RosMotionPort`) and the server
(arm_motion_planner) use these, so a request planned over DDS is the `MotionRequest`
that `LocalMotion` would plan in process. Poses and meshes use the converters of
`handoff_ros.conversions`.

The request as the executive sends it (`motion_request_to_msg`):

- the palm target X_BG in the world frame: X_WG = X_WB X_BG, header.frame_id "world";
  a joint goal in `joint_positions`;
- every arm of the state in `start` (positions; finger_positions, empty for open);
- the object, `object_msg` as the executive was given it (id, mesh file or inline mesh),
  only when the request needs it: object_mode OBJECT_GIVEN with its pose X_WO in the
  world frame when the state has it as an obstacle, OBJECT_NONE otherwise (then the
  object only gives the mesh a hand holds);
- `hands`: finger joints and, for a hand holding the object, X_GO (object in palm);
- seeds concatenated in `seed_positions`; a seed whose size is not the planning arm's
  (the size of its start) is left out, as `LocalMotion` leaves out a stale hint;
- segment, ignore, blind_to and the three scale factors as they are.

Read back (`motion_request_from_msg`), the old fields keep their meaning and the new
ones default to it when empty or 0: an arm not in `start` is planned from the node's
measured joints and fingers; an arm in `start` from its snapshot alone (its empty
finger_positions: open fingers); object_mode OBJECT_DEFAULT keeps the node's object,
OBJECT_NONE drops it, OBJECT_GIVEN puts `object` at its pose (frame ids as in
ObjectDescription, "" the hander's base); `holding_object` drops the object obstacle in
every mode; a scale of 0 is 1; segment "" is "cartesian"; approach_distance counts for
GOAL_PALM_POSE only. Malformed fields raise HandoffError naming the field: an unknown
arm in start, hands or blind_to (or twice, or blind_to naming the planning arm), joint
or finger vectors of the wrong size, seed_positions not a multiple of the arm's dof, an
ignore entry that is not an obstacle kind ("table", "object", "arm"), a hand holding
the object when no object is given. Values (limits, NaN joints, scales) are judged by
the planner (`MotionRequest.validate`, `MotionPlanner`), as in process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from handoff_core.errors import HandoffError, PlanningError
from handoff_core.execution.attached import HandState
from handoff_core.execution.ports import MotionRequest
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.types import MotionResult, WorldState
from handoff_core.objects import GraspObject
from handoff_core.results import RejectionCode
from handoff_core.scene import WORLD_FRAME, Scene
from handoff_msgs.msg import ArmSnapshot, ObjectDescription
from handoff_msgs.msg import HandState as HandStateMsg
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros.conversions import (
    matrix_to_pose,
    pose_to_matrix,
    rejection_code_from_msg,
    trajectory_from_msg,
    trajectory_to_msg,
)

Request = PlanArmTrajectory.Request
GOAL_TYPES = {"pose": Request.GOAL_PALM_POSE, "joints": Request.GOAL_JOINTS}
GOAL_TYPES["cartesian"] = Request.GOAL_CARTESIAN
GOAL_NAMES = {v: k for k, v in GOAL_TYPES.items()}
IGNORABLE = ("table", "object", "arm")
"""Obstacle kinds a straight palm motion may leave out (`MotionPlanner.checker`)."""
DEFAULT_SEGMENT = "cartesian"
HANDER = "hander"
ObjectResolver = Callable[[ObjectDescription], GraspObject]


def _floats(values: Sequence[float]) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]


def object_given(msg: ObjectDescription) -> bool:
    """Whether an ObjectDescription names an object (the default message names none)."""
    return not (msg.source == ObjectDescription.SOURCE_KNOWN_ID and not msg.id)


# --------------------------------------------------------------------------- hands


def hand_to_msg(arm: str, hand: HandState) -> HandStateMsg:
    """handoff_msgs/HandState of `arm`'s hand: fingers, and X_GO when it holds the object."""
    msg = HandStateMsg(arm=arm, finger_positions=_floats(hand.q_fingers))
    if hand.held_mesh is not None and hand.X_GO is not None:
        msg.holds_object = True
        msg.object_in_palm = matrix_to_pose(np.asarray(hand.X_GO, dtype=float))
    return msg


def hand_from_msg(
    msg: HandStateMsg, n_fingers: int, obj: GraspObject | None, what: str = "hand"
) -> HandState:
    """The HandState of a message: n_fingers finger joints [rad]; `obj` is the object a
    holding hand holds (HandoffError when it holds one and `obj` is None)."""
    q = _vector(msg.finger_positions, n_fingers, f"{what}.finger_positions", f"{msg.arm} finger")
    if not msg.holds_object:
        return HandState(q)
    if obj is None:
        raise PlanningError(f"{what} ({msg.arm}) holds_object, but the request gives no object")
    X_GO = pose_to_matrix(msg.object_in_palm, f"{what}.object_in_palm")
    return HandState(q, obj.mesh, X_GO, obj.name)


# --------------------------------------------------------------------------- world


def world_to_msgs(state: WorldState) -> list[ArmSnapshot]:
    """`start` of a request planned from `state`: every arm's joints and fingers."""
    extra = sorted(set(state.finger_positions) - set(state.arm_positions))
    if extra:
        raise PlanningError(f"finger positions of {extra} without their arm's joints")
    return [
        ArmSnapshot(
            arm=name,
            positions=_floats(q),
            finger_positions=_floats(state.finger_positions.get(name, [])),
        )
        for name, q in state.arm_positions.items()
    ]


def object_to_msg(
    state: WorldState, hands: dict[str, HandState], object_msg: ObjectDescription | None
) -> tuple[int, ObjectDescription]:
    """(object_mode, object) of a request: the object at X_WO (world frame) when `state`
    has it, only its mesh when just a hand holds it, none otherwise."""
    obstacle = state.object_mesh is not None and state.X_WO is not None
    held = any(h.held_mesh is not None and h.X_GO is not None for h in hands.values())
    if not (obstacle or held):
        return Request.OBJECT_NONE, ObjectDescription()
    if object_msg is None or not object_given(object_msg):
        raise PlanningError("the request needs the object, but no object message was given")
    msg = ObjectDescription(
        source=object_msg.source,
        id=object_msg.id,
        mesh_path=object_msg.mesh_path,
        mesh_scale=object_msg.mesh_scale,
        mesh=object_msg.mesh,
    )
    if not obstacle:
        return Request.OBJECT_NONE, msg
    msg.pose.header.frame_id = WORLD_FRAME
    msg.pose.pose = matrix_to_pose(np.asarray(state.X_WO, dtype=float))
    return Request.OBJECT_GIVEN, msg


def world_from_msgs(
    start: Sequence[ArmSnapshot], planner: MotionPlanner, measured: WorldState
) -> WorldState:
    """`measured` (joints, fingers and object) with the arms of `start` replaced by their
    snapshots (joints; fingers, none meaning open)."""
    positions = {n: np.asarray(q, dtype=float).copy() for n, q in measured.arm_positions.items()}
    fingers = {n: np.asarray(q, dtype=float).copy() for n, q in measured.finger_positions.items()}
    seen: set[str] = set()
    for i, snap in enumerate(start):
        what = f"start[{i}]"
        entry = _arm(planner, snap.arm, f"{what}.arm", seen)
        positions[snap.arm] = _vector(
            snap.positions, entry.kinematics.nq, f"{what}.positions", f"{snap.arm} joint"
        )
        if len(snap.finger_positions):
            n = _finger_count(planner, snap.arm)
            fingers[snap.arm] = _vector(
                snap.finger_positions, n, f"{what}.finger_positions", f"{snap.arm} finger"
            )
        else:
            fingers.pop(snap.arm, None)
    return WorldState(positions, measured.object_mesh, measured.X_WO, measured.object_name, fingers)


# --------------------------------------------------------------------------- requests


def motion_request_to_msg(
    request: MotionRequest, scene: Scene, object_msg: ObjectDescription | None = None
) -> PlanArmTrajectory.Request:
    """The PlanArmTrajectory request planning `request` (module docstring); `object_msg`:
    the object as the executive was given it (its pose is replaced). HandoffError when
    the request cannot be said in the message (an unknown goal or arm, no object)."""
    if request.goal not in GOAL_TYPES:
        raise PlanningError(f"motion goal must be one of {tuple(GOAL_TYPES)}, got {request.goal!r}")
    msg = Request(arm=request.arm, goal_type=GOAL_TYPES[request.goal])
    if request.goal == "joints":
        msg.joint_positions = _floats(request.target)
    else:
        X_WB = scene.arm(request.arm).X_WB
        msg.palm_pose.header.frame_id = WORLD_FRAME
        msg.palm_pose.pose = matrix_to_pose(X_WB @ np.asarray(request.target, dtype=float))
    msg.approach_distance = float(request.approach_distance)
    msg.object_mode, msg.object = object_to_msg(request.state, request.hands, object_msg)
    msg.start = world_to_msgs(request.state)
    msg.hands = [hand_to_msg(arm, hand) for arm, hand in request.hands.items()]
    n = np.asarray(request.state.arm_positions.get(request.arm, [])).size
    msg.seed_positions = [
        v for q in request.seeds if n and np.asarray(q).size == n for v in _floats(q)
    ]
    msg.segment = request.segment
    msg.ignore = list(request.ignore)
    msg.blind_to = list(request.blind_to)
    msg.velocity_scale = float(request.velocity_scale)
    msg.acceleration_scale = float(request.acceleration_scale)
    msg.joint_step_scale = float(request.joint_step_scale)
    return msg


def motion_request_from_msg(
    msg: PlanArmTrajectory.Request,
    planner: MotionPlanner,
    measured: WorldState,
    resolve_object: ObjectResolver,
) -> MotionRequest:
    """The MotionRequest of a PlanArmTrajectory request (module docstring).

    measured: what the node knows (every arm's joints, the fingers it measured, its own
    object); resolve_object: the node's loader of `msg.object` (its mesh policy), called
    only when the request needs the object. HandoffError names a malformed field.
    """
    arm = msg.arm
    entry = planner.arm(arm)
    goal = GOAL_NAMES.get(msg.goal_type)
    if goal is None:
        raise PlanningError(
            f"goal_type {msg.goal_type} is not 0 (palm pose), 1 (joints) or 2 (cartesian)"
        )
    scene = planner.scene
    if goal == "joints":
        target = np.asarray(msg.joint_positions, dtype=float)
    else:
        X = pose_to_matrix(msg.palm_pose.pose, "palm_pose")
        base = f"{arm}_base"
        target = scene.resolve_pose(
            msg.palm_pose.header.frame_id, X, base, default=base, what="palm_pose.header.frame_id"
        )
    modes = (Request.OBJECT_DEFAULT, Request.OBJECT_NONE, Request.OBJECT_GIVEN)
    if msg.object_mode not in modes:
        raise PlanningError(
            f"object_mode {msg.object_mode} is not 0 (default), 1 (none) or 2 (given)"
        )
    holders = [h.arm for h in msg.hands if h.holds_object]
    obj = None
    if msg.object_mode == Request.OBJECT_GIVEN or holders:
        if not object_given(msg.object):
            why = (
                f"hands of {holders} hold the object" if holders else "object_mode is OBJECT_GIVEN"
            )
            raise PlanningError(f"{why}, but the request gives no object (object is empty)")
        obj = resolve_object(msg.object)
    state = world_from_msgs(msg.start, planner, measured)
    if msg.holding_object or msg.object_mode == Request.OBJECT_NONE:
        state.object_mesh, state.X_WO = None, None
    elif msg.object_mode == Request.OBJECT_GIVEN:
        X = pose_to_matrix(msg.object.pose.pose, "object.pose")
        state.X_WO = scene.resolve_pose(
            msg.object.pose.header.frame_id,
            X,
            WORLD_FRAME,
            default=f"{HANDER}_base",
            what="object.pose.header.frame_id",
        )
        state.object_mesh, state.object_name = obj.mesh, obj.name
    hands: dict[str, HandState] = {}
    for i, h in enumerate(msg.hands):
        _arm(planner, h.arm, f"hands[{i}].arm", set(hands))
        hands[h.arm] = hand_from_msg(h, _finger_count(planner, h.arm), obj, f"hands[{i}]")
    dof = entry.kinematics.nq
    seeds = np.asarray(msg.seed_positions, dtype=float)
    if seeds.size % dof:
        raise PlanningError(
            f"seed_positions has {seeds.size} values, not a multiple of arm {arm!r}'s {dof} joints"
        )
    bad = [kind for kind in msg.ignore if kind not in IGNORABLE]
    if bad:
        raise PlanningError(f"ignore: {bad} are no obstacle kinds; kinds: {list(IGNORABLE)}")
    blind: set[str] = set()
    for i, other in enumerate(msg.blind_to):
        _arm(planner, other, f"blind_to[{i}]", blind)
        if other == arm:
            raise PlanningError(f"blind_to[{i}] names the planning arm {arm!r}")
    return MotionRequest(
        arm,
        goal,
        target,
        state,
        hands=hands,
        approach_distance=float(msg.approach_distance) if goal == "pose" else 0.0,
        seeds=tuple(seeds.reshape(-1, dof)),
        segment=msg.segment or DEFAULT_SEGMENT,
        ignore=tuple(msg.ignore),
        blind_to=tuple(msg.blind_to),
        velocity_scale=_scale(msg.velocity_scale),
        acceleration_scale=_scale(msg.acceleration_scale),
        joint_step_scale=_scale(msg.joint_step_scale),
    )


# --------------------------------------------------------------------------- results


def result_to_response(
    result: MotionResult, response: PlanArmTrajectory.Response
) -> PlanArmTrajectory.Response:
    """Fill success, rejection_code, message ("CODE: text" on failure) and trajectory."""
    response.success = bool(result.success)
    response.rejection_code = int(result.code)
    if not result.success:
        response.message = f"{result.code.name}: {result.message}"
        return response
    response.message = result.message
    response.trajectory = trajectory_to_msg(result.trajectory)
    return response


def result_from_response(response: PlanArmTrajectory.Response) -> MotionResult:
    """The MotionResult of a response: the text without the "CODE: " prefix, q_goal the
    trajectory's last configuration, stage_seconds {"request": the node's wall time [s]}
    (the OMPL time alone is not in the message). A malformed answer is a failed result."""
    stages = {"request": float(response.planning_seconds)}
    try:
        code = rejection_code_from_msg(response.rejection_code)
        message = response.message
        if message.startswith(f"{code.name}: "):
            message = message[len(code.name) + 2 :]
        if not response.success:
            if code is RejectionCode.NONE:  # a refusal before planning (internal error)
                code = RejectionCode.INVALID_GOAL
            return MotionResult(False, code, message, stage_seconds=stages)
        trajectory = trajectory_from_msg(response.trajectory)
    except HandoffError as exc:
        return MotionResult(
            False, RejectionCode.INVALID_GOAL, f"malformed answer: {exc}", stage_seconds=stages
        )
    q_goal = trajectory.positions[-1].copy()
    return MotionResult(True, RejectionCode.NONE, message, trajectory, q_goal, stages)


# --------------------------------------------------------------------------- checks


def _arm(planner: MotionPlanner, name: str, what: str, seen: set[str]):
    if name not in planner.arms:
        raise PlanningError(f"{what}: unknown arm {name!r}; arms: {sorted(planner.arms)}")
    if name in seen:
        raise PlanningError(f"{what}: arm {name!r} is named twice")
    seen.add(name)
    return planner.arms[name]


def _finger_count(planner: MotionPlanner, arm: str) -> int:
    gripper = planner.arms[arm].gripper
    if gripper is None:
        raise PlanningError(f"arm {arm!r} has no gripper model to shape")
    return len(gripper.joint_names)


def _vector(values: Sequence[float], n: int, what: str, unit: str) -> np.ndarray:
    q = np.asarray(values, dtype=float).reshape(-1)
    if q.size != n:
        raise PlanningError(f"{what} has {q.size} values; the {unit}s are {n}")
    return q


def _scale(value: float) -> float:
    """A request's scale factor: 0 means 1 (NaN and out of range: `MotionRequest.validate`)."""
    return 1.0 if value == 0.0 else float(value)
