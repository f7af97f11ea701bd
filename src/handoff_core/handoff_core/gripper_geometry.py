"""Geometry of a gripper's shapes (boxes, cylinders, meshes): signed distance, hull, clearance.

Every query takes the primitives' poses, so one table serves any configuration:
`X_GS` (S, 4, 4) for one gripper configuration (`GripperModel.shape_poses`) or
`X_OS` (B, S, 4, 4) for a batch placed in the object frame
(`GripperModel.placed_shape_poses`). A box's size is its full side lengths, a
cylinder's (radius, length) with its axis along the shape frame's z [m].

- `signed_distance`: exact for the union of the shapes (minimum over shapes), < 0
  inside; a mesh shape (a URDF link's collision mesh) by the exact closest-face query
  of `objects._MeshField`;
- `hull_points`: the vertices of every primitive (cylinders as 16-gon rims, meshes their
  vertices), whose convex hull is the gripper's hull of §3.3.2;
- `inside` / `near` / `any_near`: batched "within a clearance c" tests, each
  primitive inflated by c (a box grown by c per side; a cylinder with radius and half
  length grown by c). For c = 0 this is exactly `signed_distance < 0`; for c > 0 it
  is conservative (the inflated box's corners reach up to sqrt(3) c). A mesh shape is
  tested as its bounding box (conservative: a point in the box but outside the mesh
  counts as inside).

A mesh shape's frame in these tables is its bounding box's centre (`Primitives.X_LS`
composes the shift), so that the box tests need no offset.
"""

from __future__ import annotations

import math

import numpy as np

from handoff_core.gripper_description import Shape
from handoff_core.transforms import make_pose

HULL_RIM_VERTICES = 16
"""Vertices of each cylinder cap in the hull (§3.3.2)."""


