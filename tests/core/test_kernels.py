"""The compiled kernels (handoff_core.kernels) against the numpy reference.

Speed never changes results unseen: on fixed states and seeds both backends give the
same costs, the same collision verdicts and the same ranked hander grasps; a mesh's
voxel field agrees with the exact query within its voxel size.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from handoff_core import kernels
from handoff_core.cost_models import HanderCostModel, ReceiverCostModel
from handoff_core.errors import PlanningError
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderPlanner
from handoff_core.heuristics import HeuristicWeights
from handoff_core.objects import KNOWN_OBJECT_IDS, load_object, object_from_mesh
from handoff_core.obstacles import HanderObstacle
from handoff_core.params import HanderParams
from handoff_core.paths import config_path
from handoff_core.place_clearance import place_planes
from handoff_core.scene import DEFAULT_SCENE, load_scene
from handoff_core.transforms import invert_pose, make_pose


@pytest.fixture(scope="module")
def scene_planner():
    scene = load_scene(DEFAULT_SCENE)
    return scene, HanderPlanner.from_scene(scene, "hander")


def _pose(scene, obj):
    return invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)


def _models(scene, planner, obj, weights=None):
    weights = weights or HeuristicWeights()
    X_BO = _pose(scene, obj)
    table = scene.table.top_plane_in(scene.arm("hander").X_WB @ X_BO)
    space = GraspStateSpace.for_grasp(obj, planner.gripper)
    return space, {
        b: HanderCostModel(obj, planner.gripper, space, weights, 8, table, backend=b)
        for b in ("numpy", "compiled")
    }


def _receiver_models(obj, gripper, space, hander, **kw):
    """The receiver's cost model around `hander`, by backend ("numpy", "compiled")."""
    return {
        b: ReceiverCostModel(
            obj,
            gripper,
            space,
            hander,
            weights=HeuristicWeights(),
            vertex_k=8,
            target_angle=np.pi,
            clearance=0.005,
            backend=b,
            **kw,
        )
        for b in ("numpy", "compiled")
    }


@pytest.mark.parametrize("name", KNOWN_OBJECT_IDS)
def test_compiled_costs_and_collisions_equal_the_reference(scene_planner, name):
    scene, planner = scene_planner
    obj = load_object(name)
    space, models = _models(scene, planner, obj)
    s = space.random(600, np.random.default_rng(7))
    ref, fast = models["numpy"], models["compiled"]
    np.testing.assert_allclose(fast(s), ref(s), rtol=1e-12, atol=1e-12)
    feasible = ref.feasible(s)
    assert 0 < feasible.sum() < len(s)  # both verdicts occur
    np.testing.assert_array_equal(fast.feasible(s), feasible)
    X_OG, _, q = ref.grasps(s[:50])
    np.testing.assert_allclose(fast.grasps(s[:50])[0], X_OG, atol=1e-15)
    np.testing.assert_allclose(fast.grasps(s[:50])[2], q, atol=1e-15)


@pytest.mark.parametrize("gripper_file", ["grippers/kg3.yaml", "grippers/panda_hand.yaml"])
def test_compiled_collisions_skip_only_links_that_cannot_fail(scene_planner, gripper_file):
    """The compiled tests place each link's samples by the link's pose and skip a link
    whose samples' sphere cannot fail the test (clear of the object, the table, the
    hander's hand; above a place plane): on grasps swept out from the object (so any
    one link may be the only one that touches), on a table raised to cut through the
    hands, and for the receiver around a hander's hand, the verdicts are the reference's."""
    scene, _ = scene_planner
    gripper = load_gripper(config_path(gripper_file))
    rng = np.random.default_rng(11)
    for name in ("cube", "large_cylinder"):
        obj = load_object(name)
        space = GraspStateSpace.for_grasp(obj, gripper)
        X_BO = _pose(scene, obj)
        n_O, h = scene.table.top_plane_in(scene.arm("hander").X_WB @ X_BO)
        for table in ((n_O, h), (n_O, h + 0.04)):
            models = {
                b: HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, table, backend=b)
                for b in ("numpy", "compiled")
            }
            X_OG, _, q = models["numpy"].grasps(space.random(1500, rng))
            X_OG[:, :3, 3] *= rng.uniform(0.8, 1.8, (len(X_OG), 1))
            verdict = models["numpy"].collides(X_OG, q)
            assert 0.1 < verdict.mean() < 0.9  # both verdicts, often
            np.testing.assert_array_equal(models["compiled"].collides(X_OG, q), verdict)
        # the receiver's test: inside the object, the place planes, the hander's hand
        top = float(obj.half_extents[2]) + 0.02
        X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, top]))
        hander = HanderObstacle(gripper, X_OGh, gripper.q_open)
        receivers = _receiver_models(
            obj, gripper, space, hander, place_planes=place_planes(obj, np.eye(3))
        )
        X_OG, _, q = receivers["numpy"].grasps(space.random(1500, rng))
        X_OG[:, :3, 3] *= rng.uniform(0.8, 1.8, (len(X_OG), 1))
        verdict = receivers["numpy"].collides(X_OG, q)
        assert 0.1 < verdict.mean() < 0.9
        np.testing.assert_array_equal(receivers["compiled"].collides(X_OG, q), verdict)


