"""The hander gripper, closed on the object, as the receiver's obstacle (thesis §3.3).

While the receiving grasps are synthesized the object is held by the hander: its
gripper at its grasp (palm pose X_OGh, closed fingers q_h) is fixed geometry in the
object frame O that the receiving gripper must avoid, and a body that stops the
receiver's fingers when they close.

- `HanderObstacle`: that geometry, with its virtual contacts (eq 3.7), approach axis
  (eq 3.8), surface samples, primitive poses and a bounding sphere for fast
  "within a clearance" tests, and the exact signed distance.
- `ObjectWithObstacle`: the object and the hander gripper as one body (the signed
  distance to their union) for closing the receiver's fingers.
- `ReceiverCloser`: a `FingerCloser` whose fingers that union blocks, but whose
  contacts (and penetration) are taken on the object alone.

Frames: O object, G a palm frame, S a collision primitive. Lengths in metres.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from handoff_core.closing import FingerCloser
from handoff_core.gripper import GripperModel
from handoff_core.objects import ClosestPoints, GraspObject
from handoff_core.transforms import transform_points


class HanderObstacle:
    """The hander gripper closed on the object at its grasp: fixed geometry in O.

    `X_OG` (4, 4) its palm pose, `q` (nj,) its closed finger joints [rad], `q_release`
    (nj,) the posture it opens to when it lets go (default `q`: not known).
    Precomputes its virtual contacts `p_OC` (eq 3.7), approach axis `g_O`
    (eq 3.8), surface samples `samples_O`, primitive poses `X_OS` and a bounding
    sphere (`center_O`, `radius` [m]).
    """

    def __init__(
        self,
        gripper: GripperModel,
        X_OG: np.ndarray,
        q: np.ndarray,
        q_release: np.ndarray | None = None,
    ) -> None:
        self.gripper, self.X_OG, self.q = gripper, X_OG, q
        self.q_release = q if q_release is None else np.asarray(q_release, dtype=float)
        self.X_GO = np.linalg.inv(X_OG)
        p_GC, _ = gripper.virtual_contacts(q)
        self.p_OC = transform_points(X_OG, p_GC)
        self.g_O = X_OG[:3, 2].copy()
        self.samples_O = transform_points(X_OG, gripper.surface_points(q))
        self.X_OS = gripper.placed_shape_poses(X_OG[None], q[None])  # (1, S, 4, 4)
        hull_O = transform_points(X_OG, gripper.convex_hull_points(q))
        lo, hi = hull_O.min(axis=0), hull_O.max(axis=0)
        self.center_O = 0.5 * (lo + hi)
        self.radius = float(np.linalg.norm(hull_O - self.center_O, axis=1).max())

    def primitive_arrays(self) -> tuple | None:
        """Its primitives in O for the compiled closing (`closing_kernels`): poses X_OS
        `(S, 4, 4)`, half sizes `(S, 3)` (a cylinder's (r, r, L / 2)), whether each is a
        cylinder `(S,)`, and a ball (centre `(3,)`, radius [m]) holding every primitive's
        half-diagonal ball; None when it has mesh primitives (the numpy path serves).
        Built on first use and kept (the closing asks for them at every finger step);
        the arrays are shared, not to be written."""
        return self._primitive_arrays

    @cached_property
    def _primitive_arrays(self) -> tuple | None:
        prims = self.gripper.primitives
        if prims.mesh_idx.size:
            return None
        is_cyl = np.zeros(len(prims.shape_link), dtype=np.bool_)
        is_cyl[prims.cyl_idx] = True
        X_OS = np.ascontiguousarray(self.X_OS[0], dtype=np.float64)
        half = np.ascontiguousarray(prims.half, dtype=np.float64)
        reach = np.linalg.norm(X_OS[:, :3, 3] - self.center_O, axis=1) + np.linalg.norm(
            half, axis=1
        )
        return X_OS, half, is_cyl, self.center_O.astype(np.float64), float(reach.max()) + 1e-9

    def _in_ball(self, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """`(M,)` bool: points within `clearance` [m] of the bounding sphere."""
        d = p_O - self.center_O
        return np.einsum("ij,ij->i", d, d) < (self.radius + clearance) ** 2

    def near_points(self, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """`(M,)` bool: points `p_O (M, 3)` within `clearance` [m] of the hander (conservative)."""
        p_O = np.asarray(p_O, dtype=float).reshape(-1, 3)
        out = np.zeros(p_O.shape[0], dtype=bool)
        ball = self._in_ball(p_O, clearance)
        if ball.any():
            out[ball] = self.gripper.primitives.near(self.X_OS, p_O[ball], clearance)[0]
        return out

    def near_indices(self, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """Indices of points `p_O (M, 3)` within `clearance` [m] of the hander (conservative)."""
        ball = np.flatnonzero(self._in_ball(p_O, clearance))
        if ball.size == 0:
            return ball
        return ball[self.gripper.primitives.near(self.X_OS, p_O[ball], clearance)[0]]

    def signed_distance(self, p_O: np.ndarray) -> np.ndarray:
        """Exact signed distance [m] of `p_O (M, 3)` to the hander gripper (< 0 inside)."""
        p_G = transform_points(self.X_GO, np.asarray(p_O, dtype=float).reshape(-1, 3))
        return self.gripper.signed_distance(self.q, p_G)


class ObjectWithObstacle:
    """The object and the hander gripper as one body for blocking the receiver's fingers.

    `closest_points` returns the object's closest points and normals with the
    signed distance to the union: min(object, hander gripper). The hander term
    is exact wherever it is below `near` [m] (it is evaluated only there), so
    signs and all distances <= `near` are exact, larger ones may be over-
    estimated. `FingerCloser` only needs the sign to stop a finger;
    `ReceiverCloser` takes contacts on the object alone.
    """

    def __init__(self, obj: GraspObject, hander: HanderObstacle, near: float = 0.01) -> None:
        self.obj, self.hander, self.near = obj, hander, near

    def __getattr__(self, name: str):
        if name == "obj":  # not set yet (copy, unpickling): do not recurse
            raise AttributeError(name)
        return getattr(self.obj, name)

    def closest_points(self, p_OQ: np.ndarray) -> ClosestPoints:
        """The object's closest points and normals; distances to the union (see class doc)."""
        return self._with_hander(p_OQ, self.obj.closest_points(p_OQ))

    def closest_points_near(self, p_OQ: np.ndarray, within: float) -> ClosestPoints:
        """`closest_points` with the object's part exact where it is at most `within` [m]
        (`GraspObject.closest_points_near`; elsewhere a lower bound above `within`)."""
        return self._with_hander(p_OQ, self.obj.closest_points_near(p_OQ, within))

    def _with_hander(self, p_OQ: np.ndarray, cp: ClosestPoints) -> ClosestPoints:
        """The object's answer `cp` with its distances lowered to the hander's, near it."""
        flat = np.asarray(p_OQ, dtype=float).reshape(-1, 3)
        d = cp.distances.reshape(-1).copy()
        close = self.hander.near_points(flat, self.near)
        if close.any():
            d[close] = np.minimum(d[close], self.hander.signed_distance(flat[close]))
        return ClosestPoints(cp.points, cp.normals, d.reshape(cp.distances.shape))


class ReceiverCloser(FingerCloser):
    """`FingerCloser` whose fingers are blocked by an `ObjectWithObstacle` but touch the object.

    Closing stops a link at the first contact with the object or the hander
    gripper; the reported contacts (and penetration) are those with the object.
    """

    def _touched(self, obj):
        """The union's object for a union (contacts and penetration on the object alone)."""
        return obj.obj if isinstance(obj, ObjectWithObstacle) else obj
