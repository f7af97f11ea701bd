"""The Franka Emika Panda from the URDF inside the pybullet package (issue 11): 7-DOF IK
in Pinocchio with its redundancy resolved toward a rest posture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from handoff_core.arm import load_arm

PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
REST = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # Franka's "ready" posture


@pytest.fixture(scope="module")
def panda():
    return load_arm(PANDA, "panda_hand")


def test_the_panda_is_a_seven_joint_arm_up_to_its_hand(panda):
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert panda.reach == pytest.approx(0.855, abs=0.02)  # shoulder to hand


def test_seven_dof_ik_reaches_the_pose_and_stays_near_the_rest_posture(panda):
    rng = np.random.default_rng(1)
    plain, rested = [], []
    for k in range(12):
        q_target = panda.clip(REST + rng.normal(0.0, 0.5, 7))
        X = panda.fk(q_target)
        free = panda.ik(X, rng=np.random.default_rng(k))
        near = panda.ik(X, rest=REST, rng=np.random.default_rng(k))
        assert free.success and near.success, (free.reason, near.reason)
        X_near = panda.fk(near.q)
        assert np.linalg.norm(X_near[:3, 3] - X[:3, 3]) <= 1e-3
        assert np.all(near.q >= panda.lower) and np.all(near.q <= panda.upper)
        plain.append(np.linalg.norm(free.q - REST))
        rested.append(np.linalg.norm(near.q - REST))
    # the redundancy goes to the rest posture: closer to it than the target's own joints
    assert np.median(rested) < 0.5 * np.median(plain)
    assert np.median(rested) < 1.2


def test_the_panda_dh_description_is_the_pybullet_urdf(panda):
    from handoff_core.gripper import load_gripper
    from handoff_core.paths import config_path
    from handoff_core.robot_description import dh_forward, load_arm_description

    described = load_arm_description(config_path("robots/panda.yaml"))
    flange = load_arm(PANDA, "panda_link8")
    hand = load_gripper(config_path("grippers/panda_hand.yaml"))
    assert [j.name for j in described.joints] == panda.joint_names
    np.testing.assert_allclose([j.lower for j in described.joints], panda.lower)
    np.testing.assert_allclose([j.upper for j in described.joints], panda.upper)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(panda.lower, panda.upper)
        X_Bn = dh_forward(described, q)
        np.testing.assert_allclose(X_Bn, flange.fk(q), atol=1e-9)
        # the mount puts G on panda_hand's frame, as the hand description does
        np.testing.assert_allclose(X_Bn @ described.X_nG, panda.fk(q), atol=1e-9)
    assert hand.palm_link == "panda_hand"


def test_the_panda_collision_model_is_its_meshes_as_coal_bvhs():
    from handoff_core.motion.collision import load_arm_geometry

    arm = [f"panda_joint{i}" for i in range(1, 8)]
    fingers = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    geometry = load_arm_geometry(PANDA, arm, "panda_hand", fingers, ["panda_leftfinger"])
    kinds = {type(o.geometry).__name__ for o in geometry.geometry.geometryObjects}
    assert kinds == {"BVHModelOBBRSS"} and len(geometry.geometry.geometryObjects) == 11


def test_a_new_finger_posture_reuses_the_parsed_urdf_and_an_edited_file_is_read_again(tmp_path):
    from handoff_core.motion import collision

    arm = [f"panda_joint{i}" for i in range(1, 8)]
    urdf = tmp_path / "franka_panda" / "panda.urdf"
    urdf.parent.mkdir()
    (urdf.parent / "meshes").symlink_to(PANDA.parent / "meshes")
    urdf.write_text(PANDA.read_text())
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])

    def finger_position(opening: float) -> np.ndarray:
        g = collision.load_arm_geometry(
            urdf, arm, "panda_hand", {"panda_finger_joint1": opening}, ["panda_leftfinger"]
        )
        return g.placements(q)[g.links.index("panda_leftfinger")][:3, 3]

    before = collision._urdf_collision_model.cache_info()
    wide, narrow = finger_position(0.04), finger_position(0.01)
    after = collision._urdf_collision_model.cache_info()
    assert (after.misses - before.misses, after.hits - before.hits) == (1, 1)
    assert np.linalg.norm(wide - narrow) == pytest.approx(0.03, abs=1e-9)  # the posture holds
    # the file edited (the left finger's joint moved 5 mm along its axis): parsed again
    text = urdf.read_text()
    urdf.write_text(text.replace('xyz="0 0 0.0584"', 'xyz="0 0 0.0634"', 1))
    moved = finger_position(0.04)
    assert collision._urdf_collision_model.cache_info().misses - after.misses == 1
    assert np.linalg.norm(moved - wide) == pytest.approx(0.005, abs=1e-9)


PANDA_HAND = {"panda_finger_joint1", "panda_finger_joint2"}
KG3 = {f"kg3_{f}_{p}_joint" for f in ("thumb", "index", "pinkie") for p in ("proximal", "distal")}


@pytest.mark.parametrize(
    "scene, hander, receiver, n_hander, seed",
    # jaco_to_panda, seed 1: at seed 0 the 2 grasps the JACO can also present (issue 13's
    # handoff IK) leave the Panda hand none at this small n
    [("jaco_to_panda", KG3, PANDA_HAND, 6000, 1), ("panda_to_jaco", PANDA_HAND, KG3, 10000, 0)],
)
def test_the_jaco_and_the_panda_hand_over_in_a_plan(
    capsys, scene, hander, receiver, n_hander, seed
):
    import json

    from handoff_core import cli

    argv = ["plan", "--scene", f"scenes/{scene}.yaml", "--object", "cube", "--pairs"]
    argv += ["--seed", str(seed)]
    small = ["--n-hander", str(n_hander), "--k-hander", "2", "--n-receiver", "20000"]
    small += ["--k-receiver", "2"]
    assert cli.main([*argv, *small, "--json", "--quiet", "--workers", "1"]) in (0, 1)
    doc = json.loads(capsys.readouterr().out)
    assert doc["grasps"] and set(doc["grasps"][0]["finger_joints"]) == hander
    assert doc["grasps"][0]["ik_feasible"]  # the hander arm (6 or 7 joints) reaches it
    receivers = [r for g in doc["grasps"] for r in g["receivers"]]
    assert receivers, f"no receiving grasp in {scene}"
    assert set(receivers[0]["finger_joints"]) == receiver


def test_the_panda_hands_the_cube_to_the_jaco_in_physics():
    """`handoff execute --scene scenes/panda_to_jaco.yaml --object cube` at the demo's n:
    the Franka hand picks the cube, presents it, the KG-3 takes it and places it; what is
    checked is where the cube physically ends, on the table at the scene's final pose."""
    import math

    from handoff_core.execution import ExecutionParams, HandoffExecutive, HandoffFailure, Phase
    from handoff_core.execution.final_pose import pose_error, symmetries

    params = ExecutionParams(
        seed=1,
        n_hander=20_000,
        n_receiver=20_000,
        scene="scenes/panda_to_jaco.yaml",
        replan_warm=True,
        replan_ik=True,
        placement="optimize",
    )
    executive = HandoffExecutive("cube", params)
    assert executive.scene.arm("hander").gripper.name == "panda_hand.yaml"
    assert executive.scene.arm("receiver").gripper.name == "kg3.yaml"
    r = executive.run()
    assert r.success and r.failure is HandoffFailure.NONE, r.message
    assert set(executive.plan.grasps[r.hander_rank - 1].hander.finger_joint_names) == PANDA_HAND
    assert np.linalg.norm(r.X_WO_final[:2, 3] - r.X_WO_target[:2, 3]) < 0.02
    assert abs(r.X_WO_final[2, 3] - r.X_WO_target[2, 3]) < 0.003  # resting, not held above
    assert pose_error(r.X_WO_final, r.X_WO_target, symmetries(executive.obj))[1] < math.radians(15)
    assert sum(rec.robot_contact_steps for rec in r.phases) == 0  # the arms never touched
    carry = r.phase(Phase.CARRY)
    assert carry.hand_contacts["hander"] and not carry.hand_contacts["receiver"]
