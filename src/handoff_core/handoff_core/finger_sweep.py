"""A hand's fingers sweeping from one posture to another, and how near they come to a
second hand.

Before the receiver moves in, the executive checks that the receiver's fingers, closing
from their pre-shape, and the hander's, opening to let go, keep `sweep_padding` from the
other arm and hand (`execution.choice.GraspChecks.sweep_conflict`, with coal). The
receiver planner makes the same check between the two grippers, from dense surface
samples of the sweeping fingers against the other gripper's primitives, so that the
receivers it returns are ones the executive can close (§3.3.2: no collision "in the
grasping state, the approaching of the receiving manipulator, or on the retracting of
the hander manipulator").

Frames: O object, G palm, L link. Lengths in metres, joints in radians (or metres).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from handoff_core.gripper import GripperModel
from handoff_core.obstacles import HanderObstacle
from handoff_core.transforms import transform_points


def sweep_postures(q_from: np.ndarray, q_to: np.ndarray, samples: int) -> list[np.ndarray]:
    """`samples` finger postures from q_from to q_to (both included) along the path the
    simulated fingers take: every joint moves at the same speed limit and stops when it
    arrives, q(s) = q_from + clip(q_to - q_from, -s, s) for s in [0, max |q_to - q_from|].
    """
    a, b = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    d = b - a
    return [a + np.clip(d, -s, s) for s in np.linspace(0.0, float(np.max(np.abs(d))), samples)]


def sweep_gap(
    gripper: GripperModel,
    X_OG: np.ndarray,
    link_samples_L: Sequence[np.ndarray],
    postures: Sequence[np.ndarray],
    other: HanderObstacle,
    limit: float,
) -> float:
    """Least distance [m] between `gripper`'s fingers and `other` along a sweep.

    `gripper`'s palm at X_OG (4, 4) in O, its fingers at each of `postures` (nj,) in
    turn; `link_samples_L`: surface samples `(m, 3)` of each of its links in the link
    frame (`closing.dense_link_samples`), the palm's left out (it does not move); `other`:
    the second gripper, fixed in O. Distances are signed (< 0: a finger inside `other`)
    and computed exactly only below `limit` [m]: the result is `limit` when no sample
    comes nearer. The samples' spacing bounds the error.
    """
    palm = gripper.link_names.index(gripper.palm_link)
    fingers = [i for i, p in enumerate(link_samples_L) if i != palm and len(p)]
    gap = float(limit)
    for q in postures:
        X_GL = gripper.link_poses(np.asarray(q, dtype=float))
        p_O = np.concatenate([transform_points(X_OG @ X_GL[i], link_samples_L[i]) for i in fingers])
        near = other.near_indices(p_O, limit)
        if near.size:
            gap = min(gap, float(other.signed_distance(p_O[near]).min()))
    return gap
