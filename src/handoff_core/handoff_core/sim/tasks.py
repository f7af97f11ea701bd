"""Actions that take many physics steps: run a trajectory, shape or close the fingers,
open them until they let go, wait. One implementation for every place that steps a world.

A `SimTask` is started once (`start(world)`) between two physics steps and then polled
after every step (`poll(world, finished)`, `finished` being the (arm, ExecutionReport)
pairs `SimWorld.step` returned) until it returns its outcome instead of None. The
executive's in-process port steps the world itself and polls one task at a time
(`handoff_core.execution.ports.SimWorldPort`); the simulator driver polls every pending
task from its real-time loop (`handoff_core.sim.driver.SimDriver.run_task`), which is how
the same actions reach a simulator in another process over ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from handoff_core.errors import TrajectoryError
from handoff_core.motion.trajectory import Trajectory
from handoff_core.sim.world import SimWorld

Guard = Callable[[SimWorld], bool]
"""Checked after every step of a guarded move: True stops the arm where it is."""


@dataclass(frozen=True)
class MoveOutcome:
    """How a trajectory ended: ran to its end (`completed`), stopped by its guard or a
    cancel (`stopped`, at sim time `stopped_at` [s]), or refused at the start (`refused`,
    nothing moved). Errors [rad], duration [s]."""

    completed: bool
    stopped: bool
    refused: bool
    success: bool
    message: str
    duration: float = 0.0
    final_error: float = 0.0
    stopped_at: float = math.nan


@dataclass(frozen=True)
class FingerOutcome:
    """Finger joints (nj,) [rad] when the action ended, gripper links on the object,
    the largest joint opening of a release [rad], and whether closing timed out."""

    positions: np.ndarray
    contacts: list[str]
    opening: float = 0.0
    timed_out: bool = False


class SimTask:
    """One multi-step action on a world (module docstring)."""

    def start(self, world: SimWorld) -> None:
        """Begin the action (called between two physics steps)."""

    def poll(self, world: SimWorld, finished: list[tuple[str, object]]) -> object | None:
        """After a physics step: the outcome once the action is over, else None."""
        raise NotImplementedError

    def cancel(self, world: SimWorld) -> object:
        """Abort the action where it is (the arm holds its position); its outcome."""
        raise NotImplementedError


class TrajectoryTask(SimTask):
    """Run `trajectory` on `arm`'s position motors to its end, or until `guard` holds.

    The trajectory is prepared from the arm's current state (`TrajectoryExecutor.prepare`);
    a trajectory that cannot start (away from the arm, beyond its limits) ends at once as
    `refused`, the arm not moving.
    """

    def __init__(self, arm: str, trajectory: Trajectory, guard: Guard | None = None) -> None:
        self.arm = arm
        self.trajectory = trajectory
        self.guard = guard
        self._refused: MoveOutcome | None = None

    def start(self, world: SimWorld) -> None:
        executor = world.unit(self.arm).executor
        try:
            plan = executor.prepare(self.trajectory)
        except TrajectoryError as exc:
            self._refused = MoveOutcome(False, False, True, False, f"refused: {exc}")
            return
        executor.start(plan)

    def poll(self, world: SimWorld, finished: list[tuple[str, object]]) -> MoveOutcome | None:
        if self._refused is not None:
            return self._refused
        for name, report in finished:
            if name == self.arm:
                return MoveOutcome(
                    True,
                    False,
                    False,
                    report.success,
                    report.message,
                    float(report.duration),
                    float(report.final_error),
                )
        if self.guard is not None and self.guard(world):
            return self._stop(world, "stopped by its guard")
        return None

    def cancel(self, world: SimWorld) -> MoveOutcome:
        return self._refused or self._stop(world, "cancelled")

    def _stop(self, world: SimWorld, why: str) -> MoveOutcome:
        report = world.unit(self.arm).executor.cancel()
        duration = float(report.duration) if report is not None else 0.0
        error = float(report.final_error) if report is not None else 0.0
        return MoveOutcome(False, True, False, True, why, duration, error, world.time)


class FingerTask(SimTask):
    """Shape `arm`'s fingers to q (nj,) [rad], or (q None) close them until they stall
    with the per-finger force limit `finger_force` [N] (None: the gripper's)."""

    def __init__(
        self, arm: str, q: np.ndarray | None = None, finger_force: float | None = None
    ) -> None:
        self.arm = arm
        self.q = None if q is None else np.asarray(q, dtype=float)
        self.finger_force = finger_force

    def start(self, world: SimWorld) -> None:
        gripper = world.unit(self.arm).gripper
        if self.q is None:
            gripper.close(self.finger_force)
        else:
            gripper.shape(self.q)

    def poll(self, world: SimWorld, finished: list[tuple[str, object]]) -> FingerOutcome | None:
        gripper = world.unit(self.arm).gripper
        if not gripper.done:
            return None
        timed_out = self.q is None and gripper.timed_out
        return FingerOutcome(gripper.positions(), world.object_contacts(self.arm), 0.0, timed_out)

    def cancel(self, world: SimWorld) -> FingerOutcome:
        gripper = world.unit(self.arm).gripper
        gripper.shape(gripper.positions())
        return FingerOutcome(gripper.positions(), world.object_contacts(self.arm))


class ReleaseTask(SimTask):
    """Open `arm`'s fingers towards q_open only until they have let go of the object.

    The fingers stop where they are once no gripper link has touched the object for
    `free_time` [s] (or at q_open), so they sweep no further than needed towards the
    other hand. The outcome's `opening` is the largest joint opening [rad].
    """

    def __init__(self, arm: str, q_open: np.ndarray, free_time: float) -> None:
        self.arm = arm
        self.q_open = np.asarray(q_open, dtype=float)
        self.free_time = float(free_time)
        self._q_start: np.ndarray | None = None
        self._free_steps = 0
        self._needed = 1

    def start(self, world: SimWorld) -> None:
        gripper = world.unit(self.arm).gripper
        self._q_start = gripper.positions()
        self._needed = max(1, math.ceil(self.free_time / world.params.time_step))
        gripper.shape(self.q_open)

    def poll(self, world: SimWorld, finished: list[tuple[str, object]]) -> FingerOutcome | None:
        gripper = world.unit(self.arm).gripper
        contacts = world.object_contacts(self.arm)
        self._free_steps = 0 if contacts else self._free_steps + 1
        if self._free_steps >= self._needed:
            gripper.shape(gripper.positions())
            return self._outcome(world)
        return self._outcome(world) if gripper.done else None

    def cancel(self, world: SimWorld) -> FingerOutcome:
        gripper = world.unit(self.arm).gripper
        gripper.shape(gripper.positions())
        return self._outcome(world)

    def _outcome(self, world: SimWorld) -> FingerOutcome:
        q = world.unit(self.arm).gripper.positions()
        opening = float(np.max(np.abs(q - self._q_start))) if q.size else 0.0
        return FingerOutcome(q, world.object_contacts(self.arm), opening)


class WaitTask(SimTask):
    """Let `seconds` [s] of simulated time pass: ceil(seconds / time_step) steps."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self.steps = 0
        self._left = 0

    def start(self, world: SimWorld) -> None:
        self.steps = max(0, math.ceil(self.seconds / world.params.time_step - 1e-9))
        self._left = self.steps

    def poll(self, world: SimWorld, finished: list[tuple[str, object]]) -> float | None:
        self._left -= 1
        return world.time if self._left <= 0 else None

    def cancel(self, world: SimWorld) -> float:
        return world.time
