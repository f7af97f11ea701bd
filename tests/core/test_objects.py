"""Tests for handoff_core.objects: Table 5.1 objects, mesh loading, closest-point queries."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from handoff_core.errors import ObjectError
from handoff_core.objects import (
    BRUTE_FORCE_VERTICES,
    KNOWN_OBJECT_IDS,
    ClosestPoints,
    GraspObject,
    load_object,
    object_from_mesh,
)

# Table 5.1 [m]: full extents along x, y, z
TABLE_5_1 = {
    "small_box": (0.099, 0.071, 0.057),
    "large_box": (0.225, 0.097, 0.050),
    "small_cylinder": (0.086, 0.086, 0.065),
    "large_cylinder": (0.045, 0.045, 0.250),
    "cube": (0.073, 0.073, 0.073),
    "sphere": (0.076, 0.076, 0.076),
}


@pytest.fixture(scope="module")
def objects() -> dict[str, GraspObject]:
    return {name: load_object(name) for name in KNOWN_OBJECT_IDS}


def shell_points(mesh: trimesh.Trimesh, n: int, band: float, seed: int) -> np.ndarray:
    """Points within `band` [m] of the surface, on both sides."""
    rng = np.random.default_rng(seed)
    on, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return on + dirs * rng.uniform(0.0, band, (n, 1))


def brute_force_closest(mesh: trimesh.Trimesh, q: np.ndarray) -> np.ndarray:
    """Exact closest points: projection onto every triangle that can be nearest.

    A vertex lies on the surface, so the nearest vertex bounds the distance; triangles
    whose bounding sphere is farther than that bound are skipped.
    """
    tri = mesh.triangles
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    best = np.empty_like(q)
    for i, qi in enumerate(q):
        bound = np.linalg.norm(mesh.vertices - qi, axis=1).min()
        near = np.nonzero(np.linalg.norm(centre - qi, axis=1) - radius <= bound + 1e-12)[0]
        cp = trimesh.triangles.closest_point(tri[near], np.repeat(qi[None], len(near), axis=0))
        best[i] = cp[np.argmin(np.linalg.norm(cp - qi, axis=1))]
    return best


def test_known_ids_and_dimensions(objects):
    assert set(KNOWN_OBJECT_IDS) == set(TABLE_5_1)
    for name, obj in objects.items():
        assert obj.name == name
        np.testing.assert_allclose(2 * obj.half_extents, TABLE_5_1[name], atol=1e-12)
        np.testing.assert_allclose(obj.aabb_center, 0.0, atol=1e-12)
        assert obj.mesh.is_watertight and obj.mesh.volume > 0
        np.testing.assert_array_equal(obj.vertices, obj.mesh.vertices)
        expected = np.linalg.norm(obj.vertices, axis=1).max()
        assert obj.characteristic_length == pytest.approx(expected)
    assert objects["cube"].characteristic_length == pytest.approx(0.073 * math.sqrt(3) / 2)
    assert objects["sphere"].characteristic_length == pytest.approx(0.038)


def test_primitive_meshes_are_close_to_the_true_shapes(objects):
    for name, radius in (("small_cylinder", 0.043), ("large_cylinder", 0.0225)):
        mesh = objects[name].mesh
        offsets = np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0])
        side = np.abs(mesh.face_normals[:, 2]) < 1e-9
        assert 0 <= radius - offsets[side].min() < 5e-4  # faceting error of the side
    sphere = objects["sphere"].mesh
    np.testing.assert_allclose(np.linalg.norm(sphere.vertices, axis=1), 0.038)
    offsets = np.einsum("ij,ij->i", sphere.face_normals, sphere.triangles[:, 0])
    assert 0.038 - offsets.min() < 5e-4


def test_box_closest_points_match_analytic(objects):
    box = objects["small_box"]  # half extents (0.0495, 0.0355, 0.0285)
    q = np.array(
        [
            [0.0, 0.0, 0.05],  # above the top face
            [0.0, 0.0, 0.02],  # inside, nearest the top face
            [0.06, 0.05, 0.0],  # outside the x/y edge
            [0.06, 0.05, 0.04],  # outside the corner
            [-0.045, 0.0, 0.0],  # inside, nearest the -x face
        ]
    )
    expected_p = np.array(
        [
            [0.0, 0.0, 0.0285],
            [0.0, 0.0, 0.0285],
            [0.0495, 0.0355, 0.0],
            [0.0495, 0.0355, 0.0285],
            [-0.0495, 0.0, 0.0],
        ]
    )
    expected_d = np.array(
        [
            0.0215,
            -0.0085,
            math.hypot(0.0105, 0.0145),
            np.linalg.norm([0.0105, 0.0145, 0.0115]),
            -0.0045,
        ]
    )
    cp = box.closest_points(q)
    assert isinstance(cp, ClosestPoints)
    np.testing.assert_allclose(cp.points, expected_p, atol=1e-12)
    np.testing.assert_allclose(cp.distances, expected_d, atol=1e-12)
    np.testing.assert_allclose(cp.normals[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(cp.normals[1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(
        cp.normals[2], np.array([0.0105, 0.0145, 0]) / expected_d[2], atol=1e-12
    )
    np.testing.assert_allclose(cp.normals[4], [-1, 0, 0], atol=1e-12)


def test_cylinder_closest_points_match_analytic(objects):
    cyl = objects["large_cylinder"]  # radius 0.0225, half height 0.125, n-gon sides
    n = len(cyl.vertices) // 2 - 1
    apothem = 0.0225 * math.cos(math.pi / n)
    rng = np.random.default_rng(0)
    phi = rng.uniform(0, 2 * np.pi, 200)
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    z = rng.uniform(-0.1, 0.1, 200)
    rho = rng.uniform(0.03, 0.07, 200)  # outside the side
    cp = cyl.closest_points(rho[:, None] * radial + z[:, None] * [0, 0, 1])
    np.testing.assert_allclose(cp.points[:, 2], z, atol=1e-15)
    r_p = np.linalg.norm(cp.points[:, :2], axis=1)
    assert np.all((r_p >= apothem - 1e-12) & (r_p <= 0.0225 + 1e-12))
    assert np.all((cp.distances >= rho - 0.0225 - 1e-12) & (cp.distances <= rho - apothem + 1e-12))
    assert np.all(np.einsum("ij,ij->i", cp.normals, radial) >= math.cos(math.pi / n) - 1e-12)
    # inside near the top cap and above it: exact, the cap is flat
    q = np.array([[0.005, -0.004, 0.12], [0.01, 0.0, 0.16]])
    cp = cyl.closest_points(q)
    np.testing.assert_allclose(cp.points, [[0.005, -0.004, 0.125], [0.01, 0.0, 0.125]], atol=1e-12)
    np.testing.assert_allclose(cp.distances, [-0.005, 0.035], atol=1e-12)
    np.testing.assert_allclose(cp.normals, [[0, 0, 1], [0, 0, 1]], atol=1e-12)
    # on the axis inside: nearer to the cap than to the side? no, 2.1 cm to the side
    cp = cyl.closest_points([[0.0, 0.0, 0.0]])
    assert cp.distances[0] == pytest.approx(-apothem)


def test_sphere_closest_points_match_analytic(objects):
    sphere = objects["sphere"]
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(300, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.005, 0.09, (300, 1))
    cp = sphere.closest_points(r * dirs)
    np.testing.assert_allclose(cp.points, 0.038 * dirs, atol=1e-4)
    np.testing.assert_allclose(cp.distances, r[:, 0] - 0.038, atol=1e-4)
    np.testing.assert_allclose(cp.normals, dirs, atol=1e-2)
    # answered for the true sphere, even between it and its inscribed faceted mesh
    tri = sphere.mesh.triangles[:20]
    centre = tri.mean(axis=1)
    q = (0.038 - 1e-6) * centre / np.linalg.norm(centre, axis=1, keepdims=True)
    cp = sphere.closest_points(q)
    np.testing.assert_allclose(cp.distances, -1e-6, atol=1e-12)
    assert not sphere.mesh.contains(q).any()


@pytest.mark.parametrize("name", KNOWN_OBJECT_IDS)
def test_closest_points_exact_against_brute_force_and_signs(objects, name):
    obj = objects[name]
    q = shell_points(obj.mesh, 150, 0.05, seed=7)
    cp = obj.closest_points(q)
    np.testing.assert_allclose(np.linalg.norm(cp.normals, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(
        np.abs(cp.distances), np.linalg.norm(q - cp.points, axis=1), atol=1e-12
    )
    ref = brute_force_closest(obj.mesh, q)
    error = np.linalg.norm(cp.points - ref, axis=1)
    if name == "sphere":
        # answered for the true sphere; its 642-vertex icosphere mesh lies within 0.17 mm
        # of it, so distances agree to that gap and points to a fraction of an edge
        # (3.7 mm), except deep inside, where many mesh faces are nearly equidistant
        assert error[cp.distances > -0.02].max() < 2e-3
        ref_d = np.linalg.norm(q - ref, axis=1)
        np.testing.assert_allclose(np.abs(cp.distances), ref_d, atol=2e-4)
    else:
        assert error.max() < 1e-9
    near = np.abs(cp.distances) < 0.02
    inside = obj.mesh.contains(q[near])
    np.testing.assert_array_equal(cp.distances[near] < 0, inside)


def test_general_mesh_path_is_exact_on_a_non_convex_mesh():
    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.03)
    obj = object_from_mesh(ring.vertices, ring.faces, "ring")
    q = shell_points(ring, 300, 0.05, seed=3)
    cp = obj.closest_points(q)
    np.testing.assert_allclose(cp.points, brute_force_closest(ring, q), atol=1e-9)
    np.testing.assert_array_equal(cp.distances < 0, ring.contains(q))
    np.testing.assert_allclose(np.linalg.norm(cp.normals, axis=1), 1.0, atol=1e-9)
    # the same queries in another order (other seeds of the face scan) agree
    again = obj.closest_points(q[::-1])
    np.testing.assert_allclose(again.points[::-1], cp.points, atol=1e-15)
    # points with many nearest faces: the hole's centre and axis, inside the wall
    ties = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.02], [0.03, 0.0, 0.0]])
    cp = obj.closest_points(ties)
    ref = np.linalg.norm(ties - brute_force_closest(ring, ties), axis=1)
    np.testing.assert_allclose(np.abs(cp.distances), ref, atol=1e-12)
    assert cp.distances[0] > 0 and cp.distances[2] < 0


def test_general_mesh_path_matches_primitives(objects):
    for name in ("small_box", "small_cylinder"):
        primitive = objects[name]
        general = object_from_mesh(primitive.mesh.vertices, primitive.mesh.faces, name)
        for seed in (1, 2):
            q = shell_points(primitive.mesh, 300, 0.05, seed=seed)
            a, b = primitive.closest_points(q), general.closest_points(q)
            np.testing.assert_allclose(b.points, a.points, atol=1e-9)
            np.testing.assert_allclose(b.distances, a.distances, atol=1e-9)
            np.testing.assert_allclose(b.normals, a.normals, atol=1e-6)


def test_batch_shapes_and_point_validation(objects):
    obj = objects["cube"]
    q = np.zeros((2, 5, 3))
    cp = obj.closest_points(q)
    assert cp.points.shape == (2, 5, 3) and cp.normals.shape == (2, 5, 3)
    assert cp.distances.shape == (2, 5)
    np.testing.assert_allclose(cp.distances, -0.0365)
    assert obj.closest_points(np.zeros((0, 3))).distances.shape == (0,)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        obj.closest_points(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        obj.closest_points([[0.0, np.nan, 0.0]])


def test_nearest_vertex_distances_sorted_and_brute_force(objects):
    rng = np.random.default_rng(4)
    for name in ("small_box", "small_cylinder", "sphere"):
        obj = objects[name]
        q = rng.uniform(-0.1, 0.1, (3, 4, 3))
        all_d = np.sort(np.linalg.norm(q[..., None, :] - obj.vertices, axis=-1), axis=-1)
        for k in (1, 5, len(obj.vertices)):
            d = obj.nearest_vertex_distances(q, k)
            assert d.shape == (3, 4, k)
            assert np.all(np.diff(d, axis=-1) >= 0)
            np.testing.assert_allclose(d, all_d[..., :k], atol=1e-12)
    box = objects["small_box"]
    for bad in (0, 9, 2.5):
        with pytest.raises(ValueError, match="k must be"):
            box.nearest_vertex_distances(np.zeros(3), bad)


def test_brute_force_vertex_distances_are_the_k_d_tree_bits(objects):
    # the boxes (8 vertices) skip the k-d tree; the answer must not change by a bit
    rng = np.random.default_rng(5)
    box = objects["small_box"]
    assert len(box.vertices) <= BRUTE_FORCE_VERTICES
    q = rng.normal(scale=0.1, size=(200, 6, 3))
    for k in (1, 3, 8):
        tree, _ = box._vertex_tree.query(q.reshape(-1, 3), k=k)
        np.testing.assert_array_equal(
            box.nearest_vertex_distances(q, k), np.reshape(tree, (200, 6, k))
        )


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_load_mesh_files_keep_their_frame_and_scale(tmp_path, suffix):
    mesh = trimesh.creation.box(extents=(40.0, 20.0, 10.0))  # millimetres
    mesh.apply_translation((100.0, 0.0, 0.0))
    path = tmp_path / f"part{suffix}"
    mesh.export(path)
    obj = load_object(str(path), scale=0.001)
    assert obj.name == "part"
    np.testing.assert_allclose(2 * obj.half_extents, [0.04, 0.02, 0.01], atol=1e-9)
    np.testing.assert_allclose(obj.aabb_center, [0.1, 0.0, 0.0], atol=1e-9)
    assert len(obj.vertices) == 8  # duplicate STL vertices merged
    cp = obj.closest_points([[0.1, 0.0, 0.02], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(
        cp.points, [[0.1, 0, 0.005], [0.1, 0, 0.005], [0.08, 0, 0]], atol=1e-9
    )
    np.testing.assert_allclose(cp.distances, [0.015, -0.005, 0.08], atol=1e-9)
    assert load_object(path, scale=0.001).characteristic_length == pytest.approx(
        obj.characteristic_length
    )


def test_inverted_winding_is_made_outward():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    obj = object_from_mesh(box.vertices, box.faces[:, ::-1], "inverted")
    cp = obj.closest_points([[0.0, 0.0, 0.01], [0.0, 0.0, 0.1]])
    np.testing.assert_allclose(cp.distances, [-0.04, 0.05], atol=1e-12)
    np.testing.assert_allclose(cp.normals, [[0, 0, 1], [0, 0, 1]], atol=1e-12)


def test_bad_object_specs_raise_object_error(tmp_path):
    with pytest.raises(ObjectError, match=r"unknown object id 'banana'.*small_box.*sphere"):
        load_object("banana")
    with pytest.raises(ObjectError, match="not found"):
        load_object(str(tmp_path / "missing.stl"))
    with pytest.raises(ObjectError, match=r"unsupported object mesh format '\.step'"):
        load_object(str(tmp_path / "part.step"))
    with pytest.raises(ObjectError, match="scale must be 1"):
        load_object("cube", scale=0.001)
    box_path = tmp_path / "box.stl"
    trimesh.creation.box().export(box_path)
    with pytest.raises(ObjectError, match="scale must be a positive"):
        load_object(box_path, scale=-1.0)
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ObjectError, match="cannot read object mesh"):
        load_object(str(garbage))
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    with pytest.raises(ObjectError, match="is empty"):
        load_object(str(empty))
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    with pytest.raises(ObjectError, match="NaN or infinite"):
        load_object(str(nan))
    open_box = trimesh.creation.box()
    open_box.update_faces(np.arange(len(open_box.faces) - 1))
    holed = tmp_path / "holed.stl"
    open_box.export(holed)
    # Not watertight is no longer a refusal (issue 11): the hole is filled, and said so.
    repaired = load_object(str(holed))
    assert repaired.repair.method == "holes filled" and repaired.mesh.is_watertight
    with pytest.raises(ObjectError, match="has 11 faces, more than the limit max_mesh_faces = 10"):
        load_object(str(holed), max_faces=10)


def test_bad_inline_meshes_raise_object_error():
    box = trimesh.creation.box()
    with pytest.raises(ObjectError, match="is empty"):
        object_from_mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), "empty")
    assert object_from_mesh(box.vertices, box.faces[:-2], "open").repair is not None
    with pytest.raises(ObjectError, match=r"cannot be repaired|degenerate"):
        object_from_mesh(
            [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 3]], "square"
        )
    bad = box.vertices.copy()
    bad[3, 1] = np.inf
    with pytest.raises(ObjectError, match="NaN or infinite"):
        object_from_mesh(bad, box.faces, "inf")
    with pytest.raises(ObjectError, match="face indices"):
        object_from_mesh(box.vertices, box.faces + 100, "indices")
    with pytest.raises(ObjectError, match=r"vertices must be \(V, 3\)"):
        object_from_mesh(box.vertices[:, :2], box.faces, "flat")
    with pytest.raises(ObjectError, match="integers"):
        object_from_mesh(box.vertices, box.faces.astype(float), "float faces")
