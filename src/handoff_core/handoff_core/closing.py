"""Closing the fingers from a pre-grasp posture until they touch the object (thesis §3.2.3).

Each finger is driven by one motor on its proximal joint, in its closing direction
(`Underactuation.direction`). While nothing is touched the distal joint (if any)
follows at the gripper's coupling ratio; when the proximal link of an under-actuated
finger (`Underactuation.adaptive`, the KG-3's) is stopped by a contact (or its joint
limit) the distal joint goes on closing until it is stopped too or reaches its limit;
a finger whose distal link touches first stops there, and a rigid one (a parallel
jaw's one-joint finger) stops at its first contact. Contacts are found on dense
samples of the link primitives and located by bisection of the last step, so a
finger ends within `tolerance` of the surface without penetrating it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from handoff_core import closing_kernels, kernels
from handoff_core.gripper import GripperModel
from handoff_core.objects import GraspObject
from handoff_core.primitive_samples import primitive_surface_samples
from handoff_core.results import Contact
from handoff_core.transforms import transform_points

PHASE_PROXIMAL, PHASE_DISTAL, PHASE_DONE = 0, 1, 2
CLOSE_CHUNK = 16
"""Most motor steps of a finger checked in one closest-point query (`FingerCloser.close`):
1, then twice as many after each free chunk (a pre-grasp's fingers often touch at once)."""
RETREAT_CHUNKS = (slice(0, 1), slice(1, 6), slice(6, None))
"""The retreat's steps checked in one query each (`FingerCloser.retreat`)."""
PATCH_MIN_SPAN = 0.002
"""Narrowest contact patch [m] given as its corners (`FingerCloser.contacts`)."""


@dataclass(frozen=True)
class ClosingParams:
    """How finely fingers close: a motor `step` [rad] of the proximal joint (`linear_step`
    [m] for a prismatic one), bisected
    `bisections` times at a contact; a link within `tolerance` [m] of the object touches
    it; links are sampled `sample_spacing` [m] apart."""

    step: float = 0.04  # [rad]
    linear_step: float = 0.002  # [m], the motor step of a prismatic finger joint
    bisections: int = 12
    tolerance: float = 0.001  # [m]
    sample_spacing: float = 0.004  # [m]


@dataclass(frozen=True)
class ClosingResult:
    """Closed postures `(K, nj)` [rad], contacts per grasp, max penetration `(K,)` [m]."""

    q: np.ndarray  # (K, nj) [rad]
    contacts: list[list[Contact]]  # per grasp, one per touching link
    penetration: np.ndarray  # (K,) [m]


def _free_steps(
    q: np.ndarray, delta: np.ndarray, lower: np.ndarray, upper: np.ndarray, n: int
) -> list[np.ndarray]:
    """Up to `n` motor steps from q (nj,): q_1 = clip(q + delta), q_2 = clip(q_1 + delta),
    ..., ending before the first that no longer moves (the joint limits)."""
    out, q_last = [], q
    for _ in range(n):
        q_next = np.clip(q_last + delta, lower, upper)
        if (np.abs(q_next - q_last) <= 1e-8 + 1e-5 * np.abs(q_last)).all():  # np.allclose
            break
        out.append(q_next)
        q_last = q_next
    return out


def dense_link_samples(gripper: GripperModel, spacing: float) -> list[np.ndarray]:
    """Surface samples `p_LS (m, 3)` of every link's primitives in its link frame, per link.

    The samplers of `primitive_samples` at `spacing` [m] (a few mm for closing and
    for the receiver's collision check, against the 2-3 cm annealing samples).
    """
    per_link: list[list[np.ndarray]] = [[] for _ in gripper.link_names]
    for shape in gripper.shapes:
        p_S = primitive_surface_samples(shape.kind, shape.size, spacing, shape.mesh)
        p_L = p_S @ shape.X_LS[:3, :3].T + shape.X_LS[:3, 3]
        per_link[gripper.link_names.index(shape.link)].append(p_L)
    return [np.concatenate(p) if p else np.zeros((0, 3)) for p in per_link]


class FingerCloser:
    """Closes a gripper's fingers on an object; built once per gripper."""

    def __init__(self, gripper: GripperModel, params: ClosingParams | None = None) -> None:
        self.gripper = gripper
        self.params = params or ClosingParams()
        self._samples = dense_link_samples(gripper, self.params.sample_spacing)
        ua = gripper.underactuation
        self._proximal = np.asarray(ua.proximal, dtype=int)
        self._distal = np.asarray(ua.distal, dtype=int)
        self._coupling = np.asarray(ua.free_coupling, dtype=float)
        self._adaptive = np.asarray(ua.adaptive, dtype=bool)
        self._direction = np.asarray(ua.direction, dtype=float)
        kinds = [gripper.joints[j].kind for j in self._proximal]
        self._prismatic = [kind == "prismatic" for kind in kinds]
        self._linear_step = self.params.linear_step
        joint_child = {j.name: j.child for j in gripper.joints}
        names = gripper.link_names
        self._proximal_link = [
            names.index(joint_child[gripper.joint_names[j]]) for j in self._proximal
        ]
        self._distal_link = [
            names.index(joint_child[gripper.joint_names[j]]) if j >= 0 else -1 for j in self._distal
        ]
        k = gripper._k
        starts = np.cumsum([0, *(len(p) for p in self._samples)])
        self._pose_table = (  # closing_kernels.blocked_links: link poses, dense samples
            np.ascontiguousarray(k.mono_cols, dtype=np.int64),
            *(
                np.ascontiguousarray(a, dtype=np.float64 if a.dtype.kind == "f" else np.int64)
                for a in kernels.sparse_columns(k.W_pose)
            ),
            starts.astype(np.int64),
            np.ascontiguousarray(np.concatenate(self._samples), dtype=np.float64),
            *_sample_balls(self._samples),
        )

    def _blocked_at(
        self,
        obj: GraspObject,
        X_OG: np.ndarray,
        postures: Sequence[np.ndarray],
        links: Sequence[int],
        table: tuple[np.ndarray, float] | None,
    ) -> np.ndarray:
        """`(len(postures), len(links))` bool: link `links[j]` at finger posture
        `postures[i]` reaches into the object (a sample at a negative distance) or below
        the table top. Compiled (`closing_kernels.blocked_links`) for an object and for
        an object with a hander gripper of primitives; otherwise `_blocked_at_reference`."""
        args = _blocking_args(obj)
        if args is None:
            return self._blocked_at_reference(obj, X_OG, postures, links, table)
        n_O, h = (np.zeros(3), 0.0) if table is None else table
        return closing_kernels.blocked_links(
            np.ascontiguousarray(X_OG, dtype=np.float64),
            np.array(postures, dtype=np.float64).reshape(len(postures), -1),
            np.asarray(links, dtype=np.int64),
            *self._pose_table,
            *args[:7],
            table is not None,
            np.ascontiguousarray(n_O, dtype=np.float64),
            float(h),
            *args[7:],
        )

    def _blocked_at_reference(
        self,
        obj: GraspObject,
        X_OG: np.ndarray,
        postures: Sequence[np.ndarray],
        links: Sequence[int],
        table: tuple[np.ndarray, float] | None,
    ) -> np.ndarray:
        """`_blocked_at` by numpy and the body's `closest_points_near` (any body). One
        closest-point query for all of them: each point's answer is its own, so this is
        the posture-by-posture test at the cost of one call."""
        points, clearance = [], []
        for q in postures:
            X_GL = self.gripper.link_poses(q)
            for link in links:
                p_O = transform_points(X_OG @ X_GL[link], self._samples[link])
                points.append(p_O)
                clearance.append(
                    np.inf if table is None else float(np.min(p_O @ table[0] - table[1]))
                )
        d = obj.closest_points_near(np.concatenate(points), 0.0).distances  # signs only
        starts = np.cumsum([0, *(len(p) for p in points[:-1])])
        inside = np.minimum.reduceat(d, starts) < 0.0
        return (inside | (np.asarray(clearance) < 0.0)).reshape(len(postures), len(links))

    def close(
        self,
        obj: GraspObject,
        X_OG: np.ndarray,
        q_pre: np.ndarray,
        table_O: tuple[np.ndarray, float] | None = None,
    ) -> ClosingResult:
        """Close every finger of K grasps: `X_OG (K, 4, 4)`, `q_pre (K, nj)` [rad].

        `table_O` is the table top as (n_O, h) in O: points with n_O . p < h are inside it.
        """
        X_OG = np.asarray(X_OG, dtype=float).reshape(-1, 4, 4)
        q = np.array(q_pre, dtype=float).reshape(X_OG.shape[0], -1)
        lower, upper = self.gripper.joint_lower, self.gripper.joint_upper
        step = self.params.step
        for k in range(X_OG.shape[0]):
            for f in range(len(self._proximal)):
                jp, jd = self._proximal[f], self._distal[f]
                phase, chunk = PHASE_PROXIMAL, 1
                while phase != PHASE_DONE:
                    delta = np.zeros_like(q[k])
                    s = self._direction[f] * (self._linear_step if self._prismatic[f] else step)
                    if phase == PHASE_PROXIMAL:
                        delta[jp] = s
                        links = (self._proximal_link[f],)
                        if jd >= 0:
                            delta[jd] = self._coupling[f] * s
                            links = (self._proximal_link[f], self._distal_link[f])
                    else:
                        delta[jd] = s
                        links = (self._distal_link[f],)
                    path = _free_steps(q[k], delta, lower, upper, chunk)
                    if not path:  # at the joint limits
                        more = phase == PHASE_PROXIMAL and jd >= 0 and self._adaptive[f]
                        phase, chunk = (PHASE_DISTAL if more else PHASE_DONE), 1
                        continue
                    blocked = np.flatnonzero(
                        self._blocked_at(obj, X_OG[k], path, links, table_O).any(axis=1)
                    )
                    if blocked.size == 0:
                        q[k] = path[-1]
                        chunk = min(2 * chunk, CLOSE_CHUNK)
                        continue
                    if blocked[0] > 0:
                        q[k] = path[blocked[0] - 1]
                    q_new = path[blocked[0]]
                    # Bisect the step: the largest free fraction of it.
                    lo, hi = 0.0, 1.0
                    for _ in range(self.params.bisections):
                        mid = 0.5 * (lo + hi)
                        q_mid = q[k] + mid * (q_new - q[k])
                        if self._blocked_at(obj, X_OG[k], [q_mid], links, table_O).any():
                            hi = mid
                        else:
                            lo = mid
                    q_hit = q[k] + hi * (q_new - q[k])
                    q[k] = q[k] + lo * (q_new - q[k])
                    stopped = self._blocked_at(obj, X_OG[k], [q_hit], links, table_O)[0]
                    hit = [link for link, b in zip(links, stopped, strict=True) if b]
                    if (
                        phase == PHASE_PROXIMAL
                        and hit == [self._proximal_link[f]]
                        and jd >= 0
                        and self._adaptive[f]
                    ):
                        phase, chunk = PHASE_DISTAL, 1
                    else:
                        phase = PHASE_DONE
        contacts, penetration = [], np.zeros(X_OG.shape[0])
        for k in range(X_OG.shape[0]):
            found, penetration[k] = self.contacts(obj, X_OG[k], q[k])
            contacts.append(found)
        return ClosingResult(q=q, contacts=contacts, penetration=penetration)

    def retreat(
        self,
        obj: GraspObject,
        X_OG: np.ndarray,
        q: np.ndarray,
        max_distance: float = 0.02,
        step: float = 0.001,
    ) -> tuple[np.ndarray, float]:
        """Back a penetrating pre-grasp out along its approach axis (-z_G).

        The annealer tests collisions on coarse samples, so a pre-grasp may sink a few
        millimetres into the object between them. Returns the first pose, in `step` [m]
        increments up to `max_distance` [m], whose dense samples are clear of the
        object (within `tolerance`), and the distance moved; (X_OG, inf) if none is.
        """
        X_OG = np.asarray(X_OG, dtype=float)
        z_O = X_OG[:3, 2].copy()
        n = round(max_distance / step) + 1
        for chunk in RETREAT_CHUNKS:  # most pre-grasps are clear where they are
            moves = list(range(n))[chunk]
            if not moves:
                continue
            poses = []
            for i in moves:
                X = X_OG.copy()
                X[:3, 3] = X_OG[:3, 3] - i * step * z_O
                poses.append(X)
            clear = np.flatnonzero(~self._deeper_than_tolerance(obj, poses, q))
            if clear.size:
                return poses[clear[0]], moves[clear[0]] * step
        return np.array(X_OG, dtype=float), float("inf")

    def _touched(self, obj: GraspObject) -> GraspObject:
        """The body whose contacts and penetration count (`contacts`, `_penetrations`):
        `obj` itself (a subclass may take a part of it)."""
        return obj

    def _deeper_than_tolerance(
        self, obj: GraspObject, poses: Sequence[np.ndarray], q: np.ndarray
    ) -> np.ndarray:
        """`(len(poses),)` bool: `_penetrations` > `tolerance`, compiled
        (`closing_kernels.deep_poses`) for a `GraspObject` touched body."""
        touched = self._touched(obj)
        if not isinstance(touched, GraspObject):
            return self._penetrations(obj, poses, q) > self.params.tolerance
        return closing_kernels.deep_poses(
            np.array(poses, dtype=np.float64).reshape(-1, 4, 4),
            np.ascontiguousarray(q, dtype=np.float64),
            *self._pose_table,
            *touched.near_query_args(),
            float(self.params.tolerance),
        )

    def _penetrations(
        self, obj: GraspObject, poses: Sequence[np.ndarray], q: np.ndarray
    ) -> np.ndarray:
        """`(len(poses),)` the deepest penetration [m] (>= 0) of the dense samples into
        the object with the palm at each of `poses` and the fingers at q: `contacts`'
        second value for each, in one closest-point query."""
        X_GL = self.gripper.link_poses(q)
        points = [
            transform_points(X @ X_GL[link], p_L)
            for X in poses
            for link, p_L in enumerate(self._samples)
            if p_L.shape[0]
        ]
        d = self._touched(obj).closest_points_near(np.concatenate(points), 0.0).distances
        return np.maximum(0.0, -d.reshape(len(poses), -1).min(axis=1))

    def contacts(
        self, obj: GraspObject, X_OG: np.ndarray, q: np.ndarray
    ) -> tuple[list[Contact], float]:
        """Links within `tolerance` of the object: one contact each, and the max penetration [m].

        The contact point is the object surface point closest to the link; its normal is
        the inward surface normal (the direction the link pushes). With the gripper's
        `patch_contacts`, a link whose samples touch over a patch wider than
        `PATCH_MIN_SPAN` gives the patch's extreme points along its two principal axes
        instead (up to four contacts, each with its own normal).
        """
        obj = self._touched(obj)
        X_GL = self.gripper.link_poses(q)
        found: list[Contact] = []
        deepest = 0.0
        for link, p_L in enumerate(self._samples):
            if p_L.shape[0] == 0:
                continue
            p_O = transform_points(X_OG @ X_GL[link], p_L)
            closest = obj.closest_points_near(p_O, self.params.tolerance)
            i = int(np.argmin(closest.distances))
            d = float(closest.distances[i])
            deepest = max(deepest, -d)
            if d <= self.params.tolerance and self.gripper.patch_contacts:
                touching = closest.distances <= self.params.tolerance
                found += _patch_contacts(
                    closest.points[touching],
                    closest.normals[touching],
                    closest.points[i],
                    -closest.normals[i],
                    self.gripper.link_names[link],
                )
            elif d <= self.params.tolerance:
                found.append(
                    Contact(
                        p_OC=closest.points[i].copy(),
                        n_OC=-closest.normals[i],
                        link=self.gripper.link_names[link],
                    )
                )
        return found, deepest


def _sample_balls(samples: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per link, a ball around its samples `(m, 3)`: centres `(nl, 3)` (the box's middle)
    and radii `(nl,)` [m] grown by `kernels.SPHERE_SLACK` (0 without samples)."""
    centre, radius = np.zeros((len(samples), 3)), np.zeros(len(samples))
    for i, p in enumerate(samples):
        if len(p):
            centre[i] = 0.5 * (p.min(axis=0) + p.max(axis=0))
            radius[i] = np.linalg.norm(p - centre[i], axis=1).max() + kernels.SPHERE_SLACK
    return centre, radius


_NO_PRIMITIVES = (
    np.zeros((0, 4, 4)), np.zeros((0, 3)), np.zeros(0, dtype=np.bool_), np.zeros(3), 0.0,
)  # fmt: skip
"""No hander primitives: `closing_kernels.blocked_links`' last three arguments."""


def _blocking_args(obj) -> tuple | None:
    """The body's arguments of `closing_kernels.blocked_links` (its object's
    `near_query_args`, then the hander's primitives): a `GraspObject`, or an
    `obstacles.ObjectWithObstacle` whose hander gripper has primitives only; else None."""
    from handoff_core.obstacles import ObjectWithObstacle  # it imports this module

    if isinstance(obj, GraspObject):
        return (*obj.near_query_args(), *_NO_PRIMITIVES)
    if isinstance(obj, ObjectWithObstacle) and isinstance(obj.obj, GraspObject):
        primitives = obj.hander.primitive_arrays()
        if primitives is not None:
            return (*obj.obj.near_query_args(), *primitives)
    return None


def _patch_contacts(
    points: np.ndarray, normals: np.ndarray, p0: np.ndarray, n0: np.ndarray, link: str
) -> list[Contact]:
    """The extreme points of a contact patch `points (m, 3)` along its two principal
    axes (normals: the object's outward ones there), or the single (p0, n0) when the
    patch is narrower than `PATCH_MIN_SPAN`."""
    if len(points) >= 3:
        centred = points - points.mean(axis=0)
        _, _, axes = np.linalg.svd(centred, full_matrices=False)
        along = centred @ axes[:2].T  # (m, 2) in the patch plane
        if np.ptp(along[:, 0]) >= PATCH_MIN_SPAN:
            picks = [int(np.argmin(along[:, 0])), int(np.argmax(along[:, 0]))]
            if np.ptp(along[:, 1]) >= PATCH_MIN_SPAN:
                picks += [int(np.argmin(along[:, 1])), int(np.argmax(along[:, 1]))]
            picks = list(dict.fromkeys(picks))
            return [Contact(p_OC=points[k].copy(), n_OC=-normals[k], link=link) for k in picks]
    return [Contact(p_OC=p0.copy(), n_OC=n0.copy(), link=link)]
