"""The straight approach from the pre-grasp to the grasp: IK-interpolated Cartesian steps.

The pre-grasp X_BP is the grasp X_BG moved back by the approach distance d along the
palm's approach axis (+z_G points out of the palm towards the object):

    X_BP = X_BG Tz(-d).

Between two palm poses the path interpolates the position linearly and the rotation
along the geodesic (X(s) = X_0 exp(s log(X_0^-1 X_1)), s in [0, 1]); every step of at
most `step` [m] (and `rotation_step` [rad]) is solved by IK seeded with the previous
step. A joint change larger than `max_joint_step` [rad] halves the step (up to
MAX_REFINE times); a jump that persists (a branch switch near a singularity) fails the
approach instead of producing a non-straight motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from handoff_core.arm import ArmModel

MAX_REFINE = 4
"""A Cartesian step whose joint change is too large is halved up to this many times."""


def pre_grasp_pose(X_BG: np.ndarray, distance: float) -> np.ndarray:
    """X_BP: the grasp pose moved back `distance` [m] along the palm's -z axis."""
    T = np.eye(4)
    T[2, 3] = -float(distance)
    return np.asarray(X_BG, dtype=float) @ T


def interpolate_pose(X_0: np.ndarray, X_1: np.ndarray, s: float) -> np.ndarray:
    """Pose at fraction s in [0, 1] of the way from X_0 to X_1 (position and rotation decoupled).

    Position linear, rotation along the SO(3) geodesic (so a pure translation stays a
    straight line at constant orientation).
    """
    R0, R1 = X_0[:3, :3], X_1[:3, :3]
    X = np.eye(4)
    X[:3, :3] = R0 @ pin.exp3(s * pin.log3(R0.T @ R1))
    X[:3, 3] = (1.0 - s) * X_0[:3, 3] + s * X_1[:3, 3]
    return X


@dataclass(frozen=True)
class CartesianPath:
    """Joint waypoints q (M, n) [rad] of a Cartesian segment, or why there are none."""

    success: bool
    q: np.ndarray
    poses: np.ndarray
    reason: str


def cartesian_path(
    arm: ArmModel,
    q_start: np.ndarray,
    X_BG_goal: np.ndarray,
    *,
    step: float = 0.005,
    rotation_step: float = 0.05,
    max_joint_step: float = 0.1,
) -> CartesianPath:
    """Joint path moving the palm from fk(q_start) to X_BG_goal along a Cartesian line.

    step [m], rotation_step [rad]: largest pose change between waypoints;
    max_joint_step [rad]: largest accepted joint change between waypoints (L-inf).
    """
    q_start = np.asarray(q_start, dtype=float)
    X_0 = arm.fk(q_start)
    X_1 = np.asarray(X_BG_goal, dtype=float)
    dist = float(np.linalg.norm(X_1[:3, 3] - X_0[:3, 3]))
    angle = float(np.linalg.norm(pin.log3(X_0[:3, :3].T @ X_1[:3, :3])))
    # 1e-9 of a segment: a goal 1 ulp off (a Pose message's round trip) keeps the count,
    # which a lift of exactly 20 steps would otherwise make 20 or 21
    n = max(1, int(np.ceil(max(dist / step, angle / rotation_step) - 1e-9)))
    qs = [q_start]
    poses = [X_0]
    s_prev = 0.0
    for k in range(1, n + 1):
        ok, reason = _advance(arm, X_0, X_1, s_prev, k / n, qs, poses, max_joint_step, 0)
        if not ok:
            return CartesianPath(
                False,
                np.array(qs),
                np.array(poses),
                f"{reason} at step {k}/{n} of the {dist:.3f} m Cartesian segment",
            )
        s_prev = k / n
    return CartesianPath(True, np.array(qs), np.array(poses), "")


def _advance(
    arm: ArmModel,
    X_0: np.ndarray,
    X_1: np.ndarray,
    s_0: float,
    s_1: float,
    qs: list[np.ndarray],
    poses: list[np.ndarray],
    max_joint_step: float,
    depth: int,
) -> tuple[bool, str]:
    """Append the IK solution at fraction s_1, halving the step (up to MAX_REFINE times)
    while the joint change exceeds max_joint_step: a fast but continuous joint motion
    passes, a jump that does not shrink with the step (a branch switch) fails."""
    X = interpolate_pose(X_0, X_1, s_1)
    result = arm.ik(X, q_seed=qs[-1], restarts=0)
    jump = float(np.max(np.abs(result.q - qs[-1]))) if result.success else np.inf
    if result.success and jump <= max_joint_step:
        qs.append(result.q)
        poses.append(X)
        return True, ""
    if depth < MAX_REFINE:
        s_mid = 0.5 * (s_0 + s_1)
        ok, reason = _advance(arm, X_0, X_1, s_0, s_mid, qs, poses, max_joint_step, depth + 1)
        if not ok:
            return ok, reason
        return _advance(arm, X_0, X_1, s_mid, s_1, qs, poses, max_joint_step, depth + 1)
    if not result.success:
        return False, f"no IK ({result.reason})"
    return False, (
        f"joint jump of {jump:.3f} rad (limit {max_joint_step} rad per step even at "
        f"1/{2**MAX_REFINE} of it: a branch switch near a singularity or a joint limit)"
    )
