"""The one-at-a-time paths the simulator takes at every physics step give the bits of the
batched ones: `quat_to_matrix` of one quaternion, `Trajectory.sample` at one time."""

from __future__ import annotations

import numpy as np

from handoff_core.motion.trajectory import Trajectory
from handoff_core.transforms import quat_to_matrix


def test_one_quaternion_is_the_batched_rotation_bit_for_bit():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(20_000, 4))
    q[:10_000] /= np.linalg.norm(q[:10_000], axis=1, keepdims=True)  # unit and not
    q[0], q[1] = [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, -3.0]
    batched = quat_to_matrix(q)
    one = np.array([quat_to_matrix(qi) for qi in q])
    assert one.shape == (20_000, 3, 3)
    assert np.array_equal(one, batched)
    assert np.array_equal(quat_to_matrix(q[2].tolist()), batched[2])  # a list too


def _trajectory(rng: np.random.Generator, n_points: int, velocities: bool) -> Trajectory:
    times = np.cumsum(rng.uniform(0.05, 0.7, n_points)) - 0.05
    q = rng.uniform(-2.0, 2.0, (n_points, 6))
    v = rng.uniform(-1.0, 1.0, (n_points, 6)) if velocities else None
    return Trajectory([f"j{i}" for i in range(6)], times, q, v)


def test_one_time_is_the_batched_sample_bit_for_bit():
    rng = np.random.default_rng(3)
    for n_points, velocities in ((1, False), (2, True), (7, False), (40, True)):
        traj = _trajectory(rng, n_points, velocities)
        t0, t1 = traj.times[0], traj.times[-1]
        t = np.concatenate(
            [traj.times, rng.uniform(t0 - 0.5, t1 + 0.5, 300), [t0 - 1e-12, t1 + 1e-12]]
        )
        pos, vel = traj.sample_many(t)
        for k, tk in enumerate(t):
            q_k, v_k = traj.sample(tk)
            assert np.array_equal(q_k, pos[k]) and np.array_equal(v_k, vel[k]), (n_points, tk)