def _ellipsoid():
    """A 1,280-face mesh (the voxel field's query, `kernels.SHAPE_GRID`)."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.vertices *= [1.0, 0.8, 0.6]
    return object_from_mesh(mesh.vertices, mesh.faces, "ellipsoid")


@pytest.mark.parametrize("name", ["cube", "large_cylinder", "sphere", "ellipsoid"])
def test_a_ball_off_the_object_holds_no_point_inside_it(name):
    """`ball_outside` skips a link only when no point of its samples' ball can be inside
    the object by `_inside`'s own distance (the Lipschitz bound): balls of random centres
    and radii around each kind of shape, each filled with points; both answers occur."""
    from handoff_core import kernels

    obj = _ellipsoid() if name == "ellipsoid" else load_object(name)
    ks = obj.kernel_shape
    kind, prm, table = int(ks.kind), np.asarray(ks.prm, float), np.asarray(ks.table, float)
    rng = np.random.default_rng(3)
    size = 2.0 * float(np.max(obj.half_extents))  # `_inside`'s bounding sphere and box
    radius2 = size**2
    center, half = np.zeros(3), np.full(3, size)
    answers = []
    for _ in range(400):
        c = rng.uniform(-1.8, 1.8, 3) * obj.half_extents
        reach = rng.uniform(0.002, 0.03)
        margin = rng.choice([-0.002, 0.0, 0.001])
        off = kernels.ball_outside(kind, prm, table, *c, reach, margin)
        answers.append(off)
        if not off:
            continue
        u = rng.normal(size=(200, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        p = np.vstack([c + reach * rng.uniform(0, 1, (200, 1)) ** (1 / 3) * u, c + reach * u])
        assert not any(
            kernels._inside(*x, radius2, center, half, kind, prm, table, margin) for x in p
        )
    assert 0.1 < np.mean(answers) < 0.9


def _without_culling(args: tuple) -> tuple:
    """Collision test arguments (`kernels.collisions`, `pair_kernels.receiver_collisions`:
    r_LB eighth) with every link's bounding sphere grown to 1 km: no link is skipped."""
    return (*args[:7], np.full_like(args[7], 1e3), *args[8:])


def _assert_culling_keeps_verdicts(collisions, model, space, rng) -> None:
    """`collisions` (a compiled test taking `model.fused_args()[2]`) on 1,500 random grasps
    pushed out by 0.8-1.8x: mixed verdicts, and the same with no link culled."""
    X_OG, _, q = model.grasps(space.random(1500, rng))
    X_OG[:, :3, 3] *= rng.uniform(0.8, 1.8, (len(X_OG), 1))
    X_OG = np.ascontiguousarray(X_OG)
    args = model.fused_args()[2]
    verdict = collisions(X_OG, q, *_without_culling(args))
    assert 0.1 < verdict.mean() < 0.9
    np.testing.assert_array_equal(collisions(X_OG, q, *args), verdict)


