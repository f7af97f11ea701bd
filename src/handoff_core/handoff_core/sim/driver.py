"""SimDriver: a `SimWorld` stepped in real time on its own thread, with a thread-safe API.

This is everything the jaco_sim_driver node does, without ROS. The simulation thread owns
the PyBullet client (PyBullet is not thread-safe): callers hand it commands (tasks,
trajectories, gripper commands, reset) that it runs between two physics steps, and read
joint states and the object's pose from snapshots it refreshes every `snapshot_period`
[s].

Tasks (`handoff_core.sim.tasks`): `run_task(task, timeout)` starts a `SimTask` between
two steps and polls it after every step until it returns its outcome, the same actions
the executive's in-process port runs (`handoff_core.execution.ports.SimWorldPort`), so
a handoff driven through this driver (over ROS: `handoff_executive.driver_port`) does
what it does in-process. One task per arm and kind runs at a time: a new trajectory
(task or `submit_trajectory`) preempts the arm's running one, a new finger command its
running finger command; `cancel_tasks(arm)` stops both where they are. A preempted,
cancelled or reset task ends with `TaskCancelledError` (carrying the task's outcome).

Step monitor: with two arms (`monitor`, default on with two) a
`handoff_core.execution.monitor.StepMonitor` with a floor plane runs after every step
(robot-robot contacts and distance, support contacts while airborne, slip in the
holding hand); `monitor_command` marks phases and the holder and reads it, with the whole
world's state (`WorldSnapshot`). A reset begins a fresh "setup" phase (holder none,
airborne false). Robot-robot contact transitions (began / ended, with the link pairs and
the phase) go to `on_contact`. The floor (z = 0 of W) is there with one arm too, so an
object that falls off the table comes to rest.

Timing: one physics step of `time_step` [s] per `time_step` of wall time (480 Hz by
default), paced with a monotonic clock. When the machine cannot keep up, the simulation
runs slower than real time rather than taking larger steps; it never catches up in bursts
of more than `max_lag` [s]. `real_time=False` steps as fast as possible (tests, tools).

Idle: physics is stepped only while something can change: a trajectory runs, a task is
pending, a command ran less than `settle` [s] ago, or a body still moves (a joint faster
than `REST_JOINT_SPEED` or the object faster than `REST_OBJECT_SPEED`, over `settle`).
Reads (`read`, `monitor_command` without a wait) change nothing and do not wake it. At
rest the thread sleeps until a command arrives (looking every `IDLE_WAIT`) and the world
stays exactly as it was: the object where it lies, the last snapshot still valid (the
node goes on publishing it at its rate). A resting simulator takes under 1 % of a core
(0.4 % measured) instead of half a core. `lockstep`: physics is stepped only while a task
or a trajectory runs (no settling in between, not even at the start): the world stands
still between commands exactly as in the in-process port, so a run through the driver
steps the same physics as `SimWorldPort` (reproducible runs, the ROS twin of
`handoff execute`).

Results: every finished, stopped or refused trajectory and every finger command ends
with one `DriverEvent` passed to `on_event` (called on the simulation thread; keep it
short, like `on_contact`).
"""

from __future__ import annotations

import contextlib
import copy
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field

import numpy as np

from handoff_core.errors import HandoffError, TrajectoryError
from handoff_core.execution.monitor import PhaseStats, StepMonitor, support_contacts
from handoff_core.execution.ports import create_floor
from handoff_core.motion.trajectory import Trajectory
from handoff_core.objects import GraspObject
from handoff_core.scene import Scene
from handoff_core.sim.gripper import GripperReport
from handoff_core.sim.robot import JointStateSnapshot
from handoff_core.sim.tasks import (
    FingerOutcome,
    FingerTask,
    MoveOutcome,
    ReleaseTask,
    SimTask,
    TrajectoryTask,
    WaitTask,
)
from handoff_core.sim.world import SimParams, SimWorld

