"""Surface samples of the box, cylinder and mesh shapes that grippers (and arms) are made of.

One sampler per primitive kind, used at two resolutions: the coarse collision samples
of the annealer (`GripperModel.surface_points`, `surface_sample_spacing` of the
gripper description, 2-3 cm) and the dense samples that closing and the receiver's
collision check use (`closing.dense_link_samples`, a few mm). Points are expressed in
the primitive's own frame S (centred; a cylinder's axis along z, URDF convention) and
are at most `spacing` [m] apart along every edge and ring.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh


def _grid(length: float, spacing: float) -> np.ndarray:
    """At least 2 evenly spaced values over [-length / 2, length / 2], <= `spacing` apart."""
    n = max(2, math.ceil(length / spacing - 1e-9) + 1)
    return np.linspace(-length / 2, length / 2, n)


def box_surface_samples(size: np.ndarray, spacing: float) -> np.ndarray:
    """Lattice points `(M, 3)` on the surface of a box of full side lengths `size` [m], in S.

    Edges and corners included; the lattice spacing is at most `spacing` [m] per axis.
    """
    size = np.asarray(size, dtype=float)
    gx, gy, gz = (_grid(s, spacing) for s in size)
    P = np.stack(np.meshgrid(gx, gy, gz, indexing="ij"), -1).reshape(-1, 3)
    on_surface = np.isclose(np.abs(P), size / 2).any(axis=1)
    return P[on_surface]


def cylinder_surface_samples(radius: float, length: float, spacing: float) -> np.ndarray:
    """Rings on the side and concentric rings on both caps of a z-axis cylinder, `(M, 3)` in S.

    `radius`, `length` and `spacing` in metres; each cap includes its centre point.
    """
    n_around = max(6, math.ceil(2 * math.pi * radius / spacing))
    ang = 2 * math.pi * np.arange(n_around) / n_around
    z = _grid(length, spacing)
    side = np.stack(
        [
            np.repeat(radius * np.cos(ang)[None], z.size, 0),
            np.repeat(radius * np.sin(ang)[None], z.size, 0),
            np.repeat(z[:, None], n_around, 1),
        ],
        -1,
    ).reshape(-1, 3)
    caps = []
    n_rings = max(1, math.ceil(radius / spacing))
    for r in np.linspace(0.0, radius, n_rings + 1)[:-1]:
        m = 1 if r == 0.0 else max(3, math.ceil(2 * math.pi * r / spacing))
        a = 2 * math.pi * np.arange(m) / m + (math.pi / m if m > 1 else 0.0)
        for zc in (-length / 2, length / 2):
            caps.append(np.stack([r * np.cos(a), r * np.sin(a), np.full(m, zc)], -1))
    return np.concatenate([side, *caps])


def mesh_surface_samples(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """The vertices of a link mesh and points spread evenly over its faces, `(M, 3)` in S:
    about one per `spacing`^2 of area (seeded, so the same mesh gives the same samples)."""
    n = max(1, math.ceil(float(mesh.area) / (spacing * spacing)))
    points, _ = trimesh.sample.sample_surface_even(mesh, n, radius=0.5 * spacing, seed=0)
    return np.concatenate([np.asarray(mesh.vertices, dtype=float), points])


def primitive_surface_samples(
    kind: str, size: np.ndarray, spacing: float, mesh: trimesh.Trimesh | None = None
) -> np.ndarray:
    """Samples `(M, 3)` in S of a "box" (`size` its 3 side lengths), a "cylinder"
    (`size` = (radius, length)) [m] or a "mesh" (`mesh`), `spacing` [m] apart."""
    if kind == "box":
        return box_surface_samples(size, spacing)
    if kind == "mesh":
        return mesh_surface_samples(mesh, spacing)
    radius, length = (float(v) for v in size)
    return cylinder_surface_samples(radius, length, spacing)