def test_link_culling_never_changes_a_verdict_on_a_mesh_or_a_sphere(scene_planner):
    """The compiled tests skip links by the bounding spheres and by the voxel field's
    and the sphere's distance (`ball_outside`); with no link skipped they give the same
    verdicts, for the hander and for the receiver around a hander's hand. (On a mesh
    the numpy reference queries the mesh exactly, so it may differ within a voxel.)"""
    from handoff_core import kernels, pair_kernels

    scene, planner = scene_planner
    gripper = planner.gripper
    rng = np.random.default_rng(5)
    for obj in (_ellipsoid(), load_object("sphere")):
        space, models = _models(scene, planner, obj)
        _assert_culling_keeps_verdicts(kernels.collisions, models["compiled"], space, rng)
        top = float(obj.half_extents[2]) + 0.02
        X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, top]))
        hander = HanderObstacle(gripper, X_OGh, gripper.q_open)
        receiver = _receiver_models(obj, gripper, space, hander)["compiled"]
        _assert_culling_keeps_verdicts(pair_kernels.receiver_collisions, receiver, space, rng)


def test_compiled_costs_without_the_optional_terms(scene_planner):
    scene, planner = scene_planner
    obj = load_object("small_cylinder")
    weights = HeuristicWeights(k_c=0.0, k_o=0.0)
    space, models = _models(scene, planner, obj, weights)
    s = space.random(200, np.random.default_rng(1))
    np.testing.assert_allclose(models["compiled"](s), models["numpy"](s), rtol=1e-12)


def test_compiled_receiver_costs_equal_the_reference(scene_planner):
    _, planner = scene_planner
    obj = load_object("cube")
    gripper = planner.gripper
    space = GraspStateSpace.for_grasp(obj, gripper)
    X_OGh, _ = space.to_grasps(np.array([[0.0, 0.9, 0.0, -0.5, 0.0, 0.0, 0.2, 0.2]]))
    hander = HanderObstacle(gripper, X_OGh[0], gripper.q_open)
    models = _receiver_models(obj, gripper, space, hander)
    s = space.random(400, np.random.default_rng(3))
    np.testing.assert_allclose(models["compiled"](s), models["numpy"](s), rtol=1e-12)
    feasible = models["numpy"].feasible(s)
    assert 0 < feasible.sum() < len(s)
    np.testing.assert_array_equal(models["compiled"].feasible(s), feasible)


@pytest.mark.parametrize("name", ["small_box", "sphere"])
def test_same_seed_same_plan_on_both_backends(scene_planner, name):
    scene, planner = scene_planner
    obj = load_object(name)
    plans = {
        b: planner.plan(
            obj, _pose(scene, obj), HanderParams(n_iterations=6000, k=3, seed=0, backend=b)
        )
        for b in ("numpy", "compiled")
    }
    ref, fast = plans["numpy"], plans["compiled"]
    assert fast.stats["best_cost"] == pytest.approx(ref.stats["best_cost"], rel=1e-6)
    assert len(fast.grasps) == len(ref.grasps) > 0
    for a, b in zip(fast.grasps[:3], ref.grasps[:3], strict=True):
        assert a.hander.cost == pytest.approx(b.hander.cost, rel=1e-6)
        np.testing.assert_allclose(a.hander.X_OG, b.hander.X_OG, atol=1e-9)


def test_unknown_backend_is_refused():
    with pytest.raises(PlanningError, match="backend"):
        HanderParams(backend="cuda").validate()


def test_primitives_compiled_query_is_the_reference_bit_for_bit():
    """The primitives' compiled query (which closing and the GWS take through
    `closest_points`) gives the numpy reference's bits, inside, outside, on faces,
    edges and corners."""
    rng = np.random.default_rng(0)
    for name in KNOWN_OBJECT_IDS:
        obj = load_object(name)
        h = np.asarray(obj.half_extents)
        q = np.concatenate([
            rng.uniform(-0.15, 0.15, (3000, 3)),
            rng.choice([-1.0, 0.0, 1.0], (600, 3)) * h,  # centre, faces, edges, corners
            rng.uniform(-1.0, 1.0, (600, 3)) * h * (1.0 + 1e-9 * rng.choice([-1, 1], (600, 3))),
        ])  # fmt: skip
        ref = obj.reference_closest_points(q)
        for got in (obj.closest_points(q), obj.fast_closest_points(q)):
            np.testing.assert_array_equal(got.distances, ref.distances)
            np.testing.assert_array_equal(got.normals, ref.normals)
            np.testing.assert_array_equal(got.points, ref.points)


