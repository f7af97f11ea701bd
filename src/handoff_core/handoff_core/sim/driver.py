"""SimDriver: a `SimWorld` stepped in real time on its own thread, with a thread-safe API.

This is everything the jaco_sim_driver node does, without ROS. The simulation thread owns
the PyBullet client (PyBullet is not thread-safe): callers hand it commands (trajectory,
gripper, reset) that it runs between two physics steps, and read joint states from
snapshots it refreshes every `snapshot_period` [s].

Timing: one physics step of `time_step` [s] per `time_step` of wall time (480 Hz by
default), paced with a monotonic clock. When the machine cannot keep up, the simulation
runs slower than real time rather than taking larger steps; it never catches up in bursts
of more than `max_lag` [s]. `real_time=False` steps as fast as possible (tests, tools).

Idle: physics is stepped only while something can change: a trajectory runs, a gripper
command is pending, a command ran less than `settle` [s] ago, or a body still moves (a
joint faster than `REST_JOINT_SPEED` or the object faster than `REST_OBJECT_SPEED`, over
`settle`). At rest the thread sleeps until a command arrives (looking every
`IDLE_WAIT`) and the world stays exactly as it was: the object where it lies, the last
joint-state snapshot still valid (the node goes on publishing it at its rate). A resting
simulator takes under 1 % of a core (0.4 % measured) instead of half a core.

Results: every finished or refused trajectory and every gripper command ends with one
`DriverEvent` passed to `on_event` (called on the simulation thread; keep it short).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field

import numpy as np

from handoff_core.errors import HandoffError, TrajectoryError
from handoff_core.motion.trajectory import Trajectory
from handoff_core.objects import GraspObject
from handoff_core.scene import Scene
from handoff_core.sim.gripper import GripperReport
from handoff_core.sim.robot import JointStateSnapshot
from handoff_core.sim.world import SimParams, SimWorld

REST_JOINT_SPEED = 1e-3
"""Joint speed [rad/s] under which an arm or finger joint is at rest."""
REST_OBJECT_SPEED = 1e-3
"""Object speed [m/s, and rad/s for its rotation] under which it is at rest."""
IDLE_WAIT = 0.05
"""Longest sleep [s] of the idle loop between two looks (a command or `stop` wakes it)."""


@dataclass(frozen=True)
class DriverEvent:
    """The end of an action on one arm (trajectory, gripper_open, gripper_close)."""

    arm: str
    action: str
    success: bool
    message: str
    final_tracking_error: float = 0.0
    contact_links: list[str] = field(default_factory=list)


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
        self.snapshot_period = snapshot_period
        self.max_lag = max_lag
        self.settle = settle
        self._wake = threading.Event()
        self.idle_waits = 0  # times the loop slept at rest instead of stepping
        self._commands: list[tuple[Callable[[SimWorld], object], Future]] = []
        self._lock = threading.Lock()
        self._snapshots: dict[str, JointStateSnapshot] = {}
        self._pending_gripper: dict[str, tuple[str, Future]] = {}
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
        """Stop stepping and release the physics client."""
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)

    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._stop.is_set()

    # ------------------------------------------------------------------ API (any thread)
    def joint_states(self, arm: str) -> JointStateSnapshot | None:
        """The latest joint state of `arm` (arm joints, then fingers), or None before the first."""
        with self._lock:
            return self._snapshots.get(arm)

    def call(self, fn: Callable[[SimWorld], object], timeout: float = 10.0) -> object:
        """Run fn(world) on the simulation thread between two steps; its result or exception."""
        if not self.running:
            raise HandoffError("the simulation is not running")
        future: Future = Future()
        with self._lock:
            self._commands.append((fn, future))
        self._wake.set()
        return future.result(timeout)

    def submit_trajectory(self, arm: str, trajectory: Trajectory) -> None:
        """Validate against the arm's limits and current state, then execute it.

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
            old = unit.executor.cancel()
            if old is not None:
                self._emit(
                    world,
                    arm,
                    "trajectory",
                    False,
                    "preempted by a new trajectory",
                    old.final_error,
                )
            unit.executor.start(plan)

        self.call(start)

    def gripper_command(
        self, arm: str, close: bool, finger_force: float | None = None, timeout: float = 10.0
    ) -> GripperReport:
        """Open, or close until the fingers stall; blocks until done (or `timeout` [s])."""
        action = "gripper_close" if close else "gripper_open"

        def begin(world: SimWorld) -> Future:
            unit = world.unit(arm)
            if arm in self._pending_gripper:
                old_action, old = self._pending_gripper.pop(arm)
                report = self._gripper_report(world, arm, False, f"{old_action} preempted")
                self._emit(world, arm, old_action, False, report.message)
                old.set_result(report)
            if close:
                unit.gripper.close(finger_force)
            else:
                unit.gripper.open()
            done: Future = Future()
            self._pending_gripper[arm] = (action, done)
            return done

        done = self.call(begin)
        return done.result(timeout)

    def reset(self, obj: GraspObject | None, X_WO: np.ndarray | None) -> str:
        """Arms home (fingers open, motions cancelled) and the object at X_WO (None: on the
        table at the scene's rest pose; obj None: keep the current object)."""

        def do_reset(world: SimWorld) -> str:
            for name, unit in world.units.items():
                old = unit.executor.cancel()
                if old is not None:
                    self._emit(world, name, "trajectory", False, "cancelled by a scene reset")
                if name in self._pending_gripper:
                    action, fut = self._pending_gripper.pop(name)
                    report = self._gripper_report(world, name, False, "cancelled by a scene reset")
                    self._emit(world, name, action, False, report.message)
                    fut.set_result(report)
            world.reset_arms()
            target = obj if obj is not None else (world.object.obj if world.object else None)
            body = world.set_object(target, X_WO)
            self._snapshot(world)
            if body is None:
                return "scene reset without an object"
            p = body.pose()[:3, 3]
            return (
                f"scene reset: {body.obj.name} ({body.mass:.3f} kg, {body.collision}) at "
                f"{np.round(p, 4).tolist()} m in world"
            )

        return self.call(do_reset)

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

    def _gripper_report(
        self, world: SimWorld, arm: str, success: bool, message: str
    ) -> GripperReport:
        unit = world.unit(arm)
        return GripperReport(
            success,
            message,
            list(unit.arm.finger_joint_names),
            unit.gripper.positions(),
            world.object_contacts(arm),
        )

    def _snapshot(self, world: SimWorld) -> None:
        snaps = {name: unit.arm.state() for name, unit in world.units.items()}
        with self._lock:
            self._snapshots.update(snaps)

    def _loop(self) -> None:
        try:
            world = SimWorld(self.scene, self.arm_names, self.params)
            world.set_object(self.initial_object)
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        try:
            self._snapshot(world)
            self._ready.set()
            self._run(world)
        finally:
            world.close()

    def _busy(self, world: SimWorld) -> bool:
        """A trajectory runs or a gripper command is pending."""
        return bool(self._pending_gripper) or any(u.executor.busy for u in world.units.values())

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

    def _run(self, world: SimWorld) -> None:
        dt = self.params.time_step
        every = max(1, round(self.snapshot_period / dt))
        settle_steps = max(1, round(self.settle / dt))
        quiet = 0  # steps since something last changed or moved
        deadline = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                commands, self._commands = self._commands, []
            if commands:
                quiet = 0
            elif quiet >= settle_steps and not self._busy(world):
                self.idle_waits += 1
                self._wake.wait(IDLE_WAIT)
                self._wake.clear()
                deadline = time.monotonic()
                continue
            for fn, future in commands:
                try:
                    future.set_result(fn(world))
                except Exception as exc:
                    future.set_exception(exc)
            for arm, report in world.step():
                self._emit(
                    world, arm, "trajectory", report.success, report.message, report.final_error
                )
            for arm in list(self._pending_gripper):
                unit = world.unit(arm)
                if unit.gripper.done:
                    action, fut = self._pending_gripper.pop(arm)
                    timed_out = action == "gripper_close" and unit.gripper.timed_out
                    contacts = world.object_contacts(arm)
                    if action == "gripper_open":
                        msg = "fingers open"
                    elif timed_out:
                        msg = f"fingers still moving after {unit.gripper.params.close_timeout} s"
                    else:
                        msg = (
                            f"fingers stalled with {len(contacts)} gripper links on the object "
                            f"(finger force limit {unit.gripper.finger_force:.2f} N)"
                            if contacts
                            else "fingers stalled without touching the object"
                        )
                    report = self._gripper_report(world, arm, not timed_out, msg)
                    self._emit(world, arm, action, report.success, msg)
                    fut.set_result(report)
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
