"""Rotation matrix to quaternion: one matrix (the Python-float path a pose stream takes)
gives the same quaternion as the array path, on random rotations and on the ties and
half-turns where the choice of Shepperd's candidate matters."""

from __future__ import annotations

import numpy as np

from handoff_core.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix


def _rotations() -> np.ndarray:
    rng = np.random.default_rng(7)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    half_turns = [np.diag(d) for d in ([1, -1, -1.0], [-1, 1, -1.0], [-1, -1, 1.0])]
    near_ties = [rpy_to_matrix(np.array(r)) for r in ([np.pi, 0, 0], [0, np.pi, np.pi / 2])]
    return np.concatenate([quat_to_matrix(q), [np.eye(3), *half_turns, *near_ties]])


def test_one_matrix_gives_the_array_paths_quaternion():
    R = _rotations()
    together = matrix_to_quat(R)
    one_by_one = np.array([matrix_to_quat(r) for r in R])
    np.testing.assert_array_equal(one_by_one, together)


def test_one_matrix_round_trips_with_w_not_negative():
    for R in _rotations():
        q = matrix_to_quat(R)
        assert q.shape == (4,) and q[3] >= 0.0
        np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-15)
        np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)


def test_a_list_is_taken_as_a_matrix():
    np.testing.assert_array_equal(matrix_to_quat(np.eye(3).tolist()), [0.0, 0.0, 0.0, 1.0])
