"""Joint limits of one arm and the check of a trajectory against them.

`JointLimits.check` is the one limit check of the product: the motion planner applies it
to every trajectory it returns, the simulator to every trajectory it is given (before
and after prepending the current state, `Trajectory.with_start`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoff_core.errors import TrajectoryError
from handoff_core.motion.trajectory import Trajectory

LIMIT_TOLERANCE = 1e-6
"""Relative slack [-] on velocity and acceleration limits (floating-point noise of
generated trajectories); positions get POSITION_SLACK."""
POSITION_SLACK = 1e-9
"""Absolute slack [rad] on the position limits."""


@dataclass(frozen=True)
class JointLimits:
    """Limits of named joints: position bounds [rad], speed [rad/s], acceleration [rad/s^2]
    (None: not limited)."""

    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None = None

    def subset(self, names: list[str]) -> JointLimits:
        """The limits of `names` (each must be one of `self.names`)."""
        idx = [self.names.index(n) for n in names]
        acc = None if self.acceleration is None else self.acceleration[idx]
        return JointLimits(list(names), self.lower[idx], self.upper[idx], self.velocity[idx], acc)

    def check(self, traj: Trajectory, tolerance: float = LIMIT_TOLERANCE) -> None:
        """Raise TrajectoryError naming the first sample or segment beyond the limits.

        Checked: the trajectory's joints are among `names`; every position within
        [lower, upper]; given velocities and accelerations, and the mean velocity of every
        segment between samples, within the limits times (1 + tolerance).
        """
        names = traj.joint_names
        unknown = [n for n in names if n not in self.names]
        if unknown:
            raise TrajectoryError(
                f"unknown joint names {unknown}; this arm's joints are {self.names}"
            )
        lim = self.subset(names)
        q, t = traj.positions, traj.times
        low, high = q < lim.lower - POSITION_SLACK, q > lim.upper + POSITION_SLACK
        if low.any() or high.any():
            i, j = np.argwhere(low | high)[0]
            raise TrajectoryError(
                f"point {i}: {names[j]} = {q[i, j]:.6g} rad is outside its limits "
                f"[{lim.lower[j]:.6g}, {lim.upper[j]:.6g}] rad"
            )
        vmax = lim.velocity * (1.0 + tolerance)
        v = traj.velocities
        if v is not None and np.any(np.abs(v) > vmax):
            i, j = np.argwhere(np.abs(v) > vmax)[0]
            raise TrajectoryError(
                f"point {i}: {names[j]} velocity {v[i, j]:.6g} rad/s exceeds its limit "
                f"{lim.velocity[j]:.6g} rad/s"
            )
        a = traj.accelerations
        if a is not None and lim.acceleration is not None:
            amax = lim.acceleration * (1.0 + tolerance)
            if np.any(np.abs(a) > amax):
                i, j = np.argwhere(np.abs(a) > amax)[0]
                raise TrajectoryError(
                    f"point {i}: {names[j]} acceleration {a[i, j]:.6g} rad/s^2 exceeds its "
                    f"limit {lim.acceleration[j]:.6g} rad/s^2"
                )
        if len(t) > 1:
            dt = np.diff(t)
            mean = np.abs(np.diff(q, axis=0)) / dt[:, None]
            if np.any(mean > vmax):
                i, j = np.argwhere(mean > vmax)[0]
                raise TrajectoryError(
                    f"segment {i}->{i + 1}: {names[j]} moves {abs(q[i + 1, j] - q[i, j]):.6g} "
                    f"rad in {dt[i]:.6g} s ({mean[i, j]:.6g} rad/s), beyond its limit "
                    f"{lim.velocity[j]:.6g} rad/s"
                )