def box_sdf(p_S: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points `p_S (..., 3)` to a centred box of half sizes `half`."""
    d = np.abs(p_S) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    return outside + np.minimum(d.max(axis=-1), 0.0)


def cylinder_sdf(p_S: np.ndarray, radius: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points `p_S (..., 3)` to a centred z-axis cylinder."""
    dr = np.hypot(p_S[..., 0], p_S[..., 1]) - radius
    dz = np.abs(p_S[..., 2]) - half_length
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return outside + np.minimum(np.maximum(dr, dz), 0.0)


def hull_vertices(kind: str, size: np.ndarray) -> np.ndarray:
    """Vertices `(K, 3)` in S of a box (8 corners) or a cylinder (two 16-gon rims) [m]."""
    if kind == "box":
        h = size / 2
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    r, length = size
    a = 2 * math.pi * np.arange(HULL_RIM_VERTICES) / HULL_RIM_VERTICES
    ring = np.stack([r * np.cos(a), r * np.sin(a)], -1)
    n = HULL_RIM_VERTICES
    return np.concatenate(
        [np.c_[ring, np.full(n, -length / 2)], np.c_[ring, np.full(n, length / 2)]]
    )


class Primitives:
    """The primitives of one gripper as arrays, for the queries of the module docstring.

    `shapes` in description order; `link_names` the gripper's links (palm first).
    `shape_link (S,)` indexes each shape's link, `X_LS (S, 4, 4)` its pose in the link
    (a mesh's: its bounding-box centre, see the module docstring).
    """

    def __init__(self, shapes: list[Shape], link_names: list[str]) -> None:
        from handoff_core.objects import _MeshField  # the exact mesh query, shared

        link_index = {name: i for i, name in enumerate(link_names)}
        self.shape_link = np.array([link_index[s.link] for s in shapes], dtype=np.intp)
        centre = [
            np.asarray(s.mesh.bounds, dtype=float).mean(axis=0) if s.kind == "mesh" else None
            for s in shapes
        ]
        self.X_LS = np.array(
            [
                s.X_LS if c is None else s.X_LS @ make_pose(np.eye(3), c)
                for s, c in zip(shapes, centre, strict=True)
            ]
        ).reshape(-1, 4, 4)
        kinds = np.array([s.kind for s in shapes])
        self.mesh_idx = np.flatnonzero(kinds == "mesh")
        centred = {i: shapes[i].mesh.copy().apply_translation(-centre[i]) for i in self.mesh_idx}
        self.mesh_field = {i: _MeshField(m) for i, m in centred.items()}
        self.box_idx = np.flatnonzero(kinds == "box")
        self.cyl_idx = np.flatnonzero(kinds == "cylinder")
        self.box_half = np.array([shapes[i].size / 2 for i in self.box_idx]).reshape(-1, 3)
        self.cyl_radius = np.array([shapes[i].size[0] for i in self.cyl_idx])
        self.cyl_half_length = np.array([shapes[i].size[1] / 2 for i in self.cyl_idx])
        # per shape (x, y, z) half extents of the inflatable box / cylinder (r, r, L / 2)
        self.half = np.array(
            [
                [s.size[0], s.size[0], 0.5 * s.size[1]] if s.kind == "cylinder" else 0.5 * s.size
                for s in shapes
            ],
            dtype=float,
        ).reshape(-1, 3)
        hull = [
            (i, np.asarray(centred[i].vertices) if i in centred else hull_vertices(s.kind, s.size))
            for i, s in enumerate(shapes)
        ]
        self.hull_shape = np.concatenate([np.full(len(v), i) for i, v in hull]).astype(np.intp)
        self.hull_p_S = np.concatenate([v for _, v in hull])

    def signed_distance(self, X_GS: np.ndarray, p_GQ: np.ndarray) -> np.ndarray:
        """Signed distance [m] of points `p_GQ (M, 3)` to the primitives at `X_GS`; < 0 inside."""
        p = np.asarray(p_GQ, dtype=float).reshape(-1, 3)
        R = X_GS[:, :3, :3]
        t = X_GS[:, :3, 3]
        d = np.full(len(p), np.inf)
        if self.box_idx.size:  # p_S = R_GS^T (p_GQ - p_GS), as row vectors (p - t) @ R
            b = self.box_idx
            p_S = (p[None, :, :] - t[b, None, :]) @ R[b]
            d = np.minimum(d, box_sdf(p_S, self.box_half[:, None, :]).min(axis=0))
        if self.cyl_idx.size:
            c = self.cyl_idx
            p_S = (p[None, :, :] - t[c, None, :]) @ R[c]
            sd = cylinder_sdf(p_S, self.cyl_radius[:, None], self.cyl_half_length[:, None])
            d = np.minimum(d, sd.min(axis=0))
        for i in self.mesh_idx:
            p_S = (p - t[i]) @ R[i]
            d = np.minimum(d, self.mesh_field[i].query(np.ascontiguousarray(p_S))[2])
        return d

    def hull_points(self, X_GS: np.ndarray) -> np.ndarray:
        """The primitives' vertices `(K, 3)` [m] in G for shape poses `X_GS (S, 4, 4)`."""
        X = X_GS[self.hull_shape]
        return np.einsum("kij,kj->ki", X[:, :3, :3], self.hull_p_S) + X[:, :3, 3]

    def inside(self, X_OS: np.ndarray, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """`(B, S, M)` bool: point m within `clearance` [m] of primitive s at pose `X_OS[b]`.

        `X_OS (B, S, 4, 4)` primitive poses in O, `p_O (M, 3)` points shared by
        all B configurations. All points go to all B x S primitive frames in one
        matrix product: p_S = R_OS^T (p_O - t_OS) = A p_O + c, the rows of A the
        rotation columns of every primitive and c = -R_OS^T t_OS.
        """
        B, S = X_OS.shape[:2]
        R = X_OS[..., :3, :3]
        t = X_OS[..., None, :3, 3]
        A = R.transpose(0, 3, 1, 2).reshape(B * 3 * S, 3)  # A[(b, k, s), j] = R[b, s, j, k]
        c = (t @ R)[..., 0, :].transpose(0, 2, 1).reshape(B * 3 * S, 1)
        P = A @ np.asarray(p_O, dtype=float).reshape(-1, 3).T  # in place below: no temporaries
        P -= c
        P = P.reshape(B, 3, S, -1)
        cyl = self.cyl_idx
        if cyl.size:
            r = (self.half[cyl, 0] + clearance)[:, None]
            radial = P[:, 0, cyl] ** 2 + P[:, 1, cyl] ** 2 < r * r
        np.abs(P, out=P)
        limit = (self.half + clearance).T[..., None]
        ok = limit > P  # (B, 3, S, M)
        inside = ok[:, 0] & ok[:, 1] & ok[:, 2]
        if cyl.size:
            inside[:, cyl] &= radial
        return inside

    def near(self, X_OS: np.ndarray, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """`(B, M)` bool: point m within `clearance` [m] of any primitive at `X_OS[b]`."""
        return self.inside(X_OS, p_O, clearance).any(axis=1)

    def any_near(self, X_OS: np.ndarray, p_O: np.ndarray, clearance: float) -> np.ndarray:
        """`(B,)` bool: any point `p_O (M, 3)` within `clearance` [m] of primitives `X_OS[b]`."""
        inside = self.inside(X_OS, p_O, clearance)
        return inside.reshape(inside.shape[0], -1).any(axis=1)