def test_mesh_voxel_field_agrees_with_the_exact_query_within_a_voxel():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)  # 1,280 faces
    mesh.vertices *= [1.0, 0.8, 0.6]  # an ellipsoid: no analytic shortcut
    obj = object_from_mesh(mesh.vertices, mesh.faces, "ellipsoid")
    shape = obj.kernel_shape
    cell = shape.prm[3]
    lo = shape.prm[:3]
    hi = lo + cell * (shape.prm[4:7] - 1)
    q = np.random.default_rng(2).uniform(lo, hi, (5000, 3))
    exact, fast = obj.closest_points(q), obj.fast_closest_points(q)
    err = np.abs(fast.distances - exact.distances)
    assert err.max() < cell
    inside = exact.distances < -cell
    assert inside.any() and np.all(fast.distances[inside] < 0)  # deep points stay inside
    near = np.abs(exact.distances) < 0.01
    cos = np.sum(fast.normals[near] * exact.normals[near], axis=1)
    assert np.percentile(cos, 95) > np.cos(np.radians(10))
    # the grid's nodes are exact
    node = lo + cell * np.array([3, 5, 7])
    d_node = obj.fast_closest_points(node[None]).distances[0]
    assert d_node == pytest.approx(obj.closest_points(node[None]).distances[0], abs=1e-12)


def test_a_cache_from_other_sources_is_dropped_before_the_warm_up(tmp_path):
    from handoff_core import kernels

    names = {p.name for p in kernels.compiled_sources()}
    assert {"kernels.py", "pair_kernels.py", "annealing_block.py", "ik_kernel.py"} <= names
    assert "cli.py" not in names
    cached = [tmp_path / "kernels.collisions-553.py311.nbi", tmp_path / "kernels.x.nbc"]
    for f in cached:
        f.write_bytes(b"cached")
    (tmp_path / "other.pyc").write_bytes(b"kept")
    stamp = tmp_path / kernels.CACHE_STAMP
    stamp.write_text("abc\n")
    assert kernels.drop_stale_cache(tmp_path, "abc") == 0  # compiled from these sources
    assert all(f.is_file() for f in cached)
    assert kernels.drop_stale_cache(tmp_path, "def") == 2  # a source changed
    assert not any(f.exists() for f in cached) and not stamp.exists()
    assert (tmp_path / "other.pyc").is_file()
    cached[0].write_bytes(b"cached")
    assert kernels.drop_stale_cache(tmp_path, "abc") == 1  # no stamp: not known to be fresh


