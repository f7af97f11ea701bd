"""Time parameterization of a joint path under velocity and acceleration limits (TOPP-RA).

The waypoints (K, n) become a geometric path q(s): a cubic spline through them (`smooth`)
with s the cumulative joint distance (chord length), or the polyline itself when the
path has only two waypoints. TOPP-RA (Pham and Pham 2018, the `toppra` package) finds
the fastest s(t) with |q_dot_j| <= v_j and |q_ddot_j| <= a_j at its grid points, at rest
at both ends. Between grid points the limits can be exceeded by a few percent, so the
result is sampled finely, and uniformly slowed down (t -> c t, velocities / c,
accelerations / c^2) until every sample is within the limits; `min_duration` slows it
down the same way when it would be shorter (e.g. a palm speed cap on a straight line).
The output is sampled every `dt` with TOPP-RA's exact velocities, which the
trajectory's cubic Hermite interpolation (module `trajectory`, eq 1) reproduces at every
sample.
"""

from __future__ import annotations

import logging

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from handoff_core.errors import PlanningError
from handoff_core.motion.trajectory import Trajectory, concatenate

logging.getLogger("toppra").setLevel(logging.WARNING)

_FINE_SAMPLES_PER_SECOND = 400.0


def _remove_duplicates(waypoints: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    keep = [0]
    for k in range(1, len(waypoints)):
        if np.max(np.abs(waypoints[k] - waypoints[keep[-1]])) > tol:
            keep.append(k)
    return waypoints[keep]


def time_parameterize(
    waypoints: np.ndarray,
    joint_names: list[str],
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    *,
    dt: float = 0.02,
    smooth: bool = True,
    grid_points: int = 100,
    segment: str = "transit",
    min_duration: float = 0.0,
) -> Trajectory:
    """Rest-to-rest trajectory through waypoints (K, n) [rad], sampled every dt [s].

    velocity_limit [rad/s], acceleration_limit [rad/s^2]: (n,) positive. smooth=False
    parameterizes each straight piece of the polyline on its own (stopping at every
    waypoint), which follows the waypoints' polyline exactly. min_duration [s]: the
    whole trajectory lasts at least this long (uniformly slowed down).
    """
    wp = _remove_duplicates(np.asarray(waypoints, dtype=float))
    n = len(joint_names)
    v = np.asarray(velocity_limit, dtype=float)
    a = np.asarray(acceleration_limit, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != n:
        raise PlanningError(f"waypoints must be (K, {n}), got {np.shape(waypoints)}")
    if v.shape != (n,) or a.shape != (n,) or np.any(v <= 0) or np.any(a <= 0):
        raise PlanningError("velocity and acceleration limits must be positive, one per joint")
    if dt <= 0:
        raise PlanningError("trajectory dt must be > 0")
    if not min_duration >= 0:
        raise PlanningError(f"min_duration must be >= 0 s, got {min_duration}")
    if len(wp) == 1:
        z = np.zeros((1, n))
        return Trajectory(list(joint_names), np.zeros(1), wp.copy(), z, z.copy(), [(segment, 0, 0)])
    if not smooth and len(wp) > 2:
        parts = [
            time_parameterize(
                wp[k : k + 2], joint_names, v, a, dt=dt, grid_points=grid_points, segment=segment
            )
            for k in range(len(wp) - 1)
        ]
        out = concatenate(parts)
        c = max(1.0, min_duration / out.duration)
        return Trajectory(
            out.joint_names,
            out.times * c,
            out.positions,
            out.velocities / c,
            out.accelerations / c**2,
            [(segment, 0.0, out.duration * c)],
        )
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    path = toppra.SplineInterpolator(s, wp) if len(wp) > 2 else _line(s, wp)
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
        toppra.constraint.JointAccelerationConstraint(np.column_stack([-a, a])),
    ]
    grid = np.linspace(0.0, s[-1], max(2, grid_points) + 1)
    instance = toppra.algorithm.TOPPRA(
        constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel"
    )
    result = instance.compute_trajectory(0.0, 0.0)
    if result is None:
        raise PlanningError("TOPP-RA found no time parameterization of the path")
    duration = float(result.duration)
    fine = np.linspace(0.0, duration, max(50, int(duration * _FINE_SAMPLES_PER_SECOND)))
    ratio_v = np.max(np.abs(result(fine, 1)) / v)
    ratio_a = np.max(np.abs(result(fine, 2)) / a)
    c = max(max(1.0, ratio_v, np.sqrt(ratio_a)) * (1.0 + 1e-3), min_duration / duration)
    steps = max(1, int(np.ceil(duration * c / dt)))
    t_out = np.linspace(0.0, duration * c, steps + 1)
    t_in = t_out / c
    q = result(t_in)
    q[0], q[-1] = wp[0], wp[-1]
    qd = result(t_in, 1) / c
    qdd = result(t_in, 2) / c**2
    qd[0] = qd[-1] = 0.0
    return Trajectory(list(joint_names), t_out, q, qd, qdd, [(segment, 0.0, float(t_out[-1]))])


def _line(s: np.ndarray, wp: np.ndarray) -> toppra.SplineInterpolator:
    """The straight path between two waypoints as a (linear) spline of s."""
    return toppra.SplineInterpolator(s, wp, bc_type="natural")
