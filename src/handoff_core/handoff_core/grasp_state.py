"""Annealing state s in [-1, 1]^D <-> grasp (palm pose X_OG, eigengrasp amplitudes a).

D = 6 + ne. The thesis (§3.6) searches 3 translations, 3 rotations and the
eigengrasp amplitudes; here the six pose variables are an *approach*
parametrization around the object, so that nearly every state has the palm
facing the object from outside:

| s | meaning | map |
|---|---|---|
| s0 | azimuth phi of the approach | phi = pi s0 (periodic) |
| s1 | elevation, as cos(theta) | u_z = s1 (equal-area: uniform s covers the sphere uniformly) |
| s2 | roll psi about the approach axis | psi = pi s2 (periodic) |
| s3 | standoff delta of the palm from the object | delta = lerp(-inset, reach, (s3 + 1) / 2) [m] |
| s4, s5 | lateral offsets along palm x and y | o = s h(x_G) lateral_scale [m] |
| s6.. | eigengrasp amplitudes | a = (s + 1) / 2 in [0, 1] |

u = (sin theta cos phi, sin theta sin phi, cos theta) is the direction from
the object centre O towards the palm. The palm z axis is -u (approach towards
O); x_G = cos psi e_phi + sin psi e_theta, y_G = z_G x x_G, with e_phi, e_theta
the spherical unit vectors at u (so x_G x y_G = z_G). The palm origin is

    p_OG = (h(u) + delta) u + o_x x_G + o_y y_G,

with h(v) = min(|v| . half_extents, characteristic_length) the smaller of
the support distances of the object's bounding box and bounding sphere along
v. The object lies inside both, so for delta >= 0 it is entirely on the +z_G
side of the palm plane, and at delta = 0 that plane touches the box or the
sphere (exactly the object for boxes and spheres), whatever the direction. At
zero lateral offset the palm z axis passes through O. Lateral offsets span
the same bounding half width along x_G and y_G.
"""

from __future__ import annotations

import numpy as np

from handoff_core.errors import PlanningError
from handoff_core.gripper import GripperModel

N_POSE = 6
MIN_REACH = 0.02
"""Smallest `finger_reach` [m]: a gripper whose fingers do not pass the palm still
searches standoffs up to 2 cm."""


def finger_reach(gripper: GripperModel) -> float:
    """How far beyond the palm surface the open fingers reach [m] (the largest standoff)."""
    p = gripper.surface_points(gripper.q_open)
    return float(max(np.max(p[:, 2]), MIN_REACH))


def palm_surface(gripper: GripperModel) -> float:
    """How far the palm link's own geometry reaches beyond G along +z [m] (0 when G lies
    on the palm surface, as for the KG-3)."""
    p = gripper.link_surface_points(gripper.q_open, gripper.palm_link)
    return float(max(np.max(p[:, 2]), 0.0)) if len(p) else 0.0