def test_a_mesh_is_queried_exactly_where_the_closing_needs_it():
    """`closest_points_near`: exact wherever the distance is at most `within`; elsewhere
    a lower bound of it above `within`, on points inside, near, around and far outside
    the mesh (and its voxel grid)."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.vertices *= [1.0, 0.8, 0.6]
    obj = object_from_mesh(mesh.vertices, mesh.faces, "ellipsoid")
    rng = np.random.default_rng(5)
    surface = mesh.sample(2000, seed=5)
    q = np.concatenate([
        rng.uniform(-0.2, 0.2, (3000, 3)),
        surface + rng.normal(0.0, 0.002, surface.shape),  # within a few voxels of it
    ])  # fmt: skip
    exact = obj.closest_points(q)
    for within in (0.0, 0.001, 0.01):
        got = obj.closest_points_near(q, within)
        near = exact.distances <= within
        assert near.sum() > 100 and (~near).sum() > 100
        np.testing.assert_array_equal(got.distances[near], exact.distances[near])
        np.testing.assert_array_equal(got.points[near], exact.points[near])
        np.testing.assert_array_equal(got.normals[near], exact.normals[near])
        assert np.all(got.distances[~near] > within)
        assert np.all(got.distances[~near] <= exact.distances[~near])


def test_closing_on_a_mesh_is_that_of_the_exact_query(scene_planner):
    """The closing asks only for signs and contacts within its tolerance: through the
    voxel field's bound it closes, touches and penetrates as with the exact query alone."""
    from handoff_core.closing import ClosingParams, FingerCloser

    _, planner = scene_planner
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.vertices *= [1.0, 0.8, 0.6]
    obj = object_from_mesh(mesh.vertices, mesh.faces, "ellipsoid")

    class ExactOnly:
        """The same object answering every query exactly."""

        def __getattr__(self, name):
            return getattr(obj, name)

        def closest_points_near(self, p, within):
            return obj.closest_points(p)

    gripper = planner.gripper
    space = GraspStateSpace.for_grasp(obj, gripper)
    states = space.random(600, np.random.default_rng(2))
    free = HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, None).feasible(states)
    X_OG, a = space.to_grasps(states[free][:40])  # pre-grasps clear of the mesh
    closer = FingerCloser(gripper, ClosingParams())
    q0 = gripper.joint_positions(a)
    fast = closer.close(obj, X_OG, q0)
    ref = closer.close(ExactOnly(), X_OG, q0)
    np.testing.assert_array_equal(fast.q, ref.q)
    np.testing.assert_array_equal(fast.penetration, ref.penetration)
    assert sum(len(c) for c in ref.contacts) > 20
    for c_fast, c_ref in zip(fast.contacts, ref.contacts, strict=True):
        assert [c.link for c in c_fast] == [c.link for c in c_ref]
        for u, v in zip(c_fast, c_ref, strict=True):
            np.testing.assert_array_equal(u.p_OC, v.p_OC)
            np.testing.assert_array_equal(u.n_OC, v.n_OC)


def test_vertex_grid_scan_gives_the_full_scan_c_v_to_the_bit():
    """c_v (eq 3.4) from a cell's candidates, nearest to the cell's centre first and
    those that cannot be nearer skipped, is the full scan's to the bit: points near the
    surface, in the grid's padding and outside the grid, on three meshes, one dense
    enough to have crowded cells (only their k nearest first, `SORTED_CANDIDATES`)."""
    rng = np.random.default_rng(3)
    dense = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    dense.vertices *= [1.0, 0.8, 0.6]
    objects = [load_object("sphere"), load_object("small_cylinder")]
    objects.append(object_from_mesh(dense.vertices, dense.faces, "dense ellipsoid"))
    kinds = set()
    for obj in objects:
        grid = obj.vertex_grid(8)
        assert grid is not None
        first = grid.dist[: grid.indptr[1]]
        assert np.array_equal(first[:8], np.sort(first)[:8])  # the 8 nearest first
        radius = float(np.max(np.linalg.norm(obj.vertices, axis=1)))
        directions = rng.normal(size=(3000, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        p_O = directions * rng.uniform(0.0, radius + 0.15, (3000, 1))
        p_O[:300] = obj.vertices[rng.integers(0, len(obj.vertices), 300)]  # exact ties
        p_O = np.ascontiguousarray(p_O.reshape(500, 6, 3))
        n_O = np.ascontiguousarray(np.broadcast_to([0.0, 0.0, 1.0], p_O.shape))
        ks = obj.kernel_shape
        args = (int(ks.kind), ks.prm, ks.table, np.ascontiguousarray(obj.vertices), 8,
                np.zeros((0, 2), dtype=np.int64), np.array([0.0, 0.0, 1.0, 0.0]))  # fmt: skip
        gridded = kernels.hander_costs(p_O, n_O, *args, grid.prm, grid.indptr, grid.rows, grid.dist)
        full = kernels.hander_costs(p_O, n_O, *args, *kernels.NO_VERTEX_GRID)
        np.testing.assert_array_equal(gridded[0], full[0])
        cells = [kernels._cell_of(*p, grid.prm)[0] for p in p_O.reshape(-1, 3)]
        assert 0.2 < np.mean([c >= 0 for c in cells]) < 0.95  # inside and outside the grid
        counts = np.diff(grid.indptr)[[c for c in cells if c >= 0]]
        kinds |= set(counts <= kernels.SORTED_CANDIDATES)
    assert kinds == {True, False}  # sorted cells and crowded ones were both scanned
