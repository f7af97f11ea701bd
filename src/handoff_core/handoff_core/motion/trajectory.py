"""The one joint trajectory type: samples, their interpolation, concatenation, dense check.

A `Trajectory` is what a `trajectory_msgs/JointTrajectory` carries: joint names, N
samples at times t_k [s] (t_0 >= 0, strictly increasing) of positions q_k [rad] and,
optionally, velocities v_k [rad/s] and accelerations [rad/s^2], plus named `segments`
(e.g. ("transit", 0.0, 3.2), ("approach", 3.2, 4.1)). Planned trajectories start at
t_0 = 0; a received one may start later (see `with_start`).

Interpolation. The trajectory between two samples is the cubic Hermite segment

    q(t) = h00(s) q_k + h10(s) h v_k + h01(s) q_k+1 + h11(s) h v_k+1,                  (1)
    h = t_k+1 - t_k,  s = (t - t_k) / h,
    h00 = 2s^3 - 3s^2 + 1,  h10 = s^3 - 2s^2 + s,  h01 = -2s^3 + 3s^2,  h11 = s^3 - s^2,

which passes through every sample with the sample's velocity (C1). Without velocities,
v_k are the Fritsch-Carlson monotone slopes (`monotone_slopes`: harmonic mean of the
neighbouring secants, 0 at a local extremum and at both ends), so the curve never
overshoots the samples and therefore never leaves the joint limits they respect.
Accelerations are carried (messages, limit checks) but do not enter (1). Before t_0 and
after t_N-1 the trajectory holds its first / last position at rest.

Why (1) and not the chord between samples: the TOPP-RA timing (`timing`) samples its
time-optimal curve every `trajectory_dt` with exact velocities, which (1) reproduces at
every sample in position and velocity, with a continuous velocity for the executor's
feed-forward; a chord would give velocity jumps at every sample, and a sparse received
trajectory (one point 5 s ahead) would start and stop abruptly instead of at rest.

What is checked is what runs: `sample` (1) is what the simulator's executor commands at
every physics step, and `dense_collision_check` checks the same curve (1), at times
`dense_times(resolution)` chosen so that no joint moves more than `resolution` [rad]
between two checked configurations (bounded per segment with the exact maximum of
|dq/ds|, a quadratic in s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from handoff_core.errors import TrajectoryError

JUNCTION_TOLERANCE = 1e-6
"""Largest joint gap [rad] between the end of one part and the start of the next in
`concatenate` (the same configuration up to floating-point noise)."""


def _hermite(s, h, q0, q1, v0, v1):
    """The cubic Hermite segment of (1) at s in [0, 1] of a segment of h [s]: (q, dq/dt).

    s and h are floats (one time) or (M, 1) arrays (M times), q0, q1, v0, v1 the knots'
    positions and velocities, (n,) or (M, n); the same operations in the same order
    either way, so one time gives the bits of a batch.
    """
    s2, s3 = s * s, s * s * s
    pos = (
        (2 * s3 - 3 * s2 + 1) * q0
        + (s3 - 2 * s2 + s) * h * v0
        + (-2 * s3 + 3 * s2) * q1
        + (s3 - s2) * h * v1
    )
    vel = (6 * s2 - 6 * s) * (q0 - q1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    return pos, vel


@dataclass(frozen=True)
class Trajectory:
    """times (N,) [s], positions (N, n) [rad], optional velocities / accelerations (N, n).

    Construction checks the structure (names, shapes, finite values, increasing times)
    and raises TrajectoryError naming the first problem; the joint limits are checked
    by `JointLimits.check` (module `limits`).
    """

    joint_names: list[str]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    segments: list[tuple[str, float, float]] = field(default_factory=list)
    _slopes: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = list(self.joint_names)
        object.__setattr__(self, "joint_names", names)
        t = np.asarray(self.times, dtype=float).reshape(-1)
        q = np.asarray(self.positions, dtype=float)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", q)
        if not names:
            raise TrajectoryError("trajectory has no joint names")
        if len(set(names)) != len(names):
            raise TrajectoryError(f"duplicate joint names in {names}")
        if len(t) == 0:
            raise TrajectoryError("trajectory has no points")
        shape = (len(t), len(names))
        if q.shape != shape:
            raise TrajectoryError(
                f"positions must be ({len(t)} points, {len(names)} joints), got {q.shape}"
            )
        for name in ("velocities", "accelerations"):
            value = getattr(self, name)
            if value is None:
                continue
            value = np.asarray(value, dtype=float)
            if value.shape != shape:
                raise TrajectoryError(f"{name} must have the shape of positions {shape}")
            object.__setattr__(self, name, value)
        for what, arr in (
            ("times", t),
            ("positions", q),
            ("velocities", self.velocities),
            ("accelerations", self.accelerations),
        ):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise TrajectoryError(f"{what} contain NaN or infinite values")
        if t[0] < 0.0:
            raise TrajectoryError(f"time_from_start of point 0 is negative ({t[0]:.6g} s)")
        dt = np.diff(t)
        if np.any(dt <= 0.0):
            i = int(np.argmax(dt <= 0.0))
            raise TrajectoryError(
                f"times must be strictly increasing: point {i + 1} at {t[i + 1]:.6g} s "
                f"does not come after point {i} at {t[i]:.6g} s"
            )

    # ------------------------------------------------------------------ properties

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.times[-1])

    def segment_time(self, name: str) -> tuple[float, float] | None:
        """(start, end) [s] of the first segment with that name, or None."""
        for seg, t0, t1 in self.segments:
            if seg == name:
                return t0, t1
        return None

    def segment_of(self, t: float) -> str:
        """Name of the (first) segment holding time t [s], '' when none does."""
        for name, t0, t1 in self.segments:
            if t0 - 1e-9 <= t <= t1 + 1e-9:
                return name
        return ""

    def segment(self, name: str) -> Trajectory:
        """The samples of the named segment as a trajectory of its own, from t = 0.

        TrajectoryError when there is no such segment.
        """
        span = self.segment_time(name)
        if span is None:
            raise TrajectoryError(
                f"no segment {name!r}; segments: {[s for s, _, _ in self.segments]}"
            )
        t0, t1 = span
        k = (self.times >= t0 - 1e-9) & (self.times <= t1 + 1e-9)

        def part(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[k]

        return Trajectory(
            self.joint_names,
            self.times[k] - self.times[k][0],
            self.positions[k],
            part(self.velocities),
            part(self.accelerations),
            [(name, 0.0, float(self.times[k][-1] - self.times[k][0]))],
        )

    def point_velocities(self) -> np.ndarray:
        """The v_k of (1), (N, n) [rad/s]: the given velocities or the monotone slopes."""
        if self.velocities is not None:
            return self.velocities
        if self._slopes is None:
            object.__setattr__(self, "_slopes", monotone_slopes(self.times, self.positions))
        return self._slopes

    # ------------------------------------------------------------------ the curve (1)

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q (M, n) [rad], dq/dt (M, n) [rad/s]) of (1) at times t (M,) [s].

        Outside [t_0, t_N-1] the first / last position, at rest.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        times, q = self.times, self.positions
        n = q.shape[1]
        pos = np.empty((len(t), n))
        vel = np.zeros((len(t), n))
        before, after = t < times[0], t > times[-1]
        pos[before], pos[after] = q[0], q[-1]
        inside = ~(before | after)
        if len(times) == 1:
            pos[inside] = q[0]
            return pos, vel
        ti = t[inside]
        i = np.clip(np.searchsorted(times, ti, side="right") - 1, 0, len(times) - 2)
        h = (times[i + 1] - times[i])[:, None]
        s = ((ti - times[i])[:, None]) / h
        v = self.point_velocities()
        pos[inside], vel[inside] = _hermite(s, h, q[i], q[i + 1], v[i], v[i + 1])
        return pos, vel

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q (n,) [rad], dq/dt (n,) [rad/s]) of (1) at time t [s]: `sample_many`'s
        `_hermite` for one time (the same bits), without its masks and index arrays (an
        executor samples its trajectory at every physics step)."""
        t = float(t)
        times, q = self.times, self.positions
        if not times[0] <= t <= times[-1] or len(times) == 1:
            return (q[0] if t <= times[0] else q[-1]).copy(), np.zeros(q.shape[1])
        i = min(max(int(np.searchsorted(times, t, side="right")) - 1, 0), len(times) - 2)
        h = float(times[i + 1] - times[i])
        s = float(t - times[i]) / h
        v = self.point_velocities()
        return _hermite(s, h, q[i], q[i + 1], v[i], v[i + 1])

    def position_at(self, t: float) -> np.ndarray:
        """q (n,) [rad] of (1) at time t [s]."""
        return self.sample(t)[0]

    def dense_times(self, resolution: float) -> np.ndarray:
        """Times [s] from t_0 to t_N-1 (every sample among them) between which no joint of
        (1) moves more than `resolution` [rad].

        On segment k, dq/ds = A s^2 + B s + C with A = 6 (q_k - q_k+1) + 3 h (v_k + v_k+1),
        B = -6 (q_k - q_k+1) - 4 h v_k - 2 h v_k+1, C = h v_k; its largest magnitude
        over s in [0, 1] (at s = 0, s = 1 or the vertex -B / 2A) bounds the joint motion
        per unit of s, so m_k = ceil(max |dq/ds| / resolution) equal steps suffice.
        """
        if not resolution > 0:
            raise TrajectoryError(f"dense check resolution must be > 0, got {resolution}")
        times, q = self.times, self.positions
        if len(times) == 1:
            return times.copy()
        v = self.point_velocities()
        h = np.diff(times)[:, None]
        dq = q[:-1] - q[1:]
        A = 6 * dq + 3 * h * (v[:-1] + v[1:])
        B = -6 * dq - 4 * h * v[:-1] - 2 * h * v[1:]
        C = h * v[:-1]
        peak = np.maximum(np.abs(C), np.abs(A + B + C))
        with np.errstate(divide="ignore", invalid="ignore"):
            s_star = np.where(A != 0, -B / (2 * A), -1.0)
            vertex = np.abs(C - B * B / (4 * A))
        at_vertex = np.where((s_star > 0) & (s_star < 1), vertex, 0.0)
        peak = np.maximum(peak, at_vertex).max(axis=1)
        m = np.maximum(1, np.ceil(peak / resolution - 1e-12)).astype(int)
        starts = np.repeat(times[:-1], m)
        fractions = np.concatenate([np.arange(k) / k for k in m])
        return np.append(starts + fractions * np.repeat(h[:, 0], m), times[-1])

    # ------------------------------------------------------------------ execution

    def with_start(self, q_now: np.ndarray, tolerance: float) -> Trajectory:
        """The trajectory as executed from the current positions `q_now (n,)` [rad].

        A first sample later than t = 0 gets the current state prepended at t = 0 (at
        rest, so the arm moves there smoothly); a first sample at t = 0 must be within
        `tolerance` [rad] of `q_now`, otherwise TrajectoryError (the arm would jump).
        """
        q_now = np.asarray(q_now, dtype=float)
        if self.times[0] > 0.0:
            v = None
            if self.velocities is not None:
                v = np.vstack([np.zeros_like(q_now), self.velocities])
            return Trajectory(
                self.joint_names,
                np.r_[0.0, self.times],
                np.vstack([q_now, self.positions]),
                v,
                None,
                list(self.segments),
            )
        gap = np.abs(self.positions[0] - q_now)
        if np.any(gap > tolerance):
            j = int(np.argmax(gap))
            raise TrajectoryError(
                f"point 0 at t = 0 puts {self.joint_names[j]} at {self.positions[0, j]:.6g} rad "
                f"but it is at {q_now[j]:.6g} rad (more than {tolerance} rad away): start the "
                "trajectory at the current positions or give point 0 a time > 0"
            )
        return self