class GraspStateSpace:
    """The map between normalized annealing states and grasps of one object and gripper.

    Parameters (lengths in metres, in the object frame O):

    - `half_extents` `(3,)`: half sizes of the object's axis-aligned bounding box;
    - `characteristic_length`: radius of the object's bounding sphere about O;
    - `n_eigengrasps`: ne, the number of eigengrasp amplitudes;
    - `reach`: how far beyond the palm the fingers can touch the object, the
      largest standoff delta;
    - `inset`: how far the palm plane may enter the bounding volume (smallest
      delta = -inset), useful for round objects whose bounding box is loose;
    - `lateral_scale`: lateral offset range as a fraction of the bounding half width.
    """

    def __init__(
        self,
        half_extents: np.ndarray,
        characteristic_length: float,
        n_eigengrasps: int,
        reach: float,
        *,
        inset: float = 0.0,
        lateral_scale: float = 1.0,
    ):
        half_extents = np.asarray(half_extents, dtype=float).reshape(-1)
        if half_extents.shape != (3,) or not np.all(half_extents > 0):
            raise PlanningError(f"half_extents must be 3 positive lengths, got {half_extents}")
        if not characteristic_length > 0:
            raise PlanningError(f"characteristic_length must be > 0, got {characteristic_length}")
        if n_eigengrasps < 0:
            raise PlanningError(f"n_eigengrasps must be >= 0, got {n_eigengrasps}")
        if not reach > 0 or not inset >= 0 or not reach + inset > 0:
            raise PlanningError(f"need reach > 0 and inset >= 0, got {reach}, {inset}")
        if not lateral_scale > 0:
            raise PlanningError(f"lateral_scale must be > 0, got {lateral_scale}")
        self.half_extents = half_extents
        self.characteristic_length = float(characteristic_length)
        self.n_eigengrasps = int(n_eigengrasps)
        self.delta_min = -float(inset)
        self.delta_max = float(reach)
        self.lateral_scale = float(lateral_scale)

    @classmethod
    def for_object(
        cls, obj: object, n_eigengrasps: int, reach: float, **kwargs: float
    ) -> GraspStateSpace:
        """From anything with `half_extents` and `characteristic_length` (a GraspObject)."""
        return cls(obj.half_extents, obj.characteristic_length, n_eigengrasps, reach, **kwargs)

    @classmethod
    def for_grasp(cls, obj: object, gripper: GripperModel) -> GraspStateSpace:
        """The space of `gripper` around `obj`: its eigengrasps, `finger_reach` as reach;
        standoffs start at `palm_surface` when the palm reaches beyond G (a URDF hand whose
        palm link frame, taken as G, lies behind its palm surface)."""
        space = cls.for_object(obj, gripper.eigengrasps.shape[0], reach=finger_reach(gripper))
        top = palm_surface(gripper)
        if 0.0 < top < space.delta_max:
            space.delta_min = top
        return space

    @property
    def dimension(self) -> int:
        """D = 6 + ne."""
        return N_POSE + self.n_eigengrasps

    @property
    def periodic(self) -> np.ndarray:
        """`(D,)` bool: the azimuth s0 and roll s2 wrap around (pass to `anneal`)."""
        mask = np.zeros(self.dimension, dtype=bool)
        mask[[0, 2]] = True
        return mask

    def random(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`(n, D)` states uniform in [-1, 1]^D (approach directions uniform on the sphere)."""
        return rng.uniform(-1.0, 1.0, (n, self.dimension))

    def _support(self, v: np.ndarray) -> np.ndarray:
        """min(|v| . h, L) per row of v (N, 3) [m], summed left to right as the compiled
        pose (`kernels._pose`) sums it (a matrix product's BLAS call may fuse or reorder
        the sum, and did differ in the last bit)."""
        a, h = np.abs(v), self.half_extents
        return np.minimum(
            a[:, 0] * h[0] + a[:, 1] * h[1] + a[:, 2] * h[2], self.characteristic_length
        )

    def palm_pose(self, s: np.ndarray) -> np.ndarray:
        """One state (D,) -> its palm pose X_OG (4, 4): `to_grasps`' arithmetic, compiled
        (`kernels._pose`), for the one-state queries of the IK checks."""
        from handoff_core import kernels  # here: numba loads in a fraction of a second

        s = np.asarray(s, dtype=float)
        if s.shape != (self.dimension,):
            raise PlanningError(f"expected one state of shape ({self.dimension},), got {s.shape}")
        X = np.empty((4, 4))
        kernels._pose(
            s, self.half_extents, self.characteristic_length, self.delta_min, self.delta_max,
            self.lateral_scale, X,
        )  # fmt: skip
        return X

    def to_grasps(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States `(N, D)` -> palm poses X_OG `(N, 4, 4)` and amplitudes a `(N, ne)`."""
        s = self._check(s)
        n = s.shape[0]
        # Written out per component (np.stack / np.cross dominate on the annealer's
        # small batches); the same arithmetic as the vector form.
        angles = np.pi * s[:, 0:3:2]  # (n, 2): phi, psi
        cos_a, sin_a = np.cos(angles), np.sin(angles)
        cp, c = cos_a[:, 0], cos_a[:, 1]
        sp, sn = sin_a[:, 0], sin_a[:, 1]
        cos_t = np.minimum(np.maximum(s[:, 1], -1.0), 1.0)
        sin_t = np.sqrt(1.0 - cos_t * cos_t)
        X = np.zeros((n, 4, 4))
        X[:, 3, 3] = 1.0
        R = X[:, :3, :3]
        # z_G = -u, u = (sin_t cp, sin_t sp, cos_t)
        u = np.empty((n, 3))
        np.multiply(sin_t, cp, out=u[:, 0])
        np.multiply(sin_t, sp, out=u[:, 1])
        u[:, 2] = cos_t
        np.negative(u, out=R[:, :, 2])
        # x_G = c e_phi + sn e_theta, e_phi = (-sp, cp, 0), e_theta = (cos_t cp, cos_t sp, -sin_t)
        R[:, 0, 0] = c * -sp + sn * (cos_t * cp)
        R[:, 1, 0] = c * cp + sn * (cos_t * sp)
        R[:, 2, 0] = sn * -sin_t
        x_G, z_G = R[:, :, 0], R[:, :, 2]
        # y_G = z_G x x_G
        R[:, 0, 1] = z_G[:, 1] * x_G[:, 2] - z_G[:, 2] * x_G[:, 1]
        R[:, 1, 1] = z_G[:, 2] * x_G[:, 0] - z_G[:, 0] * x_G[:, 2]
        R[:, 2, 1] = z_G[:, 0] * x_G[:, 1] - z_G[:, 1] * x_G[:, 0]
        y_G = R[:, :, 1]
        delta = self.delta_min + 0.5 * (s[:, 3] + 1.0) * (self.delta_max - self.delta_min)
        r = self._support(u) + delta
        o_x = s[:, 4] * self.lateral_scale * self._support(x_G)
        o_y = s[:, 5] * self.lateral_scale * self._support(y_G)
        X[:, :3, 3] = r[:, None] * u + o_x[:, None] * x_G + o_y[:, None] * y_G
        a = 0.5 * (s[:, N_POSE:] + 1.0)
        return X, a

    def from_grasps(self, X_OG: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Poses `(N, 4, 4)` and amplitudes `(N, ne)` -> states `(N, D)`, clipped to [-1, 1].

        Round trip: grasp -> state -> grasp reproduces X_OG and a to ~1e-12
        for every grasp inside the box (R_OG orthonormal). State -> grasp ->
        state also returns s to ~1e-12, except that azimuth and roll come back
        in (-1, 1] (s0 = -1 and 1 are the same angle), and near the poles
        (s1 = +-1) the azimuth is ill-conditioned: the error grows like
        1e-16 / sin(theta), and at the poles themselves only phi -+ psi is
        defined, so s0 comes back as 0 and s2 absorbs the rotation. Grasps outside the box
        (standoff or offsets out of range) are clipped to its faces.
        """
        X_OG = np.asarray(X_OG, dtype=float).reshape(-1, 4, 4)
        a = np.asarray(a, dtype=float).reshape(X_OG.shape[0], -1)
        if a.shape[1] != self.n_eigengrasps:
            raise PlanningError(
                f"expected {self.n_eigengrasps} amplitudes per grasp, got {a.shape[1]}"
            )
        R_OG = X_OG[:, :3, :3]
        p_OG = X_OG[:, :3, 3]
        x_G, y_G = R_OG[:, :, 0], R_OG[:, :, 1]
        u = -R_OG[:, :, 2]
        cos_t = np.clip(u[:, 2], -1.0, 1.0)
        sin_t = np.hypot(u[:, 0], u[:, 1])
        pole = sin_t < 1e-12
        phi = np.where(pole, 0.0, np.arctan2(u[:, 1], u[:, 0]))
        cp, sp = np.cos(phi), np.sin(phi)
        e_theta = np.stack([cos_t * cp, cos_t * sp, -sin_t], axis=-1)
        e_phi = np.stack([-sp, cp, np.zeros_like(sp)], axis=-1)
        psi = np.arctan2(np.sum(x_G * e_theta, -1), np.sum(x_G * e_phi, -1))
        r = np.sum(p_OG * u, -1)
        delta = r - self._support(u)
        o_x = np.sum(p_OG * x_G, -1) / (self.lateral_scale * self._support(x_G))
        o_y = np.sum(p_OG * y_G, -1) / (self.lateral_scale * self._support(y_G))
        s = np.empty((X_OG.shape[0], self.dimension))
        s[:, 0] = _half_open(phi / np.pi)
        s[:, 1] = cos_t
        s[:, 2] = _half_open(psi / np.pi)
        s[:, 3] = 2.0 * (delta - self.delta_min) / (self.delta_max - self.delta_min) - 1.0
        s[:, 4] = o_x
        s[:, 5] = o_y
        s[:, N_POSE:] = 2.0 * a - 1.0
        return np.clip(s, -1.0, 1.0)

    def _check(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(s, dtype=float))
        if s.ndim != 2 or s.shape[1] != self.dimension:
            raise PlanningError(f"states must be (N, {self.dimension}), got {s.shape}")
        return s


def _half_open(x: np.ndarray) -> np.ndarray:
    """Angles / pi from [-1, 1] to (-1, 1]."""
    return np.where(x <= -1.0, x + 2.0, x)
