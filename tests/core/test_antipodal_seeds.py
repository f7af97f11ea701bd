"""Antipodal starting states (`antipodal_seeds`): a parallel jaw's straddling grasps, which
the annealer alone seldom finds (issue 11: the Panda's small-box plans were empty)."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.antipodal_seeds import antipodal_states, initial_states
from handoff_core.cost_models import HanderCostModel
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.params import HanderParams
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose


@pytest.fixture(scope="module")
def panda_hander():
    scene = load_scene("scenes/panda_to_jaco.yaml")
    return scene, HanderPlanner.from_scene(scene, "hander")


def on_table(scene, obj) -> np.ndarray:
    """X_BO of `obj` resting on the scene's table, in the hander's base frame."""
    return invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)


def cost_model(scene, planner, obj) -> HanderCostModel:
    params = HanderParams()
    space = GraspStateSpace.for_grasp(obj, planner.gripper)
    table = planner.table_in_object(on_table(scene, obj))
    return HanderCostModel(obj, planner.gripper, space, params.weights, params.vertex_k, table)


def seeded_contacts(cost: HanderCostModel, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """`n` antipodal states of `seed`, checked feasible, and their virtual contacts in O."""
    states = antipodal_states(cost, n, np.random.default_rng(seed))
    assert states.shape == (n, cost.space.dimension)
    assert np.all(cost.feasible(states))
    X_OG, _a, q = cost.grasps(states)
    return states, cost.contacts_in_object(X_OG, q)[0]


def test_the_seeds_put_the_pads_on_opposite_faces_clear_of_the_box(panda_hander):
    scene, planner = panda_hander
    box = load_object("small_box")  # 9.9 x 7.1 x 5.7 cm: the jaw (8 cm) spans only 7.1
    cost = cost_model(scene, planner, box)
    states, p_OC = seeded_contacts(cost, 8, 1)
    for pads in p_OC:  # the two pads' contacts, on the faces 7.1 cm apart (+-y)
        closest = box.closest_points(pads)
        assert np.all(np.abs(closest.distances) < 0.01)
        assert closest.normals[0] @ closest.normals[1] < -0.99
        assert np.allclose(np.abs(closest.normals[:, 1]), 1.0, atol=0.01)
    # better than the corner grasps the search found alone (eq 3.1: 6.0-6.3 there)
    assert np.all(cost(states) < 3.0)


def test_the_same_seed_gives_the_same_states_and_others_differ(panda_hander):
    scene, planner = panda_hander
    cost = cost_model(scene, planner, load_object("cube"))
    a = antipodal_states(cost, 4, np.random.default_rng(7))
    b = antipodal_states(cost, 4, np.random.default_rng(7))
    c = antipodal_states(cost, 4, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_only_a_description_that_asks_for_them_gets_them(panda_hander):
    scene, planner = panda_hander
    cube = load_object("cube")
    assert planner.gripper.antipodal_seeds  # a parallel jaw's default
    seeds = initial_states(cost_model(scene, planner, cube), 32, 1)
    assert seeds is not None and 1 <= seeds.shape[0] <= 32 // 4
    assert initial_states(cost_model(scene, planner, cube), 32, 1, restart=True) is not None
    kg3 = HanderPlanner.from_scene(load_scene(), "hander")
    # the under-actuated KG-3's first run anneals from random states as the thesis did;
    # only its restarts (a first run short of K) start some chains across the object
    assert not kg3.gripper.antipodal_seeds and kg3.gripper.antipodal_restarts
    kg3_cost = cost_model(load_scene(), kg3, cube)
    assert initial_states(kg3_cost, 32, 1) is None
    seeds = initial_states(kg3_cost, 32, 1, restart=True)
    assert seeds is not None and 1 <= seeds.shape[0] <= 32 // 4


def test_the_panda_plans_force_closure_grasps_on_the_small_box(panda_hander):
    """Seed 3 at n_h = 20,000 gave no grasp at all before (120 corner grasps, none in
    force closure); a tenth of that budget now gives K."""
    scene, planner = panda_hander
    box = load_object("small_box")
    plan = planner.plan(box, on_table(scene, box), HanderParams(n_iterations=2000, k=3, seed=3))
    assert len(plan.grasps) == 3
    assert all(g.hander.epsilon > 0.0 for g in plan.grasps)


def test_the_kg3_seeds_oppose_the_thumb_to_a_finger_across_the_large_box():
    """The KG-3's opposition pairs (thumb against index or pinkie, eq 3.5) across the
    large box (22.5 x 9.7 x 5.0 cm): the opposed pads on two parallel faces."""
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene, "hander")
    box = load_object("large_box")
    _states, p_OC = seeded_contacts(cost_model(scene, planner, box), 8, 2)
    names = planner.gripper.contact_names
    for pads in p_OC:
        closest = box.closest_points(pads)
        opposed = [
            (a, b)
            for a, b in planner.gripper.opposition_pairs
            if abs(closest.distances[a]) < 0.01
            and abs(closest.distances[b]) < 0.01
            and closest.normals[a] @ closest.normals[b] < -0.99
        ]
        assert opposed, [names[c] for c in np.flatnonzero(np.abs(closest.distances) < 0.01)]


def test_the_kg3_restarts_find_force_closure_grasps_of_the_large_box(monkeypatch):
    """Seed 2 at n_h = 70,000: the first run's 120 candidates all fail (NO_FORCE_CLOSURE
    but for a few) and so do the restarts' from random states; restarted across the box,
    the plan has grasps in force closure."""
    from handoff_core import hander_planner

    scene = load_scene()
    planner = HanderPlanner.from_scene(scene, "hander")
    box = load_object("large_box")
    params = HanderParams(n_iterations=70_000, k=6, seed=2)
    plan = planner.plan(box, on_table(scene, box), params)
    assert len(plan.grasps) >= 2
    assert all(g.hander.epsilon > 0.0 for g in plan.grasps)
    never = HanderPlanner.from_scene(scene, "hander")
    monkeypatch.setattr(hander_planner, "initial_states", lambda *a, **k: None)
    assert len(never.plan(box, on_table(scene, box), params).grasps) < len(plan.grasps)