def monotone_slopes(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson slopes `(N, n)` [rad/s] for times `t (N,)`, positions `q (N, n)`.

    Interior slopes are the weighted harmonic mean of the neighbouring secants when they
    have the same sign (else 0); the end slopes are 0 (at rest at both ends).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    v = np.zeros_like(q)
    if len(t) < 3:
        return v
    h = np.diff(t)[:, None]
    d = np.diff(q, axis=0) / h
    a, b = d[:-1], d[1:]
    w1 = 2 * h[1:] + h[:-1]
    w2 = h[1:] + 2 * h[:-1]
    same = (a * b) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / a + w2 / b)
    v[1:-1] = np.where(same, harmonic, 0.0)
    return v


def concatenate(parts: list[Trajectory]) -> Trajectory:
    """One trajectory running the parts one after the other, with their segments.

    Every part after the first must start where the previous one ends (within
    JUNCTION_TOLERANCE, else TrajectoryError: a jump cannot be executed); its first
    sample, which repeats the previous end, is dropped. Velocities are kept when any
    part has them (the others' monotone slopes fill in), accelerations only when every
    part has them.
    """
    if not parts:
        raise TrajectoryError("nothing to concatenate")
    first = parts[0]
    for i, p in enumerate(parts[1:], start=1):
        if p.joint_names != first.joint_names:
            raise TrajectoryError("cannot concatenate trajectories of different joints")
        gap = float(np.max(np.abs(p.positions[0] - parts[i - 1].positions[-1])))
        if gap > JUNCTION_TOLERANCE:
            raise TrajectoryError(
                f"trajectory part {i} starts {gap:.3g} rad away from the end of part {i - 1}"
            )
    with_v = any(p.velocities is not None for p in parts)
    with_a = all(p.accelerations is not None for p in parts)
    times, pos, vel, acc, segments = [], [], [], [], []
    offset = 0.0
    for i, p in enumerate(parts):
        k = 0 if i == 0 else 1
        shift = 0.0 if i == 0 else offset - float(p.times[0])
        times.append(p.times[k:] + shift)
        pos.append(p.positions[k:])
        if with_v:
            vel.append(p.point_velocities()[k:])
        if with_a:
            acc.append(p.accelerations[k:])
        segments += [(name, t0 + shift, t1 + shift) for name, t0, t1 in p.segments]
        offset = float(p.times[-1] + shift)
    return Trajectory(
        list(first.joint_names),
        np.concatenate(times),
        np.concatenate(pos),
        np.concatenate(vel) if with_v else None,
        np.concatenate(acc) if with_a else None,
        segments,
    )


def dense_collision_check(
    traj: Trajectory,
    is_valid: Callable[[np.ndarray, str], bool],
    resolution: float,
) -> tuple[float, str] | None:
    """Check the curve (1) at `traj.dense_times(resolution)` (joint steps <= resolution [rad]).

    is_valid(q, segment_name) decides a configuration inside the named segment (so each
    segment can be checked with its own rules). Returns (time [s], segment) of the first
    invalid configuration, or None when every checked configuration is valid.
    """
    times = traj.dense_times(resolution)
    q, _ = traj.sample_many(times)
    for t, qk in zip(times, q, strict=True):
        segment = traj.segment_of(float(t))
        if not is_valid(qk, segment):
            return float(t), segment
    return None
