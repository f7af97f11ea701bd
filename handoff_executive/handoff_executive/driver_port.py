"""DriverWorldPort: the executive's world (`handoff_core.execution.ports.WorldPort`) over the
simulator driver's services, the ROS twin of the in-process `SimWorldPort`.

Each port call is one service call of jaco_sim_driver (names from handoff_ros.graph,
relative to the node's namespace):

- `move` -> /<arm>/execute_trajectory (ExecuteTrajectory, guard_support as asked);
- `fingers` -> /<arm>/gripper_command CLOSE (q None: until the fingers stall, with the
  gripper's rated force) or SHAPE (to q), `release` -> RELEASE (towards q_open until no
  gripper link has touched the object for free_time);
- `wait`, `begin_phase`, `hold`, `set_airborne` -> /handoff/sim_monitor with that field
  set; `stats`, `time`, `object_mass`, `finger_force` and every read (object pose, arm
  and finger joints, palm pose, object contacts, object on the table) -> the world's
  state in a SimMonitor answer. One answer is cached between two commands (every read
  until the next command costs no round trip); a trajectory or finger command clears it,
  and the monitor commands' own answers replace it;
- `reset(object)` -> /reset_scene; `cancel()` publishes an empty JointTrajectory to
  every arm (the driver stops the arm's trajectory and finger command where they are).

The clients live on the given node in one ReentrantCallbackGroup; the port is called from
a worker thread while the node spins on a MultiThreadedExecutor (never from a callback of
a single-threaded executor: the answers would never arrive). Every call is `call_async`
plus a wait on a threading.Event with a timeout (`handoff_ros.calls.call_service`), and
ends with a HandoffError naming the service when the service is not up, does not answer
in time, or refuses the request, and also the driver ("the simulator driver
(jaco_sim_driver): ...") when it is unreachable: not up, gone from the graph before
answering (killed: `handoff_ros.calls.LOST_AFTER` after DDS notices), or silent;
setting `stop` abandons a wait within 50 ms (CallCancelledError).
Timeouts [s]: `timeout`, plus `slowdown` wall seconds per simulated second the command
takes (a trajectory's duration, a wait), so a loaded simulator that runs slower than real
time is waited for.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from handoff_core.errors import HandoffError
from handoff_core.execution.monitor import PhaseStats
from handoff_core.motion.trajectory import Trajectory
from handoff_core.sim.driver import WorldSnapshot
from handoff_core.sim.tasks import FingerOutcome, MoveOutcome
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import ExecuteTrajectory, GripperCommand, ResetScene, SimMonitor
from handoff_ros import graph, sim_conversions
from handoff_ros.calls import CallCancelledError, call_service
from handoff_ros.conversions import trajectory_to_msg

DEFAULT_TIMEOUT = 60.0
"""Longest wait [s] for a service answer beyond the command's simulated duration."""
SLOWDOWN = 3.0
"""Wall seconds waited per simulated second of a command (on top of the timeout)."""


