"""Executes a `Trajectory` on a `SimArm` step by step and measures how well it was tracked.

`prepare` makes a trajectory executable from the arm's current state: it checks it
against the arm's limits, prepends the current positions when it starts later than
t = 0 or refuses a first point farther than START_GAP_TOLERANCE from them
(`Trajectory.with_start`), and checks the result again. Every physics step the arm's
position motors then get the trajectory's q(t) and dq(t) as targets, the trajectory's
one interpolation (`handoff_core.motion.trajectory`, eq 1: the curve the motion
planner checked), and joints the trajectory does not name hold their last targets.
After the last point the final targets are held for up to `settle_time` [s] while the
arm settles; the execution then ends with the final tracking error
max_j |q_j(T) - q_j| [rad] and the largest error seen while moving. It succeeds when the
final error is within `tolerance`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoff_core.motion.trajectory import Trajectory

DEFAULT_TOLERANCE = 0.01
"""Final tracking error [rad] below which an execution counts as successful."""
START_GAP_TOLERANCE = 0.05
"""Largest gap [rad] between the arm's current positions and a trajectory's first point
given at t = 0 (a larger one would make the arm jump: the trajectory is refused)."""


@dataclass(frozen=True)
class ExecutionReport:
    """How an execution went: errors [rad], duration [s], and why it failed if it did."""

    success: bool
    message: str
    final_error: float
    max_error: float
    duration: float


class TrajectoryExecutor:
    """Feeds one trajectory at a time to an arm; `step(dt)` after every physics step."""

    def __init__(self, arm, tolerance: float = DEFAULT_TOLERANCE, settle_time: float = 0.5) -> None:
        self.arm = arm
        self.tolerance = tolerance
        self.settle_time = settle_time
        self.trajectory: Trajectory | None = None
        self._idx: list[int] = []
        self._t = 0.0
        self._max_error = 0.0
        self._settle = 0.0

    @property
    def busy(self) -> bool:
        return self.trajectory is not None

    def prepare(self, trajectory: Trajectory) -> Trajectory:
        """`trajectory` as it will run from the arm's current state (module docstring).

        Raises TrajectoryError naming the problem; nothing is commanded.
        """
        limits = self.arm.limits
        limits.check(trajectory)
        idx = [self.arm.arm_joint_names.index(n) for n in trajectory.joint_names]
        lim = limits.subset(trajectory.joint_names)
        q_now = np.clip(self.arm.arm_positions()[idx], lim.lower, lim.upper)
        plan = trajectory.with_start(q_now, START_GAP_TOLERANCE)
        limits.check(plan)  # includes the move from the current state
        return plan

    def start(self, trajectory: Trajectory) -> None:
        """Begin executing a prepared trajectory (replaces a running one); the arm is
        commanded at once."""
        self.trajectory = trajectory
        self._idx = [self.arm.arm_joint_names.index(n) for n in trajectory.joint_names]
        self._t = 0.0
        self._max_error = 0.0
        self._settle = 0.0
        self._command(0.0)

    def cancel(self) -> ExecutionReport | None:
        """Stop (holding the current position); the report of the interrupted execution."""
        if self.trajectory is None:
            return None
        report = self._report(False, "preempted")
        self.trajectory = None
        self.arm.command_arm(self.arm.arm_positions())
        return report

    def _command(self, t: float) -> np.ndarray:
        q_des, dq_des = self.trajectory.sample(t)
        q_cmd = self.arm.commanded
        dq_cmd = np.zeros_like(q_cmd)
        q_cmd[self._idx] = q_des
        dq_cmd[self._idx] = dq_des
        self.arm.command_arm(q_cmd, dq_cmd)
        return q_des

    def _error(self) -> float:
        q = self.arm.arm_positions()[self._idx]
        q_des, _ = self.trajectory.sample(self._t)
        return float(np.max(np.abs(q - q_des)))

    def _report(self, success: bool, message: str) -> ExecutionReport:
        return ExecutionReport(success, message, self._error(), self._max_error, self._t)

    def step(self, dt: float) -> ExecutionReport | None:
        """Advance by dt [s]; returns the report when the execution has just finished."""
        if self.trajectory is None:
            return None
        traj = self.trajectory
        self._max_error = max(self._max_error, self._error())
        self._t += dt
        if self._t <= traj.duration:
            self._command(self._t)
            return None
        self._command(traj.duration)
        self._settle += dt
        error = self._error()
        if error > self.tolerance and self._settle < self.settle_time:
            return None
        ok = error <= self.tolerance
        message = (
            f"tracked within {self.tolerance} rad (final error {error:.2e} rad, max "
            f"{self._max_error:.2e} rad while moving)"
            if ok
            else f"final tracking error {error:.3g} rad exceeds {self.tolerance} rad after "
            f"{self.settle_time} s of settling (blocked by a collision or beyond the motors?)"
        )
        report = ExecutionReport(ok, message, error, self._max_error, traj.duration)
        self.trajectory = None
        return report
