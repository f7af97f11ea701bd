"""How far a grasp's pad contacts sit from the rim of the object surface they press on.

A receiver grasp is planned for the object where the hander holds it, but the object
moves in the hander's compliant fingers while the receiver's fingers close (centimetres
and tens of degrees for the KG-3, `HandoffResult.object_shift_in_hand`). A pad whose
contact lies within millimetres of an edge of the face it presses on then slides off the
edge, or squeezes the object out of the jaw like a bar of soap: the grasp holds the
object on paper (its GWS epsilon counts the contact) but not in the physics. This is the
tolerance of the contact location to the object's displacement, which the quality
measures of Chapter 3 do not see.

`rim_margin` measures it for a gripper at a grasp (X_OG, closed posture q): for every
virtual contact C within `touch` of the object's surface (the contacts that touch), the
largest radius r from `RADII` such that the object's surface is under the whole circle of
radius r around C in the pad's plane: each of `RAYS` rays cast from the circle along the
pad normal n (from `touch` outside the pad, i.e. p_OC + r u - 2 touch n, towards the
object) meets the surface within 4 `touch` [m]. The grasp's margin is the smallest over
its touching contacts (0 when none touches): 0 for a pad on an edge, the radius of the
largest disc around the contact that stays on its face otherwise.
"""

from __future__ import annotations

import os

import numpy as np
import trimesh

from handoff_core.gripper import GripperModel

RADII = (0.002, 0.004, 0.006, 0.008, 0.010)
"""Circle radii [m] tried around a contact, smallest first."""
RAYS = 8
"""Rays per circle."""
TOUCH = 0.005
"""A virtual contact within this distance [m] of the object's surface touches it."""
SAFE_MARGIN = 0.005
"""A rim margin [m] below this is within the displacement of the object in the hander's
hand that a closing receiver causes (millimetres to centimetres): such a pad may slide
off its face's edge."""

_COPIES: dict[tuple[int, int], tuple[trimesh.Trimesh, trimesh.Trimesh]] = {}
"""(process id, id of a mesh) -> (the mesh, its copy made in that process)."""


def process_copy(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy of `mesh` whose spatial index is built in this process.

    trimesh builds its triangle index (rtree) lazily and caches it on the mesh; one built
    before a fork finds nothing in the forked worker (the receiver planners run in
    forked processes, `algorithm1.local_evaluator`), so the queries here use a copy per
    process (the last few meshes are kept; the entry holds the mesh, so its id stays
    unique while kept).
    """
    key = (os.getpid(), id(mesh))
    entry = _COPIES.get(key)
    if entry is None:
        if len(_COPIES) >= 8:
            _COPIES.clear()
        copy = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy(), process=False)
        entry = _COPIES[key] = (mesh, copy)
    return entry[1]


def rim_margin(
    mesh: trimesh.Trimesh,
    gripper: GripperModel,
    X_OG: np.ndarray,
    q_fingers: np.ndarray,
    touch: float = TOUCH,
) -> float:
    """The grasp's rim margin [m] (module docstring) for the object `mesh` (in O), the
    gripper's palm at X_OG (4, 4) and its fingers at q_fingers (nj,) [rad]."""
    mesh = process_copy(mesh)
    p_GC, n_GC = gripper.virtual_contacts(np.asarray(q_fingers, dtype=float))
    R, t = X_OG[:3, :3], X_OG[:3, 3]
    p_OC = p_GC @ R.T + t
    n_OC = n_GC @ R.T
    _, distance, _ = trimesh.proximity.ProximityQuery(mesh).on_surface(p_OC)
    margins = [
        _contact_margin(mesh, p_OC[c], n_OC[c], touch)
        for c in range(len(p_OC))
        if distance[c] <= touch
    ]
    return min(margins) if margins else 0.0


def _contact_margin(mesh: trimesh.Trimesh, p: np.ndarray, n: np.ndarray, touch: float) -> float:
    """The largest radius of RADII whose whole circle around p (normal n) lies over the
    surface (0.0 when not even the smallest does)."""
    n = n / np.linalg.norm(n)
    u = np.cross(n, [1.0, 0.0, 0.0])
    if np.linalg.norm(u) < 0.1:
        u = np.cross(n, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    angles = np.linspace(0.0, 2.0 * np.pi, RAYS, endpoint=False)
    ring = np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v
    best = 0.0
    for r in RADII:
        origins = p + r * ring - 2.0 * touch * n
        hits, rays, _ = mesh.ray.intersects_location(
            origins, np.tile(n, (RAYS, 1)), multiple_hits=False
        )
        hits = np.asarray(hits, dtype=float).reshape(-1, 3)  # (0,) when no ray hits
        near = np.linalg.norm(hits - origins[np.asarray(rays, dtype=int)], axis=1) <= 4.0 * touch
        if len(set(rays[near].tolist())) < RAYS:
            break
        best = r
    return best