class DriverWorldPort:
    """WorldPort on jaco_sim_driver's services (module docstring)."""

    def __init__(
        self,
        node: Node,
        arms: tuple[str, ...] = ("hander", "receiver"),
        timeout: float = DEFAULT_TIMEOUT,
        slowdown: float = SLOWDOWN,
        stop: threading.Event | None = None,
    ) -> None:
        if not (math.isfinite(timeout) and timeout > 0 and math.isfinite(slowdown)):
            raise HandoffError(f"timeout must be a finite number > 0 s, got {timeout}")
        if not slowdown >= 0:
            raise HandoffError(f"slowdown must be >= 0, got {slowdown}")
        self.node = node
        self.arms = tuple(arms)
        self.timeout = float(timeout)
        self.slowdown = float(slowdown)
        self.stop = stop
        group = ReentrantCallbackGroup()
        self._execute = {
            arm: node.create_client(
                ExecuteTrajectory, graph.execute_trajectory(arm), callback_group=group
            )
            for arm in self.arms
        }
        self._gripper = {
            arm: node.create_client(
                GripperCommand, graph.gripper_command(arm), callback_group=group
            )
            for arm in self.arms
        }
        self._monitor = node.create_client(SimMonitor, graph.SIM_MONITOR, callback_group=group)
        self._reset = node.create_client(ResetScene, graph.RESET_SCENE, callback_group=group)
        self._cancel = {
            arm: node.create_publisher(
                JointTrajectory, graph.joint_trajectory(arm), graph.COMMAND_QOS
            )
            for arm in self.arms
        }
        self._lock = threading.Lock()
        self._cached: WorldSnapshot | None = None

    # ------------------------------------------------------------------ service calls
    def _arm(self, table: dict, arm: str):
        if arm not in table:
            raise HandoffError(f"no arm {arm!r} in this port; arms: {list(self.arms)}")
        return table[arm]

    def _call(self, client, request, seconds: float = 0.0):
        """The response of one service call (`handoff_ros.calls.call_service`): HandoffError
        naming the driver and the service when it is not up, its server leaves the graph
        before answering (the driver died), or it does not answer within timeout +
        slowdown * seconds; CallCancelledError when `stop` is set meanwhile."""
        timeout = self.timeout + self.slowdown * max(0.0, seconds)
        try:
            response = call_service(client, request, timeout, self._name(client), self.stop)
        except CallCancelledError:
            raise
        except HandoffError as exc:
            raise HandoffError(f"the simulator driver ({graph.SIM}): {exc}") from None
        if response is None:
            raise HandoffError(f"{self._name(client)}: the call was cancelled")
        return response

    def _name(self, client) -> str:
        """The absolute name of a client's service (for messages)."""
        return self.node.resolve_service_name(client.srv_name)

    def _invalidate(self) -> None:
        with self._lock:
            self._cached = None

    def _monitor_call(self, request: SimMonitor.Request) -> WorldSnapshot:
        response = self._call(self._monitor, request, request.wait)
        if not response.success:
            raise HandoffError(f"{self._name(self._monitor)}: {response.message}")
        snapshot = sim_conversions.snapshot_from_response(response)
        with self._lock:
            self._cached = snapshot
        return snapshot

    def refresh(self) -> None:
        """Drop the cached answer: the next read asks the simulator again."""
        self._invalidate()

    def snapshot(self) -> WorldSnapshot:
        """The world's state: the cached SimMonitor answer, or a fresh one."""
        with self._lock:
            cached = self._cached
        return cached if cached is not None else self._monitor_call(SimMonitor.Request())

    def _arm_state(self, arm: str):
        arms = self.snapshot().arms
        if arm not in arms:
            raise HandoffError(f"the simulator has no arm {arm!r}; arms: {sorted(arms)}")
        return arms[arm]

    # ------------------------------------------------------------------ reads
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.snapshot().sim_time

    @property
    def object_mass(self) -> float:
        """The object's mass [kg]."""
        return self.snapshot().object_mass

    def finger_force(self, arm: str) -> float:
        """The per-finger force limit of arm's gripper [N]."""
        return self._arm_state(arm).finger_force

    def object_pose(self) -> np.ndarray:
        """X_WO (4, 4)."""
        X_WO = self.snapshot().X_WO
        if X_WO is None:
            raise HandoffError("the simulator has no object")
        return X_WO.copy()

    def arm_positions(self, arm: str) -> np.ndarray:
        """The arm joints (n,) [rad]."""
        return self._arm_state(arm).positions.copy()

    def finger_positions(self, arm: str) -> np.ndarray:
        """The finger joints (nj,) [rad]."""
        return self._arm_state(arm).finger_positions.copy()

    def palm_pose(self, arm: str) -> np.ndarray:
        """X_WG (4, 4) of the arm's palm."""
        return self._arm_state(arm).X_WG.copy()

    def object_contacts(self, arm: str) -> list[str]:
        """Gripper links of `arm` touching the object."""
        return list(self._arm_state(arm).object_contacts)

    def object_on_table(self) -> bool:
        """The object touches the table."""
        return self.snapshot().object_on_table

    def stats(self) -> PhaseStats:
        """The statistics of the current phase so far."""
        stats = self.snapshot().stats
        if stats is None:
            raise HandoffError("the simulator runs no step monitor (it needs two arms)")
        return stats

    # ------------------------------------------------------------------ commands
    def move(self, arm: str, trajectory: Trajectory, guard_support: bool = False) -> MoveOutcome:
        """Run a trajectory; with guard_support it stops when the object touches a support."""
        client = self._arm(self._execute, arm)
        request = ExecuteTrajectory.Request(
            trajectory=trajectory_to_msg(trajectory), guard_support=bool(guard_support)
        )
        self._invalidate()
        try:
            response = self._call(client, request, trajectory.duration)
        finally:
            self._invalidate()
        if not (response.success or response.completed or response.stopped or response.refused):
            raise HandoffError(f"{self._name(client)}: {response.message}")
        return sim_conversions.move_outcome_from_response(response)

    def _fingers(self, arm: str, request: GripperCommand.Request) -> FingerOutcome:
        client = self._arm(self._gripper, arm)
        request.arm = arm
        self._invalidate()
        try:
            response = self._call(client, request)
        finally:
            self._invalidate()
        if not response.success and not response.timed_out:
            raise HandoffError(f"{self._name(client)}: {response.message}")
        return sim_conversions.finger_outcome_from_response(response)

    def fingers(self, arm: str, q: np.ndarray | None = None) -> FingerOutcome:
        """Shape the fingers to q [rad] (None: close until they stall)."""
        if q is None:
            return self._fingers(arm, GripperCommand.Request(command=GripperCommand.Request.CLOSE))
        request = GripperCommand.Request(
            command=GripperCommand.Request.SHAPE,
            joint_positions=[float(v) for v in np.asarray(q, dtype=float)],
        )
        return self._fingers(arm, request)

    def release(self, arm: str, q_open: np.ndarray, free_time: float) -> FingerOutcome:
        """Open towards q_open until the fingers let go (`sim.tasks.ReleaseTask`)."""
        request = GripperCommand.Request(
            command=GripperCommand.Request.RELEASE,
            joint_positions=[float(v) for v in np.asarray(q_open, dtype=float)],
            free_time=float(free_time),
        )
        return self._fingers(arm, request)

    def wait(self, seconds: float) -> None:
        """Let `seconds` [s] of simulated time pass."""
        self._monitor_call(SimMonitor.Request(wait=float(seconds)))

    def begin_phase(self, name: str) -> None:
        """Start a fresh `PhaseStats` record (the hold carries over)."""
        if not name:
            raise HandoffError("a phase needs a name")
        self._monitor_call(SimMonitor.Request(begin_phase=name))

    def hold(self, arm: str | None) -> None:
        """`arm` holds the object from now on (None: nobody)."""
        self._monitor_call(SimMonitor.Request(set_holder=True, holder=arm or ""))

    def set_airborne(self, airborne: bool) -> None:
        """Whether touching the table or floor counts as a support contact."""
        self._monitor_call(SimMonitor.Request(set_airborne=True, airborne=bool(airborne)))

    def reset(self, obj: ObjectDescription) -> str:
        """/reset_scene with `obj` (arms home, the object where it says, a fresh "setup"
        phase); the driver's message."""
        self._invalidate()
        try:
            response = self._call(self._reset, ResetScene.Request(object=obj))
        finally:
            self._invalidate()
        if not response.success:
            raise HandoffError(f"{self._name(self._reset)}: {response.message}")
        return response.message

    def cancel(self) -> None:
        """Stop every arm's trajectory and finger command where they are (an empty
        JointTrajectory to each arm); the blocked calls answer stopped."""
        for publisher in self._cancel.values():
            publisher.publish(JointTrajectory())
        self._invalidate()

    def close(self) -> None:
        """Nothing to release (the clients belong to the node)."""
