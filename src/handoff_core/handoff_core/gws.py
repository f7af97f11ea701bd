"""Grasp wrench space quality: Ferrari-Canny epsilon (L1) and GWS volume (§2.1.1.1, §3.2.3).

Each contact is a point contact with Coulomb friction (coefficient mu). Its friction
cone is approximated by `cone_edges` forces f_ij = n_i + mu (cos θ_j t1_i + sin θ_j t2_i),
θ_j = 2πj/m, with n_i the unit inward contact normal: every edge has a unit normal
component, so the hull of all edge wrenches is the set of wrenches reachable with a
total normal force of at most 1 N (the Ferrari-Canny L1 grasp). The wrench of a force
f at p_OC is w = [f; (p_OC - p_OCenter) x f / torque_scale], torque_scale the object's
characteristic length [m], which makes the torque part commensurate with the force.

GWS = convex hull of all edge wrenches in R^6. epsilon is the radius of the largest
origin-centred ball inside it (0 if the origin is not strictly inside), the magnitude
of the weakest disturbance wrench the grasp resists per newton of total normal force;
volume is its 6D volume. The thesis ranks the top-K grasps by epsilon + volume.

A load wrench w_L the contacts must apply (the object's weight: `weight_load`) is held
with a total normal force of at least F_L = 1 / lambda*, lambda* the largest lambda with
lambda w_L inside the GWS: over the facets a_k . x + b_k <= 0, lambda* = min over
a_k . w_L > 0 of -b_k / (a_k . w_L). `hold_force` is the largest F_L of the loads [N]
(inf without force closure), which a gripper holds when it is at most its grip force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GwsParams:
    """mu: Coulomb friction coefficient [-]; cone_edges: edges per friction cone;
    torque_scale: characteristic length [m] used when `grasp_quality` is not given one."""

    mu: float = 0.5
    cone_edges: int = 8
    torque_scale: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mu) and self.mu >= 0):
            raise ValueError(f"mu must be finite and >= 0, got {self.mu!r}")
        if isinstance(self.cone_edges, bool) or not isinstance(self.cone_edges, int | np.integer):
            raise ValueError(f"cone_edges must be an integer, got {self.cone_edges!r}")
        if self.cone_edges < 3:
            raise ValueError(f"cone_edges must be >= 3, got {self.cone_edges}")
        if self.torque_scale is not None:
            _check_scale(self.torque_scale)


@dataclass(frozen=True)
class GwsQuality:
    """epsilon: Ferrari-Canny L1 quality [-, wrench units per N]; volume: GWS 6D volume;
    hold_force: the total normal force [N] the contacts need to apply every load given
    to `grasp_quality` (0 without loads, inf when they cannot)."""

    epsilon: float
    volume: float
    hold_force: float = 0.0


def grasp_quality(
    p_OC: np.ndarray,
    n_OC: np.ndarray,
    params: GwsParams | None = None,
    torque_scale: float | None = None,
    p_OCenter: np.ndarray | None = None,
    loads: np.ndarray | None = None,
) -> GwsQuality:
    """epsilon and volume of the grasp wrench space of contacts `p_OC (n, 3)` [m].

    `params` defaults to `GwsParams()`. `n_OC (n, 3)` are the inward contact normals
    (the direction of the normal force on the object; normalised here). `torque_scale`
    [m] (else `params.torque_scale`) divides the torques; `p_OCenter (3,)` is the torque
    origin, default O's origin. Degenerate grasps (too few contacts, wrenches not
    spanning R^6, qhull failure) give zeros. `loads (L, 6)`: wrenches [N, N m /
    torque_scale] about `p_OCenter` the contacts must apply; their `hold_force`.
    Raises ValueError for malformed input.
    """
    params = GwsParams() if params is None else params
    p = np.asarray(p_OC, dtype=float)
    n = np.asarray(n_OC, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        raise ValueError(f"p_OC and n_OC must both be (n, 3), got {p.shape} and {n.shape}")
    if not (np.isfinite(p).all() and np.isfinite(n).all()):
        raise ValueError("p_OC and n_OC must be finite")
    norms = np.linalg.norm(n, axis=1)
    if (norms < 1e-9).any():
        raise ValueError("contact normals n_OC must be non-zero")
    scale = torque_scale if torque_scale is not None else params.torque_scale
    if scale is None:
        raise ValueError("torque_scale must be given (the object's characteristic length [m])")
    _check_scale(scale)
    center = np.zeros(3) if p_OCenter is None else np.asarray(p_OCenter, dtype=float)
    if center.shape != (3,) or not np.isfinite(center).all():
        raise ValueError(f"p_OCenter must be a finite (3,) point, got {center.shape}")
    loads = np.zeros((0, 6)) if loads is None else np.atleast_2d(np.asarray(loads, dtype=float))
    if loads.ndim != 2 or loads.shape[1] != 6 or not np.isfinite(loads).all():
        raise ValueError(f"loads must be finite (L, 6) wrenches, got shape {loads.shape}")
    if len(p) == 0:
        return GwsQuality(0.0, 0.0, np.inf if len(loads) else 0.0)
    wrenches = contact_wrenches(p - center, n / norms[:, None], params.mu, params.cone_edges, scale)
    return _hull_quality(wrenches, loads)


def contact_wrenches(
    p_CenterC: np.ndarray, n_C: np.ndarray, mu: float, cone_edges: int, torque_scale: float
) -> np.ndarray:
    """Edge wrenches `(n * cone_edges, 6)` of friction cones at contacts relative to the centre.

    The tangent basis of each cone is built from the grasp itself (not from fixed axes)
    so that rotating the whole grasp rotates the edges with it and leaves the quality
    unchanged.
    """
    t1, t2 = _tangent_basis(p_CenterC, n_C)
    theta = 2 * np.pi * np.arange(cone_edges) / cone_edges
    f = n_C[:, None] + mu * (
        np.cos(theta)[None, :, None] * t1[:, None] + np.sin(theta)[None, :, None] * t2[:, None]
    )  # (n, m, 3)
    tau = np.cross(np.broadcast_to(p_CenterC[:, None], f.shape), f) / torque_scale
    return np.concatenate([f, tau], axis=2).reshape(-1, 6)


def _tangent_basis(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (t1, t2) per contact, t1 x t2 = n, equivariant under rotations.

    t1 is the tangential part of the first reference direction that is clearly not
    parallel to n: the lever arm p_i, the offset from the contacts' mean, the offset to
    the next contact, the next contact's normal; a fixed axis only if all are parallel.
    """
    refs = [p, p - p.mean(axis=0), np.roll(p, -1, axis=0) - p, np.roll(n, -1, axis=0)]
    t1 = np.zeros_like(n)
    chosen = np.zeros(len(n), dtype=bool)
    for r in refs:
        tangential = r - np.einsum("ij,ij->i", r, n)[:, None] * n
        length = np.linalg.norm(tangential, axis=1)
        # "clearly": at least 0.1 of the reference's own length, so ties cannot flip
        ok = ~chosen & (length > 0.1 * np.linalg.norm(r, axis=1)) & (length > 1e-12)
        t1[ok] = tangential[ok] / length[ok, None]
        chosen |= ok
    if not chosen.all():
        axis = np.eye(3)[np.argmin(np.abs(n[~chosen]), axis=1)]
        tangential = axis - np.einsum("ij,ij->i", axis, n[~chosen])[:, None] * n[~chosen]
        t1[~chosen] = tangential / np.linalg.norm(tangential, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _hull_quality(w: np.ndarray, loads: np.ndarray) -> GwsQuality:
    """epsilon, volume and hold force of conv(w) for wrenches `w (k, 6)` and `loads (L, 6)`;
    zeros (hold force inf) if it is not 6D."""
    from scipy.spatial import QhullError  # here: importing scipy takes 0.3 s

    degenerate = GwsQuality(0.0, 0.0, np.inf if len(loads) else 0.0)
    if len(w) < 7:
        return degenerate
    spread = np.linalg.svd(w - w.mean(axis=0), compute_uv=False)
    if spread[-1] <= 1e-9 * max(spread[0], 1e-300):
        return degenerate
    try:
        hull = convex_hull(w)
    except (QhullError, ValueError):
        return degenerate
    # facets: normal . x + offset <= 0 inside, unit normals, so -offset = origin distance
    distance = -hull.equations[:, -1].max()
    epsilon = float(distance) if distance > 1e-12 else 0.0
    return GwsQuality(epsilon, float(hull.volume), _hold_force(hull.equations, loads, epsilon))


def convex_hull(w: np.ndarray):
    """scipy's ConvexHull of the wrenches `w (k, 6)`: qhull without pre-merging ("Q0"),
    and on the precision error that may then raise (concave or flipped facets, as two
    patches of contacts with one normal each give) with its default merging ("Qx" in
    6-D). On a grasp's wrenches the first is about 3x faster, with the same facets where
    it succeeds (epsilon and volume within 1e-12 relative on 343 hulls of six objects'
    plans; 77 others fell back)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return ConvexHull(w, qhull_options="Q0")
    except QhullError:
        return ConvexHull(w)


def _hold_force(equations: np.ndarray, loads: np.ndarray, epsilon: float) -> float:
    """max over the loads of 1 / lambda* (module docstring) [N]; inf without force closure."""
    if len(loads) == 0:
        return 0.0
    if epsilon <= 0.0:
        return np.inf
    a, b = equations[:, :-1], equations[:, -1]
    worst = 0.0
    for w_L in loads:
        along = a @ w_L
        out = along > 0.0
        if out.any():  # the force needed is w_L's extent relative to the hull's
            worst = max(worst, float(np.max(along[out] / -b[out])))
    return worst


def _check_scale(scale: float) -> None:
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"torque_scale must be a positive length [m], got {scale!r}")
