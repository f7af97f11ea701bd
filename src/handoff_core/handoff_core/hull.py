"""Convex-hull intersection of two grippers at their final poses (thesis §3.3.2).

The thesis penalizes a grasp pair whose grippers' convex hulls intersect: the
hulls enclose the fingers' sweep between open and closed better than the
links do, so intersecting hulls make a collision on the approach of the
receiver or the retreat of the hander likely. Each gripper's hull is the
convex hull of the vertices of its link primitives at its final joint
positions q (`GripperModel.convex_hull_points(q)`, expressed in its palm frame
G), posed in the object frame O by `X_OG`. The hull is built once per
(gripper, q) with coal (qhull) and cached; the intersection test and the
signed distance between two hulls are coal's GJK / EPA.

Lengths in metres.
"""

from __future__ import annotations

from collections import OrderedDict

import coal
import numpy as np

from handoff_core.errors import GripperError
from handoff_core.gripper import GripperModel

_CACHE_SIZE = 64
# (id(gripper), q bytes) -> (gripper, hull); holding the gripper keeps its id unique.
_cache: OrderedDict[tuple[int, bytes], tuple[GripperModel, coal.ConvexBase]] = OrderedDict()


def convex_hull(points: np.ndarray) -> coal.ConvexBase:
    """The coal convex hull of `points (K, 3)` [m] (K >= 4, not all coplanar)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if p.shape[0] < 4 or not np.all(np.isfinite(p)):
        raise GripperError(f"a convex hull needs >= 4 finite points, got {p.shape[0]}")
    vertices = coal.StdVec_Vec3s()
    vertices.extend(list(p))
    return coal.ConvexBase.convexHull(vertices, False, "")


def gripper_hull(gripper: GripperModel, q: np.ndarray) -> coal.ConvexBase:
    """The convex hull of `gripper` at joint positions `q (nj,)` [rad], in its palm frame G.

    Cached per (gripper object, q) so a hander grasp's hull is built once for
    all the receiver pairs it is tested against.
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    key = (id(gripper), q.tobytes())
    hit = _cache.get(key)
    if hit is not None and hit[0] is gripper:
        _cache.move_to_end(key)
        return hit[1]
    hull = convex_hull(gripper.convex_hull_points(q))
    _cache[key] = (gripper, hull)
    if len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return hull


def _transform(X_OG: np.ndarray) -> coal.Transform3s:
    X = np.asarray(X_OG, dtype=float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise GripperError(f"gripper pose must be a finite 4x4 matrix, got shape {X.shape}")
    return coal.Transform3s(X[:3, :3].copy(), X[:3, 3].copy())


GripperAt = tuple[GripperModel, np.ndarray, np.ndarray]
"""A gripper at its final pose: (model, palm pose X_OG (4, 4) in O, finger joints q (nj,) [rad])."""


def _posed_hull(at: GripperAt) -> tuple[coal.ConvexBase, coal.Transform3s]:
    gripper, X_OG, q = at
    return gripper_hull(gripper, q), _transform(X_OG)


def hull_signed_distance(a: GripperAt, b: GripperAt) -> float:
    """Signed distance [m] between the convex hulls of grippers `a` and `b`, < 0 when they overlap.

    Positive values are the GJK separation distance, negative ones minus the EPA
    penetration depth.
    """
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    result = coal.DistanceResult()
    return float(coal.distance(*_posed_hull(a), *_posed_hull(b), request, result))


def hulls_intersect(a: GripperAt, b: GripperAt) -> bool:
    """§3.3.2: do the convex hulls of grippers `a` and `b` at their final poses intersect?

    Touching hulls count as intersecting.
    """
    request = coal.CollisionRequest()
    result = coal.CollisionResult()
    coal.collide(*_posed_hull(a), *_posed_hull(b), request, result)
    return bool(result.isCollision())
