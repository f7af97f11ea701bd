"""`ray_kernels.first_hits`: the first face each ray meets beyond t_min, against trimesh's
own ray caster and hand-computed cases."""

from __future__ import annotations

import numpy as np
import trimesh

from handoff_core.objects import load_object
from handoff_core.ray_kernels import first_hits, triangle_arrays


def test_hand_computed_hits_misses_and_the_minimum_distance():
    tri = triangle_arrays(np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]))
    origins = np.array([[0.2, 0.2, 1.0], [0.8, 0.8, 1.0], [0.2, 0.2, 1.0], [0.2, 0.2, 1.0]])
    directions = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [0, 0, -2.0]])
    t, face = first_hits(origins, directions, *tri, 0.0)
    np.testing.assert_allclose(t, [1.0, np.inf, np.inf, 0.5])
    np.testing.assert_array_equal(face, [0, -1, -1, 0])
    t, face = first_hits(origins[:1], directions[:1], *tri, 1.0)  # only beyond t_min
    assert np.isinf(t[0]) and face[0] == -1


def test_the_first_exit_of_rays_into_a_mesh_matches_trimesh():
    rng = np.random.default_rng(4)
    for name in ("sphere", "small_cylinder", "large_box"):
        mesh = load_object(name).mesh
        mesh = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy(), process=False)
        faces = rng.choice(len(mesh.faces), 200)
        r = rng.dirichlet(np.ones(3), 200)
        p = np.einsum("ij,ijk->ik", r, mesh.triangles[faces])
        d = -mesh.face_normals[faces] + rng.normal(0.0, 0.3, (200, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        origins = p + 1e-6 * d
        t, face = first_hits(origins, d, *triangle_arrays(mesh.triangles), 1e-5)
        loc, ray, _tri = mesh.ray.intersects_location(origins, d, multiple_hits=True)
        expected = np.full(200, np.inf)
        for hit, k in zip(loc, ray, strict=True):
            s = float(np.dot(hit - origins[k], d[k]))
            if s > 1e-5:
                expected[k] = min(expected[k], s)
        # a ray from near an edge may leave through the next face within t_min: no exit
        assert np.isfinite(t).sum() > 190, name
        np.testing.assert_array_equal(np.isfinite(t), np.isfinite(expected), err_msg=name)
        hit = np.isfinite(t)
        np.testing.assert_allclose(t[hit], expected[hit], rtol=0, atol=1e-9, err_msg=name)
        np.testing.assert_array_equal(face[~hit], -1)
        exit_O = origins[hit] + t[hit, None] * d[hit]
        assert np.all(np.abs(trimesh.proximity.signed_distance(mesh, exit_O)) < 1e-9)
        # the face returned is one the exit point lies on
        on = trimesh.triangles.points_to_barycentric(mesh.triangles[face[hit]], exit_O)
        assert np.all(on > -1e-6), name
