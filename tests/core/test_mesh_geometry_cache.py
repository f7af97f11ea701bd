"""`motion.collision.mesh_geometry` builds a mesh's coal geometry once while the mesh lives
and is unchanged, and again when its content changes in place."""

from __future__ import annotations

import gc
import weakref

import coal
import numpy as np
import trimesh

from handoff_core.motion import collision
from handoff_core.motion.collision import mesh_geometry


def _distance(geometry: coal.CollisionGeometry, x: float) -> float:
    """Distance [m] from the geometry at the origin to a 2 cm cube centred at (x, 0, 0)."""
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    box = coal.Box(0.02, 0.02, 0.02)
    X = coal.Transform3s()
    X.setTranslation(np.array([x, 0.0, 0.0]))
    return coal.distance(geometry, coal.Transform3s(), box, X, request, result)


def test_a_mesh_is_built_once_and_again_when_it_changes():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.05)  # convex
    torus = trimesh.creation.torus(0.05, 0.015)  # not convex: a BVH
    for mesh in (sphere, torus):
        first = mesh_geometry(mesh)
        assert mesh_geometry(mesh) is first
        assert mesh_geometry(mesh.copy()) is not first  # another mesh, its own geometry
    before = _distance(mesh_geometry(sphere), 0.2)
    sphere.vertices = sphere.vertices * 2.0  # changed in place: radius 10 cm
    after = _distance(mesh_geometry(sphere), 0.2)
    assert abs(before - (0.2 - 0.01 - 0.05)) < 2e-3 and abs(after - (0.2 - 0.01 - 0.10)) < 2e-3


def test_the_cache_lets_go_of_a_dead_mesh():
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    mesh_geometry(mesh)
    gc.collect()  # the other tests' meshes
    n = len(collision._MESH_GEOMETRIES)
    alive = weakref.ref(mesh)
    del mesh
    gc.collect()
    assert alive() is None and len(collision._MESH_GEOMETRIES) == n - 1
