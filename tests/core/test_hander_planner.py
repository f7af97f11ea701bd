"""Algorithm 1 steps 1-2 on the default scene: ranked, IK-feasible, force-closure grasps."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from handoff_core.cli import main as cli_main
from handoff_core.errors import PlanningError
from handoff_core.evaluation.methods import METHODS
from handoff_core.hander_planner import HANDOFF_IK_REASON, HanderParams, HanderPlanner
from handoff_core.heuristics import HeuristicWeights
from handoff_core.objects import load_object
from handoff_core.params import RANGES, ParameterError
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose


@pytest.fixture(scope="module")
def setup():
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene, "hander")
    return scene, planner


def base_pose(scene, obj):
    return invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)


def test_plan_cube(setup):
    scene, planner = setup
    obj = load_object("cube")
    X_BO = base_pose(scene, obj)
    plan = planner.plan(obj, X_BO, HanderParams(n_iterations=6000, k=4, seed=1))
    assert len(plan.grasps) == 4
    qualities = [g.q_h for g in plan.grasps]
    assert qualities == sorted(qualities, reverse=True)
    best = plan.grasps[0].hander
    assert best.ik_feasible and best.epsilon > 0
    # the IK solution reaches the grasp
    X_BG = planner.arm.fk(best.q_arm)
    np.testing.assert_allclose(X_BG[:3, 3], (X_BO @ best.X_OG)[:3, 3], atol=2e-3)
    # no grasp penetrates the table: palm and links above the table top
    n_O, h = planner.table_in_object(X_BO)
    for g in plan.grasps:
        p_G = planner.gripper.surface_points(g.hander.q_fingers)
        p_O = p_G @ g.hander.X_OG[:3, :3].T + g.hander.X_OG[:3, 3]
        assert (p_O @ n_O).min() >= h - 1e-6


def test_same_seed_same_plan(setup):
    scene, planner = setup
    obj = load_object("sphere")
    X_BO = base_pose(scene, obj)
    params = HanderParams(n_iterations=3000, k=2, seed=7)
    a = planner.plan(obj, X_BO, params)
    b = planner.plan(obj, X_BO, params)
    assert [g.hander.cost for g in a.grasps] == [g.hander.cost for g in b.grasps]
    np.testing.assert_array_equal(a.grasps[0].hander.X_OG, b.grasps[0].hander.X_OG)


@pytest.mark.parametrize(
    ("params", "name", "needle"),
    [
        (dict(n_iterations=0), "n_iterations", "n_iterations must be in"),
        (dict(n_iterations=10, k=20), "k", "must not exceed n_iterations"),
        (dict(k=0), "k", "k must be in"),
        (dict(n_chains=0), "n_chains", "n_chains must be in"),
        (dict(n_iterations=20), "n_chains", "n_chains (32) must not exceed"),
        (dict(gws_mu=0.0), "gws_mu", "gws_mu must be in"),
        (dict(avoid_radius=float("nan")), "avoid_radius", "avoid_radius"),
        (dict(handoff_ik=1), "handoff_ik", "handoff_ik must be True or False"),
        (dict(handoff_retreat=-0.1), "handoff_retreat", "handoff_retreat must be in"),
    ],
)
def test_bad_parameters(setup, params, name, needle):
    scene, planner = setup
    obj = load_object("cube")
    with pytest.raises(ParameterError, match=re.escape(needle)) as refused:
        planner.plan(obj, base_pose(scene, obj), HanderParams(**params))
    assert refused.value.name == name


def test_node_ranges_are_the_core_ranges():
    # the one validator: what RANGES accepts at its bounds, validate() accepts
    low = {name: r.low for name, r in RANGES.items() if name in HanderParams.__dataclass_fields__}
    HanderParams(**{**low, "k": 1, "n_chains": 1, "n_iterations": 1}).validate()
    with pytest.raises(ParameterError):
        HanderParams(gws_cone_edges=RANGES["gws_cone_edges"].high + 1).validate()


def test_rejected_candidates_carry_codes(setup):
    scene, planner = setup
    obj = load_object("cube")
    plan = planner.plan(obj, base_pose(scene, obj), HanderParams(n_iterations=3000, k=4, seed=3))
    assert plan.rejected, "a small n leaves some candidates without force closure"
    for r in plan.rejected:
        assert r.rejected and r.rejection_code in (
            RejectionCode.PENETRATES_OBJECT,
            RejectionCode.NO_IK,
            RejectionCode.NO_FORCE_CLOSURE,
        )
        assert r.rejection_reason
    for g in plan.grasps:
        assert not g.hander.rejected and g.hander.rejection_code == RejectionCode.NONE
    doc = plan.to_dict()
    assert {d["rejection_code"] for d in doc["rejected"]} == {
        r.rejection_code.name for r in plan.rejected
    }
    assert all(d["reason"] for d in doc["rejected"])


def presents_independently(planner, X_OG: np.ndarray, retreat: float) -> bool:
    """Own ArmModel.ik calls (not the planner's): the palm at X_BO_handoff X_OG, then
    `retreat` [m] back along its axis, as the executive's presentable check asks."""
    X_BG = planner.X_BO_handoff @ X_OG
    ik = planner.arm.ik(X_BG, restarts=30, rng=np.random.default_rng(0))
    if not ik.success:
        return False
    np.testing.assert_allclose(planner.arm.fk(ik.q)[:3, 3], X_BG[:3, 3], atol=2e-3)
    X_BP = X_BG.copy()
    X_BP[:3, 3] -= retreat * X_BG[:3, 2]
    return planner.arm.ik(X_BP, ik.q, restarts=30, rng=np.random.default_rng(1)).success


def test_handoff_ik_keeps_only_grasps_the_arm_can_present(setup):
    # the default scene's handoff pose is one the arm reaches with some cube grasps only:
    # at the pick alone (the thesis) 3 of these 4 cannot present the cube (measured)
    scene, planner = setup
    obj = load_object("cube")
    X_BO = base_pose(scene, obj)
    params = HanderParams(n_iterations=3000, k=4, seed=1)
    off = planner.plan(obj, X_BO, replace(params, handoff_ik=False))
    retreat = params.handoff_retreat
    assert off.stats["handoff_ik"] == 0 and off.stats["handoff_ik_solves"] == 0
    assert not all(presents_independently(planner, g.hander.X_OG, retreat) for g in off.grasps)
    on = planner.plan(obj, X_BO, params)
    assert on.stats["handoff_ik"] == 1 and on.stats["handoff_ik_solves"] > 0
    assert len(on.grasps) == 4
    for g in on.grasps:
        assert g.hander.ik_feasible and g.hander.epsilon > 0
        assert presents_independently(planner, g.hander.X_OG, retreat)
    dropped = [r for r in on.rejected if r.rejection_reason == HANDOFF_IK_REASON]
    assert all(r.rejection_code is RejectionCode.NO_IK for r in dropped)
    assert on.stats["handoff_ik_rejected"] == len(dropped)
    # off is the thesis' planner: the same plan as one that does not know the handoff pose
    blind = HanderPlanner(planner.gripper, planner.arm, planner.table, planner.X_WB)
    assert not blind.checks_handoff_ik(params)
    same = blind.plan(obj, X_BO, params)
    assert [g.hander.cost for g in same.grasps] == [g.hander.cost for g in off.grasps]


def test_presents_from_the_hander_side_only(setup):
    # palm 5 cm from the object's origin at the handoff pose, its axis z_G along +x_W (the
    # hander's base behind it) or -x_W (reaching round from the receiver's side)
    _, planner = setup
    params = HanderParams()
    towards = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    X_OG = make_pose(towards, [-0.05, 0.0, 0.0])
    q = planner.presents(X_OG, params, rng=np.random.default_rng(0))
    assert q is not None
    X_BG = planner.X_BO_handoff @ X_OG
    np.testing.assert_allclose(planner.arm.fk(q)[:3, 3], X_BG[:3, 3], atol=2e-3)
    away = towards @ np.diag([-1.0, 1.0, -1.0])  # rotated by pi about y_G: z_G along -x_W
    assert planner.presents(make_pose(away, [0.05, 0.0, 0.0]), params) is None


def test_baseline_checks_the_ik_at_the_pick_only():
    assert METHODS["thesis"].hander_params().handoff_ik
    assert not METHODS["baseline"].hander_params().handoff_ik


def test_negative_weight_is_refused():
    with pytest.raises(PlanningError, match="k_o"):
        HeuristicWeights(k_o=-1.0)


def test_out_of_reach(setup):
    scene, planner = setup
    obj = load_object("cube")
    X_BO = base_pose(scene, obj)
    X_BO[0, 3] += 2.0
    with pytest.raises(PlanningError, match="reach"):
        planner.plan(obj, X_BO, HanderParams(n_iterations=1000, k=2))


def test_cli_json(capsys):
    argv = ["plan", "--object", "cube", "--n-hander", "3000", "--k-hander", "3", "--seed", "1"]
    status = cli_main([*argv, "--json", "--quiet"])
    assert status == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["object"] == "cube"
    assert [g["rank"] for g in doc["grasps"]] == [1, 2, 3]
    g = doc["grasps"][0]
    assert set(g) >= {"pose", "cost", "epsilon", "volume", "ik_feasible", "joints", "contacts"}
    assert len(g["pose"]["position"]) == 3 and len(g["pose"]["orientation"]) == 4
    assert abs(np.linalg.norm(g["pose"]["orientation"]) - 1.0) < 1e-9
    assert g["contacts"] and set(g["contacts"][0]) >= {"point", "normal"}
    assert set(doc["gws"]) == {"mu", "cone_edges", "torque_scale"}
    assert "annealing" in doc["timing"]
    assert doc["stats"]["handoff_ik"] == 1


def test_cli_handoff_ik_off(capsys):
    argv = ["plan", "--object", "cube", "--n-hander", "1000", "--k-hander", "1", "--quiet"]
    assert cli_main([*argv, "--handoff-ik", "off", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["stats"]["handoff_ik"] == 0 and doc["stats"]["handoff_ik_solves"] == 0


def test_cli_bad_input_exit_status(capsys):
    assert cli_main(["plan", "--object", "teapot", "--quiet"]) == 2
    assert "teapot" in capsys.readouterr().err
    assert cli_main(["plan", "--object", "cube", "--n-hander", "-3", "--quiet"]) == 2


def test_cli_pairs_json(capsys):
    status = cli_main(
        [
            "plan",
            "--object",
            "small_cylinder",
            "--pairs",
            "--n-hander",
            "5000",
            "--k-hander",
            "2",
            "--n-receiver",
            "3000",
            "--k-receiver",
            "2",
            "--json",
            "--quiet",
        ]
    )
    assert status == 0
    doc = json.loads(capsys.readouterr().out)
    grasps = doc["grasps"]
    assert len(grasps) == 2
    q_p = [g["Q_p"] for g in grasps]
    assert q_p == sorted(q_p, reverse=True)
    for g in grasps:
        assert g["Q_p"] == pytest.approx((g["Q_r"] + g["q_h"]) / 2)
        assert len(g["receivers"]) == 2
        r = g["receivers"][0]
        assert set(r) >= {"pose", "cost", "epsilon", "volume", "hull_intersects", "contacts"}
    assert "receivers" in doc["timing"]
