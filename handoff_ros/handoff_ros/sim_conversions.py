"""Conversions between the simulator driver's messages (ExecuteTrajectory, GripperCommand
SHAPE / RELEASE, SimMonitor, ArmSnapshot, PhaseStats, ContactEvent, the object's
PoseStamped) and handoff_core types (`handoff_core.sim.tasks` outcomes,
`handoff_core.sim.driver` snapshots, `handoff_core.execution.monitor.PhaseStats`).

Both sides use them: jaco_sim_driver fills responses from the core outcomes, the
executive's `handoff_executive.driver_port.DriverWorldPort` turns the responses back into
the same core types, so the executive cannot tell the ROS world from the in-process one.
Functions that read a request validate it and raise HandoffError with the reason.
Units: rad, m, s, N, kg; poses in the world frame W.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory

from handoff_core.errors import HandoffError, TrajectoryError
from handoff_core.execution.monitor import PhaseStats
from handoff_core.motion.trajectory import Trajectory
from handoff_core.scene import WORLD_FRAME
from handoff_core.sim.driver import ArmState, ContactChange, WorldSnapshot
from handoff_core.sim.tasks import FingerOutcome, MoveOutcome
from handoff_core.transforms import matrix_to_quat
from handoff_msgs.msg import ArmSnapshot, ContactEvent
from handoff_msgs.msg import PhaseStats as PhaseStatsMsg
from handoff_msgs.srv import ExecuteTrajectory, GripperCommand, SimMonitor
from handoff_ros.conversions import matrix_to_pose, pose_to_matrix, trajectory_from_msg
from handoff_ros.serialized import SerializedStream

LIMIT_TOLERANCE = 0.02
"""Slack [rad] on the finger joint limits of a SHAPE / RELEASE target: a squeezed object
pushes the simulated finger joints up to 0.01 rad past their limits
(`handoff_core.sim.world`), and a target taken from measured joints must pass; targets
within the slack are clipped to the limits."""
DEFAULT_FREE_TIME = 0.05
"""RELEASE contact-free time [s] when the request gives none (<= 0)."""
MAX_FREE_TIME = 10.0
"""Longest RELEASE contact-free time [s] a request may ask for."""
MAX_TRAJECTORY_DURATION = 600.0
"""Longest trajectory [s] the driver executes (as the monitor's longest wait): a longer
one is refused, so a request cannot hold an arm and a service for hours."""


# --------------------------------------------------------------------------- trajectories


def driver_trajectory(msg: JointTrajectory) -> Trajectory:
    """The core Trajectory of a JointTrajectory the driver is asked to execute (on
    /<arm>/execute_trajectory or /<arm>/joint_trajectory); TrajectoryError for a malformed
    one (`conversions.trajectory_from_msg`) or one longer than MAX_TRAJECTORY_DURATION."""
    trajectory = trajectory_from_msg(msg)
    if trajectory.duration > MAX_TRAJECTORY_DURATION:
        raise TrajectoryError(
            f"trajectory lasts {trajectory.duration:.6g} s; the driver executes at most "
            f"{MAX_TRAJECTORY_DURATION:g} s"
        )
    return trajectory


def move_outcome_to_response(
    outcome: MoveOutcome, response: ExecuteTrajectory.Response, cancelled: str = ""
) -> ExecuteTrajectory.Response:
    """Fill an ExecuteTrajectory response; `cancelled`: the reason of a cancel or preemption
    (the move then answers stopped, success false, with that reason)."""
    response.success = bool(outcome.success) and not cancelled
    response.completed = bool(outcome.completed)
    response.stopped = bool(outcome.stopped) or bool(cancelled)
    response.refused = bool(outcome.refused)
    response.message = cancelled or outcome.message
    response.duration = float(outcome.duration)
    response.final_tracking_error = float(outcome.final_error)
    response.stopped_at = float(outcome.stopped_at)
    return response


def move_outcome_from_response(response: ExecuteTrajectory.Response) -> MoveOutcome:
    """The core MoveOutcome of an ExecuteTrajectory response."""
    return MoveOutcome(
        bool(response.completed),
        bool(response.stopped),
        bool(response.refused),
        bool(response.success),
        response.message,
        float(response.duration),
        float(response.final_tracking_error),
        float(response.stopped_at),
    )


# --------------------------------------------------------------------------- fingers


def finger_targets(
    values: Sequence[float],
    names: Sequence[str],
    lower: np.ndarray,
    upper: np.ndarray,
    what: str = "joint_positions",
) -> np.ndarray:
    """Finger joint targets (nj,) [rad] of a SHAPE / RELEASE request, in the gripper's joint
    order `names`; HandoffError unless there is one finite value per joint within
    [lower, upper] within LIMIT_TOLERANCE (and clipped to them)."""
    q = np.array(list(values), dtype=float)
    if q.shape != (len(names),):
        raise HandoffError(
            f"{what}: {q.size} values for the {len(names)} finger joints {list(names)}"
        )
    if not np.all(np.isfinite(q)):
        raise HandoffError(f"{what}: NaN or infinite values {q.tolist()}")
    bad = [
        f"{n} = {v:.4g} not in [{lo:.4g}, {hi:.4g}]"
        for n, v, lo, hi in zip(names, q, lower, upper, strict=True)
        if not lo - LIMIT_TOLERANCE <= v <= hi + LIMIT_TOLERANCE
    ]
    if bad:
        raise HandoffError(f"{what}: outside the finger limits [rad]: {'; '.join(bad)}")
    return np.clip(q, lower, upper)


def free_time(value: float) -> float:
    """The RELEASE contact-free time [s] of a request (<= 0: DEFAULT_FREE_TIME)."""
    if not math.isfinite(value):
        raise HandoffError(f"free_time must be finite, got {value!r}")
    if value > MAX_FREE_TIME:
        raise HandoffError(f"free_time must be <= {MAX_FREE_TIME:g} s, got {value:g}")
    return DEFAULT_FREE_TIME if value <= 0 else float(value)


def finger_outcome_to_response(
    outcome: FingerOutcome,
    response: GripperCommand.Response,
    joint_names: Sequence[str],
    success: bool,
    message: str,
) -> GripperCommand.Response:
    """Fill a GripperCommand response from a finger task's outcome."""
    response.success = bool(success)
    response.message = message
    response.joint_names = list(joint_names)
    response.joint_positions = [float(v) for v in outcome.positions]
    response.contact_links = list(outcome.contacts)
    response.contact_count = len(outcome.contacts)
    response.opening = float(outcome.opening)
    response.timed_out = bool(outcome.timed_out)
    return response


def finger_outcome_from_response(response: GripperCommand.Response) -> FingerOutcome:
    """The core FingerOutcome of a GripperCommand response."""
    return FingerOutcome(
        np.array(response.joint_positions, dtype=float),
        list(response.contact_links),
        float(response.opening),
        bool(response.timed_out),
    )


# --------------------------------------------------------------------------- the monitor


def phase_stats_to_msg(stats: PhaseStats | None, phase: str, airborne: bool) -> PhaseStatsMsg:
    """handoff_msgs/PhaseStats of the monitor's current record (None: an empty record)."""
    s = stats or PhaseStats()
    return PhaseStatsMsg(
        phase=phase,
        holder=s.holder,
        airborne=bool(airborne),
        steps=int(s.steps),
        robot_contact_steps=int(s.robot_contact_steps),
        robot_contact_points=int(s.robot_contact_points),
        robot_contact_links=list(s.robot_contact_links),
        first_robot_contact_time=float(s.first_robot_contact_time),
        support_contact_steps=int(s.support_contact_steps),
        support_contacts=list(s.support_contacts),
        first_support_contact_time=float(s.first_support_contact_time),
        min_robot_distance=float(s.min_robot_distance),
        max_object_displacement=float(s.max_object_displacement),
        max_object_rotation=float(s.max_object_rotation),
    )


def phase_stats_from_msg(msg: PhaseStatsMsg) -> PhaseStats:
    """The core PhaseStats of a message (phase and airborne are the snapshot's)."""
    return PhaseStats(
        steps=int(msg.steps),
        robot_contact_steps=int(msg.robot_contact_steps),
        robot_contact_points=int(msg.robot_contact_points),
        robot_contact_links=list(msg.robot_contact_links),
        first_robot_contact_time=float(msg.first_robot_contact_time),
        support_contact_steps=int(msg.support_contact_steps),
        support_contacts=list(msg.support_contacts),
        first_support_contact_time=float(msg.first_support_contact_time),
        min_robot_distance=float(msg.min_robot_distance),
        max_object_displacement=float(msg.max_object_displacement),
        max_object_rotation=float(msg.max_object_rotation),
        holder=msg.holder,
    )


def arm_state_to_msg(arm: str, state: ArmState) -> ArmSnapshot:
    """handoff_msgs/ArmSnapshot of one simulated arm (palm pose in the world frame)."""
    return ArmSnapshot(
        arm=arm,
        positions=[float(v) for v in state.positions],
        finger_positions=[float(v) for v in state.finger_positions],
        palm_pose=matrix_to_pose(state.X_WG),
        object_contacts=list(state.object_contacts),
        finger_force=float(state.finger_force),
    )


def arm_state_from_msg(msg: ArmSnapshot) -> ArmState:
    """The core ArmState of an ArmSnapshot."""
    return ArmState(
        np.array(msg.positions, dtype=float),
        np.array(msg.finger_positions, dtype=float),
        pose_to_matrix(msg.palm_pose, f"{msg.arm}.palm_pose"),
        list(msg.object_contacts),
        float(msg.finger_force),
    )


def monitor_request(request: SimMonitor.Request) -> dict:
    """The keyword arguments of `SimDriver.monitor_command` for a SimMonitor request
    (the driver validates the holder, the wait and whether it has a monitor)."""
    return {
        "begin_phase": request.begin_phase,
        "holder": request.holder or None,
        "set_holder": bool(request.set_holder),
        "airborne": bool(request.airborne) if request.set_airborne else None,
        "wait": float(request.wait),
    }


def snapshot_to_response(
    snapshot: WorldSnapshot, response: SimMonitor.Response
) -> SimMonitor.Response:
    """Fill a SimMonitor response with the world's state (success true)."""
    response.success = True
    response.message = f"sim time {snapshot.sim_time:.3f} s, phase {snapshot.phase!r}"
    response.sim_time = float(snapshot.sim_time)
    response.has_object = snapshot.X_WO is not None
    if snapshot.X_WO is not None:
        response.object_pose = matrix_to_pose(snapshot.X_WO)
    response.object_on_table = bool(snapshot.object_on_table)
    response.object_mass = float(snapshot.object_mass)
    response.arms = [arm_state_to_msg(name, arm) for name, arm in snapshot.arms.items()]
    response.stats = phase_stats_to_msg(snapshot.stats, snapshot.phase, snapshot.airborne)
    return response


def resources_to_response(
    response: SimMonitor.Response,
    bodies: int,
    constraints: int,
    threads: int,
    pool_threads: int,
    resident_memory: float,
) -> SimMonitor.Response:
    """Fill a SimMonitor response's resource counts of the driver process: PyBullet bodies
    and constraints, Python threads (and of them the executor's workers), resident memory
    [MB]."""
    response.bodies = int(bodies)
    response.constraints = int(constraints)
    response.threads = int(threads)
    response.pool_threads = int(pool_threads)
    response.resident_memory = float(resident_memory)
    return response


def snapshot_from_response(response: SimMonitor.Response) -> WorldSnapshot:
    """The core WorldSnapshot of a successful SimMonitor response."""
    X_WO = pose_to_matrix(response.object_pose, "object_pose") if response.has_object else None
    return WorldSnapshot(
        float(response.sim_time),
        X_WO,
        bool(response.object_on_table),
        float(response.object_mass),
        {a.arm: arm_state_from_msg(a) for a in response.arms},
        response.stats.phase,
        bool(response.stats.airborne),
        phase_stats_from_msg(response.stats),
    )


# --------------------------------------------------------------------------- topics


def object_pose_msg(X_WO: np.ndarray, stamp: Time) -> PoseStamped:
    """geometry_msgs/PoseStamped of the object's pose X_WO in the world frame."""
    return _pose_stamped(stamp, pose_block(X_WO))


def object_pose_stream() -> SerializedStream:
    """`object_pose_msg`, kept serialized: `fill(stamp_ns, (pose_block(X_WO),))` gives its
    bytes (a stream's period, without a conversion)."""

    def make(sec: int, nanosec: int, blocks: Sequence[np.ndarray]) -> PoseStamped:
        return _pose_stamped(Time(sec=sec, nanosec=nanosec), blocks[0])

    return SerializedStream(make, [7])


def pose_block(X_WO: np.ndarray) -> np.ndarray:
    """(7,) p_WO [m] then the quaternion (x, y, z, w) of R_WO: a Pose's float64 fields."""
    return np.concatenate((X_WO[:3, 3], matrix_to_quat(X_WO[:3, :3])))


def _pose_stamped(stamp: Time, p_and_q: np.ndarray) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = WORLD_FRAME
    position, orientation = msg.pose.position, msg.pose.orientation
    position.x, position.y, position.z = p_and_q[:3].tolist()
    orientation.x, orientation.y, orientation.z, orientation.w = p_and_q[3:].tolist()
    return msg


def contact_event_msg(change: ContactChange, stamp: Time) -> ContactEvent:
    """handoff_msgs/ContactEvent of a robot-robot contact that began or ended."""
    msg = ContactEvent()
    msg.header.stamp = stamp
    msg.header.frame_id = WORLD_FRAME
    msg.sim_time = float(change.sim_time)
    msg.begin = bool(change.begin)
    msg.phase = change.phase
    msg.pairs = list(change.pairs)
    return msg