REST_JOINT_SPEED = 1e-3
"""Joint speed [rad/s] under which an arm or finger joint is at rest."""
REST_OBJECT_SPEED = 1e-3
"""Object speed [m/s, and rad/s for its rotation] under which it is at rest."""
YIELD_EVERY = 8
"""Flat out (real_time False), the loop sleeps YIELD_SLEEP [s] every YIELD_EVERY steps."""
YIELD_SLEEP = 0.0005
IDLE_WAIT = 0.05
"""Longest sleep [s] of the idle loop between two looks (a command or `stop` wakes it)."""
MAX_WAIT = 600.0
"""Longest simulated wait [s] one `monitor_command` may ask for."""
MAX_TASK_TIMEOUT = 1e6
"""Longest wall-clock wait [s] `run_task` accepts (longer ones are cut to it)."""
SETUP_PHASE = "setup"
"""The monitor's phase after a start or a reset."""


@dataclass(frozen=True)
class DriverEvent:
    """The end of an action on one arm (trajectory, gripper_open, gripper_close,
    gripper_shape, gripper_release)."""

    arm: str
    action: str
    success: bool
    message: str
    final_tracking_error: float = 0.0
    contact_links: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class ContactChange:
    """Robot-robot contact began (`begin`) or ended at sim time `sim_time` [s], in the
    monitor's `phase`; `pairs`: "<arm>/<link> vs <arm>/<link>" (at the end: the last seen)."""

    begin: bool
    sim_time: float
    phase: str
    pairs: list[str]


@dataclass(frozen=True)
class ArmState:
    """One simulated arm now: arm joints (n,) and finger joints (nj,) [rad], palm pose X_WG
    (4, 4), gripper links touching the object, per-finger force limit [N]."""

    positions: np.ndarray
    finger_positions: np.ndarray
    X_WG: np.ndarray
    object_contacts: list[str]
    finger_force: float


@dataclass(frozen=True)
class WorldSnapshot:
    """The simulated world at sim time `sim_time` [s]: the object's pose X_WO (None without
    an object), whether it touches the table, its mass [kg], the arms, and the step
    monitor's current `phase`, `airborne` flag and statistics (None without a monitor;
    its `holder` is the holding arm)."""

    sim_time: float
    X_WO: np.ndarray | None
    object_on_table: bool
    object_mass: float
    arms: dict[str, ArmState]
    phase: str = ""
    airborne: bool = False
    stats: PhaseStats | None = None


class TaskCancelledError(HandoffError):
    """A task was preempted, cancelled or ended by a reset; `outcome` is where it stopped."""

    def __init__(self, reason: str, outcome: object) -> None:
        super().__init__(reason)
        self.reason = reason
        self.outcome = outcome


def task_action(task: SimTask) -> str:
    """The `DriverEvent.action` of a task ("" for a wait)."""
    if isinstance(task, TrajectoryTask):
        return "trajectory"
    if isinstance(task, ReleaseTask):
        return "gripper_release"
    if isinstance(task, FingerTask):
        return "gripper_close" if task.q is None else "gripper_shape"
    return ""


def task_resource(task: SimTask) -> tuple[str, str] | None:
    """What a task occupies: ("arm", name) for a trajectory, ("fingers", name) for a finger
    command, None for a wait (any number run side by side)."""
    if isinstance(task, TrajectoryTask):
        return ("arm", task.arm)
    if isinstance(task, (FingerTask, ReleaseTask)):
        return ("fingers", task.arm)
    return None


def finger_message(action: str, outcome: FingerOutcome, finger_force: float = math.nan) -> str:
    """One line on how a finger command ended (`task_action` names)."""
    n = len(outcome.contacts)
    if action == "gripper_close":
        if outcome.timed_out:
            return "fingers still moving at the closing timeout"
        force = f" (finger force limit {finger_force:.2f} N)" if math.isfinite(finger_force) else ""
        if n:
            return f"fingers stalled with {n} gripper links on the object{force}"
        return "fingers stalled without touching the object"
    if action == "gripper_release":
        left = f"{n} gripper links still on the object" if n else "free of the object"
        return f"released: fingers opened by up to {outcome.opening:.3f} rad, {left}"
    if action == "gripper_open":
        return "fingers open"
    return f"fingers shaped ({n} gripper links on the object)"


@dataclass
class _Pending:
    task: SimTask
    future: Future
    action: str
    resource: tuple[str, str] | None


class SimDriver:
    """Real-time simulation of the scene's arms; `start()` it, `stop()` it when done."""

    def __init__(
        self,
        scene: Scene,
        arms: list[str] | None = None,
        params: SimParams | None = None,
        *,
        obj: GraspObject | None = None,
        real_time: bool = True,
        on_event: Callable[[DriverEvent], None] | None = None,
        on_contact: Callable[[ContactChange], None] | None = None,
        monitor: bool | None = None,
        lockstep: bool = False,
        snapshot_period: float = 0.005,
        max_lag: float = 0.1,
        settle: float = 0.25,
    ) -> None:
        self.scene = scene
        self.arm_names = list(scene.arms) if arms is None else list(arms)
        self.params = params or SimParams()
        self.initial_object = obj
        self.real_time = real_time
        self.on_event = on_event or (lambda _event: None)
        self.on_contact = on_contact or (lambda _change: None)
        self.monitored = len(self.arm_names) == 2 if monitor is None else bool(monitor)
        if self.monitored and len(self.arm_names) != 2:
            raise HandoffError(f"the step monitor needs two arms, got {self.arm_names}")
        self.lockstep = bool(lockstep)
        self.snapshot_period = snapshot_period
        self.max_lag = max_lag
        self.settle = settle
        self._wake = threading.Event()
        self.idle_waits = 0  # times the loop slept at rest instead of stepping
        self._commands: list[tuple[Callable[[SimWorld], object], Future, bool]] = []
        self._lock = threading.Lock()
        self._snapshots: dict[str, JointStateSnapshot] = {}
        self._object_pose: tuple[float, np.ndarray] | None = None
        self._tasks: list[_Pending] = []
        self._q_open: dict[str, np.ndarray] = {}
        self._finger_limits: dict[str, tuple[list[str], np.ndarray, np.ndarray]] = {}
        self._floor: int | None = None
        self._monitor: StepMonitor | None = None
        self._phase = SETUP_PHASE
        self._contact_pairs: list[str] = []
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="sim", daemon=True)
        self.sim_time = 0.0
        self.steps = 0

    # ------------------------------------------------------------------ lifecycle
    def start(self, timeout: float = 30.0) -> None:
        """Build the world on the simulation thread and start stepping."""
        self._thread.start()
        if not self._ready.wait(timeout):
            raise HandoffError(f"simulation did not start within {timeout} s")
        if self._error is not None:
            raise self._error

    def stop(self) -> None:
        """Stop stepping and release the physics client (pending tasks fail)."""
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)

    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._stop.is_set()

    # ------------------------------------------------------------------ reads (any thread)
    def joint_states(self, arm: str) -> JointStateSnapshot | None:
        """The latest joint state of `arm` (arm joints, then fingers), or None before the first."""
        with self._lock:
            return self._snapshots.get(arm)

    def object_pose(self) -> tuple[float, np.ndarray] | None:
        """(sim time [s], X_WO (4, 4)) of the latest snapshot, or None without an object."""
        with self._lock:
            return self._object_pose

    def finger_limits(self, arm: str) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(finger joint names, lower, upper [rad]) of `arm`'s gripper."""
        if arm not in self._finger_limits:
            raise HandoffError(f"no simulated arm {arm!r}; arms: {sorted(self._finger_limits)}")
        return self._finger_limits[arm]

    def q_open(self, arm: str) -> np.ndarray:
        """The open finger posture (nj,) [rad] of `arm`'s gripper."""
        self.finger_limits(arm)
        return self._q_open[arm].copy()

    def finger_force(self, arm: str) -> float:
        """The per-finger force limit [N] of `arm`'s gripper now (the last close's)."""
        return self.read(lambda w: w.unit(arm).gripper.finger_force)

    # ------------------------------------------------------------------ commands (any thread)
    def call(
        self, fn: Callable[[SimWorld], object], timeout: float = 10.0, changes: bool = True
    ) -> object:
        """Run fn(world) on the simulation thread between two steps; its result or exception.

        `changes`: fn may change the world (physics then runs for `settle` at least);
        False for a read, which leaves a resting simulator asleep.
        """
        if not self.running:
            raise HandoffError("the simulation is not running")
        future: Future = Future()
        with self._lock:
            self._commands.append((fn, future, changes))
        self._wake.set()
        try:
            return future.result(timeout)
        except FutureTimeout:
            raise HandoffError(f"the simulation did not answer within {timeout} s") from None

    def read(self, fn: Callable[[SimWorld], object], timeout: float = 10.0) -> object:
        """`call` for a function that changes nothing."""
        return self.call(fn, timeout, changes=False)

    def run_task(self, task: SimTask, timeout: float = 60.0, action: str | None = None) -> object:
        """Start `task` between two steps, poll it after every step; its outcome.

        Raises TaskCancelledError when it is preempted, cancelled or ended by a reset, and
        HandoffError when it has not ended within `timeout` [s] of wall time (it is then
        cancelled). `action`: the name of its `DriverEvent` (default `task_action`).
        """
        label = task_action(task) if action is None else action
        if not timeout > 0:  # NaN too
            raise HandoffError(f"task timeout must be > 0 s, got {timeout!r}")
        timeout = min(float(timeout), MAX_TASK_TIMEOUT)

        def begin(world: SimWorld) -> Future:
            resource = task_resource(task)
            if resource is not None:
                world.unit(resource[1])  # SceneError for an arm that is not simulated
            self._preempt(world, task)
            pending = _Pending(task, Future(), label, resource)
            task.start(world)
            self._tasks.append(pending)
            return pending.future

        done: Future = self.call(begin)
        try:
            return done.result(timeout)
        except FutureTimeout:
            with contextlib.suppress(HandoffError):
                self.call(lambda w: self._cancel_where(w, lambda p: p.future is done, "timed out"))
            what = label or type(task).__name__
            raise HandoffError(f"{what} did not end within {timeout} s; cancelled") from None

    def execute(
        self, arm: str, trajectory: Trajectory, guard_support: bool = False, timeout: float = 60.0
    ) -> MoveOutcome:
        """Run `trajectory` on `arm` to its end (`TrajectoryTask`); with `guard_support` it
        stops where it is as soon as the object touches the table or the floor."""
        guard = self.support_contacts if guard_support else None
        return self.run_task(TrajectoryTask(arm, trajectory, guard), timeout)

    def cancel_tasks(self, arm: str, reason: str = "cancelled") -> int:
        """Stop `arm`'s running trajectory and finger command where they are (the arm holds
        its position, the fingers their posture); how many were stopped."""

        def cancel(world: SimWorld) -> int:
            world.unit(arm)
            n = self._cancel_where(
                world, lambda p: p.resource in (("arm", arm), ("fingers", arm)), reason
            )
            old = world.unit(arm).executor.cancel()
            if old is not None:
                self._emit(world, arm, "trajectory", False, reason, old.final_error)
                n += 1
            return n

        return self.call(cancel)

    def submit_trajectory(self, arm: str, trajectory: Trajectory) -> None:
        """Validate against the arm's limits and current state, then execute it (no wait).

        Raises TrajectoryError (nothing is executed, a running trajectory goes on) when it
        is refused; the refusal is also reported as a failed `trajectory` event.
        """

        def start(world: SimWorld) -> None:
            unit = world.unit(arm)
            try:
                plan = unit.executor.prepare(trajectory)
            except TrajectoryError as exc:
                self._emit(world, arm, "trajectory", False, f"refused: {exc}")
                raise
            self._preempt_arm(world, arm)
            unit.executor.start(plan)

        self.call(start)

    def gripper_command(
        self, arm: str, close: bool, finger_force: float | None = None, timeout: float = 10.0
    ) -> GripperReport:
        """Open, or close until the fingers stall; blocks until done (or `timeout` [s])."""
        action = "gripper_close" if close else "gripper_open"
        task = FingerTask(arm, None if close else self.q_open(arm), finger_force)
        try:
            outcome = self.run_task(task, timeout, action)
            success = not outcome.timed_out
            message = finger_message(action, outcome, self.finger_force(arm) if close else math.nan)
        except TaskCancelledError as exc:
            outcome, success, message = exc.outcome, False, exc.reason
        names = self.finger_limits(arm)[0]
        return GripperReport(success, message, list(names), outcome.positions, outcome.contacts)

    def monitor_command(
        self,
        begin_phase: str = "",
        holder: str | None = None,
        set_holder: bool = False,
        airborne: bool | None = None,
        wait: float = 0.0,
        timeout: float = 60.0,
    ) -> WorldSnapshot:
        """In order: begin phase `begin_phase` (unless ""), make `holder` (None or "":
        nobody) the holding arm if `set_holder`, set `airborne` (unless None), let `wait`
        [s] of simulated time pass; then the world's state.

        HandoffError for an unknown holder, a bad wait, or phase marks without a monitor.
        """
        if (begin_phase or set_holder or airborne is not None) and not self.monitored:
            raise HandoffError(
                f"the step monitor is off (it needs two arms; simulating {self.arm_names})"
            )
        if set_holder and holder and holder not in self.arm_names:
            raise HandoffError(f"holder {holder!r} is not a simulated arm; arms: {self.arm_names}")
        if not (math.isfinite(wait) and 0.0 <= wait <= MAX_WAIT):
            raise HandoffError(f"wait must be in [0, {MAX_WAIT:g}] s, got {wait!r}")

        def mark(world: SimWorld) -> None:
            if begin_phase:
                self._monitor.begin(begin_phase)
                self._phase = begin_phase
            if set_holder:
                self._monitor.hold(holder or None)
            if airborne is not None:
                self._monitor.airborne = bool(airborne)

        self.read(mark)
        if wait > 0.0:
            self.run_task(WaitTask(wait), timeout)
        return self.read(self._world_snapshot)

    def state(self) -> WorldSnapshot:
        """The world's state now (`monitor_command` without changes)."""
        return self.read(self._world_snapshot)

    def reset(self, obj: GraspObject | None, X_WO: np.ndarray | None) -> str:
        """Arms home (fingers open, tasks and motions cancelled), the object at X_WO (None:
        on the table at the scene's rest pose; obj None: keep the current object), and a
        fresh "setup" phase of the monitor."""

        def do_reset(world: SimWorld) -> str:
            reason = "cancelled by a scene reset"
            self._cancel_where(world, lambda _p: True, reason)
            for name, unit in world.units.items():
                old = unit.executor.cancel()
                if old is not None:
                    self._emit(world, name, "trajectory", False, reason)
            world.reset_arms()
            target = obj if obj is not None else (world.object.obj if world.object else None)
            body = world.set_object(target, X_WO)
            self._new_monitor(world)
            self._snapshot(world)
            if body is None:
                return "scene reset without an object"
            p = body.pose()[:3, 3]
            return (
                f"scene reset: {body.obj.name} ({body.mass:.3f} kg, {body.collision}) at "
                f"{np.round(p, 4).tolist()} m in world"
            )

        return self.call(do_reset)

    def support_contacts(self, world: SimWorld) -> list[str]:
        """ "table" and/or "floor" when the object touches them now (simulation thread)."""
        return support_contacts(world, self._floor)

    # ------------------------------------------------------------------ simulation thread
    def _emit(
        self,
        world: SimWorld,
        arm: str,
        action: str,
        success: bool,
        message: str,
        error: float = 0.0,
    ) -> None:
        event = DriverEvent(arm, action, success, message, float(error), world.object_contacts(arm))
        with contextlib.suppress(Exception):  # a faulty listener must not stop the simulation
            self.on_event(event)

    def _task_event(self, world: SimWorld, pending: _Pending, outcome: object) -> None:
        """The DriverEvent of a task that ended (trajectories that ran to their end are
        reported from `SimWorld.step`'s reports)."""
        if pending.resource is None or not pending.action:
            return
        arm = pending.resource[1]
        if isinstance(outcome, MoveOutcome):
            if not outcome.completed:
                self._emit(
                    world,
                    arm,
                    pending.action,
                    outcome.success,
                    outcome.message,
                    outcome.final_error,
                )
        elif isinstance(outcome, FingerOutcome):
            force = world.unit(arm).gripper.finger_force
            success = not outcome.timed_out
            self._emit(
                world, arm, pending.action, success, finger_message(pending.action, outcome, force)
            )

    def _cancel_where(self, world: SimWorld, which: Callable[[_Pending], bool], reason: str) -> int:
        """Cancel the pending tasks `which` selects; how many."""
        chosen = [p for p in self._tasks if which(p)]
        for pending in chosen:
            self._tasks.remove(pending)
            try:
                outcome = pending.task.cancel(world)
            except Exception as exc:
                pending.future.set_exception(exc)
                continue
            if pending.resource is not None and pending.action:
                error = outcome.final_error if isinstance(outcome, MoveOutcome) else 0.0
                self._emit(world, pending.resource[1], pending.action, False, reason, error)
            pending.future.set_exception(TaskCancelledError(reason, outcome))
        return len(chosen)

    def _preempt_arm(self, world: SimWorld, arm: str) -> None:
        """A new trajectory on `arm`: stop its running one (task or submitted)."""
        reason = "preempted by a new trajectory"
        if not self._cancel_where(world, lambda p: p.resource == ("arm", arm), reason):
            old = world.unit(arm).executor.cancel()
            if old is not None:
                self._emit(world, arm, "trajectory", False, reason, old.final_error)

    def _preempt(self, world: SimWorld, task: SimTask) -> None:
        """Stop what the new `task` replaces (module docstring); a trajectory that will be
        refused replaces nothing."""
        resource = task_resource(task)
        if resource is None:
            return
        kind, arm = resource
        if kind == "arm":
            try:
                world.unit(arm).executor.prepare(task.trajectory)
            except TrajectoryError:
                return
            self._preempt_arm(world, arm)
        else:
            reason = "preempted by a new finger command"
            self._cancel_where(world, lambda p: p.resource == resource, reason)

    def _new_monitor(self, world: SimWorld) -> None:
        self._phase = SETUP_PHASE
        if self.monitored:
            self._monitor = StepMonitor(world, tuple(self.arm_names), self._floor)
            self._monitor.begin(SETUP_PHASE)

    def _world_snapshot(self, world: SimWorld) -> WorldSnapshot:
        arms = {
            name: ArmState(
                unit.arm.arm_positions(),
                unit.gripper.positions(),
                unit.arm.palm_pose(),
                world.object_contacts(name),
                float(unit.gripper.finger_force),
            )
            for name, unit in world.units.items()
        }
        m = self._monitor
        return WorldSnapshot(
            world.time,
            None if world.object is None else world.object.pose(),
            world.object_on_table(),
            0.0 if world.object is None else float(world.object.mass),
            arms,
            self._phase if m is not None else "",
            bool(m.airborne) if m is not None else False,
            copy.deepcopy(m.current) if m is not None else None,
        )

    def _snapshot(self, world: SimWorld) -> None:
        snaps = {name: unit.arm.state() for name, unit in world.units.items()}
        pose = None if world.object is None else (world.time, world.object.pose())
        with self._lock:
            self._snapshots.update(snaps)
            self._object_pose = pose

    def _loop(self) -> None:
        try:
            world = SimWorld(self.scene, self.arm_names, self.params)
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        try:
            try:
                self._floor = create_floor(world.client)
                world.set_object(self.initial_object)
                for name, unit in world.units.items():
                    self._q_open[name] = unit.gripper.q_open.copy()
                    self._finger_limits[name] = (
                        list(unit.arm.finger_joint_names),
                        unit.model.joint_lower.copy(),
                        unit.model.joint_upper.copy(),
                    )
                self._new_monitor(world)
                self._snapshot(world)
            except BaseException as exc:
                self._error = exc
                self._ready.set()
                return
            self._ready.set()
            self._run(world)
        finally:
            self._fail_pending()
            world.close()

    def _fail_pending(self) -> None:
        """At the end of the loop: every pending command and task fails."""
        with self._lock:
            commands, self._commands = self._commands, []
        error = HandoffError("the simulation stopped")
        for _fn, future, _changes in commands:
            future.set_exception(error)
        for pending in self._tasks:
            pending.future.set_exception(error)
        self._tasks = []

    def _busy(self, world: SimWorld) -> bool:
        """A task is pending or a trajectory runs."""
        return bool(self._tasks) or any(u.executor.busy for u in world.units.values())

    def _moving(self, world: SimWorld) -> bool:
        """A joint or the object moves faster than the rest speeds (module docstring)."""
        with self._lock:
            snaps = list(self._snapshots.values())
        if any(np.any(np.abs(s.velocities) > REST_JOINT_SPEED) for s in snaps):
            return True
        if world.object is None:
            return False
        v, w = world.object.velocity()
        return bool(np.linalg.norm(v) > REST_OBJECT_SPEED or np.linalg.norm(w) > REST_OBJECT_SPEED)

    def _contacts_after_step(self, world: SimWorld) -> None:
        """Robot-robot contact transitions to `on_contact`."""
        m = self._monitor
        pairs = sorted({f"{m.a.name}/{a} vs {m.b.name}/{b}" for a, b in m.robot_contacts()})
        if bool(pairs) != bool(self._contact_pairs):
            change = ContactChange(
                bool(pairs), world.time, self._phase, pairs or self._contact_pairs
            )
            with contextlib.suppress(Exception):  # a faulty listener must not stop the simulation
                self.on_contact(change)
        self._contact_pairs = pairs

    def _poll_tasks(self, world: SimWorld, finished: list[tuple[str, object]]) -> None:
        """Poll every pending task; a fresh snapshot when one ended (the state it left)."""
        ended = False
        for pending in list(self._tasks):
            try:
                outcome = pending.task.poll(world, finished)
            except Exception as exc:
                self._tasks.remove(pending)
                pending.future.set_exception(exc)
                continue
            if outcome is not None:
                self._tasks.remove(pending)
                self._task_event(world, pending, outcome)
                if not ended:
                    self._snapshot(world)
                    ended = True
                pending.future.set_result(outcome)

    def _run(self, world: SimWorld) -> None:
        dt = self.params.time_step
        every = max(1, round(self.snapshot_period / dt))
        settle_steps = max(1, round(self.settle / dt))
        quiet = 0  # steps since something last changed or moved
        deadline = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                commands, self._commands = self._commands, []
            for fn, future, changes in commands:
                if changes:
                    quiet = 0
                try:
                    future.set_result(fn(world))
                except Exception as exc:
                    future.set_exception(exc)
            resting = self.lockstep or quiet >= settle_steps
            if resting and not self._busy(world):
                self.idle_waits += 1
                self._wake.wait(IDLE_WAIT)
                self._wake.clear()
                deadline = time.monotonic()
                continue
            finished = world.step()
            for arm, report in finished:
                self._emit(
                    world, arm, "trajectory", report.success, report.message, report.final_error
                )
            if finished:
                self._snapshot(world)  # the state a trajectory left
            if self._monitor is not None:
                self._monitor.after_step()
                self._contacts_after_step(world)
            self._poll_tasks(world, finished)
            self.steps += 1
            self.sim_time = world.time
            quiet += 1
            if self.steps % every == 0:
                self._snapshot(world)
                if self._busy(world) or self._moving(world):
                    quiet = 0
            if self.real_time:
                deadline += dt
                now = time.monotonic()
                if deadline > now:
                    time.sleep(deadline - now)
                elif now - deadline > self.max_lag:
                    deadline = now
            elif self.steps % YIELD_EVERY == 0:
                # flat out, this thread would keep the GIL from the node's publishing timers
                time.sleep(YIELD_SLEEP)
