"""Grippers from a URDF plus a short YAML (issue 11): a new gripper needs no Python.

The URDFs here are written by the tests: a two-finger prismatic parallel jaw with box
links (and one with a mesh finger); the KG-3's URDF-backed description is checked
against its hand-written one."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh

from handoff_core.closing import FingerCloser
from handoff_core.errors import GripperError
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.paths import config_path
from handoff_core.robot_description import build_urdf
from handoff_core.transforms import make_pose

# The jaw: a 10 x 4 x 2 cm palm box under G; two 1 x 2 x 5 cm finger boxes that slide
# towards each other along +-x from 11 cm apart (inner faces), 0 .. 4.5 cm each.
JAW_URDF = """\
<?xml version="1.0"?>
<robot name="jaw">
  <link name="jaw_base">
    <inertial><mass value="0.3"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <collision><origin xyz="0 0 0.01"/><geometry><box size="0.10 0.04 0.02"/></geometry></collision>
  </link>
  <link name="jaw_mount"/>
  <joint name="jaw_mount_joint" type="fixed">
    <parent link="jaw_base"/><child link="jaw_mount"/><origin xyz="0 0 0.02"/>
  </joint>
  <link name="left_finger">
    <inertial><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><origin xyz="0 0 0.025"/><geometry>{left}</geometry></collision>
  </link>
  <joint name="left_joint" type="prismatic">
    <parent link="jaw_mount"/><child link="left_finger"/><origin xyz="-0.06 0 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.045" effort="70" velocity="0.1"/>
  </joint>
  <link name="right_finger">
    <inertial><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><origin xyz="0 0 0.025"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry></collision>
  </link>
  <joint name="right_joint" type="prismatic">
    <parent link="jaw_mount"/><child link="right_finger"/><origin xyz="0.06 0 0"/>
    <axis xyz="-1 0 0"/><limit lower="0" upper="0.045" effort="70" velocity="0.1"/>
  </joint>
</robot>
"""

JAW_YAML = """\
name: jaw
urdf: jaw.urdf
palm: {link: jaw_base, X_LG: {xyz: [0.0, 0.0, 0.02]}}
finger_joints: [left_joint, right_joint]
surface_sample_spacing: 0.01
pads:
  - {link: left_finger}
  - {link: right_finger}
q_open: {left_joint: 0.0, right_joint: 0.0}
eigengrasps:
  close: {left_joint: 0.045, right_joint: 0.045}
closing: {kind: parallel_jaw, step: 0.002}
physical: {friction: 0.6, grip_force: 70.0, payload: 1.0}
"""

BOX = '<box size="0.01 0.02 0.05"/>'


def write_jaw(tmp_path, left: str = BOX, yaml: str = JAW_YAML):
    (tmp_path / "jaw.urdf").write_text(JAW_URDF.format(left=left))
    path = tmp_path / "jaw.yaml"
    path.write_text(yaml)
    return path


@pytest.fixture
def jaw(tmp_path):
    return load_gripper(write_jaw(tmp_path))


def test_the_jaw_description_comes_from_the_urdf(jaw):
    assert jaw.joint_names == ["left_joint", "right_joint"]
    assert jaw.link_names == ["jaw_base", "left_finger", "right_finger"]  # mount merged
    assert [j.kind for j in jaw.joints] == ["prismatic", "prismatic"]
    assert [f.link_names for f in jaw.fingers] == [["left_finger"], ["right_finger"]]
    # G sits on the palm's top face: the fingers' joints 0 above it, +-6 cm aside
    X = jaw.link_poses(np.zeros(2))
    np.testing.assert_allclose(X[1][:3, 3], [-0.06, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(X[2][:3, 3], [0.06, 0.0, 0.0], atol=1e-12)
    # a prismatic joint slides its link along its axis by q [m]
    X = jaw.link_poses(np.array([0.01, 0.02]))
    np.testing.assert_allclose(X[1][:3, 3], [-0.05, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(X[2][:3, 3], [0.04, 0.0, 0.0], atol=1e-12)
    # the palm box lies below G, its top face at z = 0
    assert jaw.signed_distance(np.zeros(2), np.array([[0.0, 0.0, 0.0]]))[0] == pytest.approx(0.0)
    assert jaw.signed_distance(np.zeros(2), np.array([[0.0, 0.0, 0.01]]))[0] == pytest.approx(0.01)


def test_the_jaw_contacts_are_generated_on_the_inner_faces(jaw):
    p, n = jaw.virtual_contacts(np.zeros(2))
    np.testing.assert_allclose(p, [[-0.055, 0.0, 0.025], [0.055, 0.0, 0.025]], atol=1e-12)
    np.testing.assert_allclose(n, [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], atol=1e-12)
    assert jaw.opposition_pairs.tolist() == [[0, 1]]  # found: the two pads face each other
    assert jaw.reach == pytest.approx(0.11)
    ua = jaw.underactuation
    assert ua.distal.tolist() == [-1, -1] and not ua.adaptive.any()
    np.testing.assert_allclose(ua.direction, [1.0, 1.0])


def test_the_jaw_closes_on_a_cube_until_both_pads_touch(jaw):
    cube = trimesh.creation.box((0.03, 0.03, 0.03))
    from handoff_core.objects import object_from_mesh

    obj = object_from_mesh(cube.vertices, cube.faces, "cube3")
    X_OG = make_pose(np.eye(3), np.array([0.0, 0.0, -0.04]))  # fingers around the cube
    closed = FingerCloser(jaw).close(obj, X_OG[None], np.zeros((1, 2)))
    # each pad travelled to the cube's face: (11 cm - 3 cm) / 2 = 4 cm, within 1 mm
    np.testing.assert_allclose(closed.q[0], [0.04, 0.04], atol=1e-3)
    assert {c.link for c in closed.contacts[0]} == {"left_finger", "right_finger"}
    assert closed.penetration[0] < 1e-3


def test_a_grasp_is_planned_with_a_gripper_from_a_urdf(jaw):
    planner = HanderPlanner(jaw, None, None, np.eye(4))
    plan = planner.plan(load_object("cube"), np.eye(4), HanderParams(n_iterations=3000, k=2))
    assert plan.grasps, plan.shortfall
    best = plan.grasps[0].hander
    assert best.epsilon > 0.0 and best.gripper == "jaw"
    assert {c.link for c in best.contacts} >= {"left_finger", "right_finger"}
    # the cube is 73 mm wide and the jaw opens 110 mm: the fingers stop on opposite faces
    p = np.array([c.p_OC for c in best.contacts if c.link.endswith("finger")])
    assert np.abs(p).max(axis=0).max() == pytest.approx(0.0365, abs=1e-3)


def test_the_compiled_and_numpy_costs_agree_on_a_prismatic_jaw(jaw):
    # the kernels' monomial table carries the prismatic joints' q (issue 11)
    planner = HanderPlanner(jaw, None, None, np.eye(4))
    obj = load_object("cube")
    plans = [
        planner.plan(obj, np.eye(4), HanderParams(n_iterations=1500, k=2, backend=b)).grasps
        for b in ("compiled", "numpy")
    ]
    assert plans[0], "no grasp to compare"
    assert [g.hander.cost for g in plans[0]] == pytest.approx([g.hander.cost for g in plans[1]])


def test_a_mesh_finger_gets_its_pad_from_its_faces(tmp_path):
    box = trimesh.creation.box((0.01, 0.02, 0.05))
    box.vertices *= 1000.0  # in millimetres, scaled back by the URDF
    box.export(tmp_path / "finger.stl")
    mesh = '<mesh filename="finger.stl" scale="0.001 0.001 0.001"/>'
    jaw = load_gripper(write_jaw(tmp_path, left=mesh))
    kinds = {s.link: s.kind for s in jaw.shapes}
    assert kinds["left_finger"] == "mesh" and kinds["right_finger"] == "box"
    p, n = jaw.virtual_contacts(np.zeros(2))
    np.testing.assert_allclose(p[0], [-0.055, 0.0, 0.025], atol=1e-9)
    np.testing.assert_allclose(n[0], [1.0, 0.0, 0.0], atol=1e-9)
    # the mesh link's signed distance is exact, like the box's
    q = np.zeros(2)
    d = jaw.signed_distance(q, np.array([[-0.05, 0.0, 0.025], [-0.06, 0.0, 0.025]]))
    np.testing.assert_allclose(d, [0.005, -0.005], atol=1e-9)
    # its vertices are in the hull, and the URDF writer references its file
    assert np.isclose(jaw.convex_hull_points(q)[:, 0].min(), -0.065)
    text = build_urdf(config_path("robots/jaco.yaml"), tmp_path / "jaw.yaml")
    assert 'filename="' + str(tmp_path / "finger.stl") in text
    assert 'type="prismatic"' in text
    # ... so the motion stack's collision model has the mesh finger as a coal BVH
    from handoff_core.motion.collision import load_arm_geometry

    (tmp_path / "jaco_jaw.urdf").write_text(text)
    arm = [f"jaco_joint_{i}" for i in range(1, 7)]
    geometry = load_arm_geometry(tmp_path / "jaco_jaw.urdf", arm, "jaw_base", {}, ["left_finger"])
    kinds = {o.name: type(o.geometry).__name__ for o in geometry.geometry.geometryObjects}
    assert kinds["left_finger_0"].startswith("BVHModel") and kinds["right_finger_0"] == "Box"


def test_a_jaco_with_the_jaw_loads_in_pinocchio(tmp_path):
    from handoff_core.arm import load_arm

    path = tmp_path / "jaco_jaw.urdf"
    path.write_text(build_urdf(config_path("robots/jaco.yaml"), write_jaw(tmp_path)))
    arm = load_arm(path, tip_frame="jaw_base")
    assert len(arm.joint_names) == 6  # the arm; the jaw's prismatic joints are locked


def test_both_kg3_descriptions_give_the_same_contacts():
    typed = load_gripper(config_path("grippers/kg3.yaml"))
    from_urdf = load_gripper(config_path("grippers/kg3_urdf.yaml"))
    assert from_urdf.joint_names == typed.joint_names
    assert from_urdf.link_names == typed.link_names
    assert from_urdf.opposition_pairs.tolist() == typed.opposition_pairs.tolist()
    rng = np.random.default_rng(0)
    q = rng.uniform(typed.joint_lower, typed.joint_upper, size=(500, typed.n_joints))
    p_a, n_a = typed.virtual_contacts(q)
    p_b, n_b = from_urdf.virtual_contacts(q)
    assert np.abs(p_a - p_b).max() < 0.002  # within 2 mm (in fact 0.4 um)
    np.testing.assert_allclose(n_a, n_b, atol=1e-9)
    np.testing.assert_allclose(typed.surface_points(q), from_urdf.surface_points(q), atol=1e-9)
    np.testing.assert_allclose(typed.convex_hull_points(q[0]), from_urdf.convex_hull_points(q[0]),
                               atol=1e-9)  # fmt: skip


@pytest.mark.parametrize(
    "change, message",
    [
        (("palm: {link: jaw_base", "palm: {link: nope"), "names no link"),
        (("[left_joint, right_joint]", "[left_joint]"), "must list every movable joint"),
        (("[left_joint, right_joint]", "[left_joint, right_joint, extra]"), "not movable"),
        (("urdf: jaw.urdf", "urdf: missing.urdf"), "not found"),
        (("kind: parallel_jaw", "kind: magnetic"), "parallel_jaw, rigid or underactuated"),
        (("  - {link: right_finger}\n", ""), "no two pads on different fingers"),
    ],
)
def test_bad_urdf_descriptions_are_refused_naming_the_field(tmp_path, change, message):
    path = write_jaw(tmp_path, yaml=JAW_YAML.replace(*change))
    with pytest.raises(GripperError, match=message):
        load_gripper(path)


def test_the_urdf_path_may_be_config_relative_or_package_data(tmp_path):
    yaml = textwrap.dedent(JAW_YAML).replace("urdf: jaw.urdf", "urdf: package://nope_pkg/x.urdf")
    with pytest.raises(GripperError, match="package 'nope_pkg'"):
        load_gripper(write_jaw(tmp_path, yaml=yaml))
    assert load_gripper(config_path("grippers/kg3_urdf.yaml")).name == "kg3_urdf"


def test_kg3_from_its_urdf_plans_the_grasps_of_the_typed_kg3():
    obj = load_object("cube")
    params = HanderParams(n_iterations=2000, k=3, seed=2)
    plans = [
        HanderPlanner(load_gripper(config_path(f"grippers/{name}.yaml")), None, None, np.eye(4))
        .plan(obj, np.eye(4), params)
        .grasps
        for name in ("kg3", "kg3_urdf")
    ]
    assert len(plans[0]) == len(plans[1]) == 3
    for a, b in zip(*plans, strict=True):  # the URDF's 12-digit numbers: costs to 1e-5
        assert b.hander.cost == pytest.approx(a.hander.cost, rel=1e-5)
        assert b.hander.epsilon == pytest.approx(a.hander.epsilon, rel=1e-5)
        np.testing.assert_allclose(b.hander.X_OG, a.hander.X_OG, atol=1e-6)


def test_the_jaw_closes_in_pybullet_until_it_stalls_with_its_rated_force(tmp_path):
    """A jaw on the JACO, a fixed 4 cm block between its fingers: both fingers close until
    they stall on it, pressing with the YAML's grip force over the fingers (35 N)."""
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    from handoff_core.sim.gripper import HOLDING
    from handoff_core.sim.quiet import silenced_fds
    from handoff_core.sim.robot import SimArm
    from handoff_core.sim.world import SimParams

    jaw_yaml = write_jaw(tmp_path)
    jaw = load_gripper(jaw_yaml)
    urdf = tmp_path / "jaco_jaw.urdf"
    urdf.write_text(build_urdf(config_path("robots/jaco.yaml"), jaw_yaml))
    with silenced_fds():
        client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        client.setGravity(0.0, 0.0, 0.0)
        sim = SimParams()  # the simulator's step and solver iterations
        client.setPhysicsEngineParameter(
            fixedTimeStep=sim.time_step, numSolverIterations=sim.solver_iterations
        )
        arm_joints = [f"jaco_joint_{i}" for i in range(1, 7)]
        arm = SimArm(client, "hander", str(urdf), np.eye(4), jaw, arm_joints)
        arm.reset(np.array([0.0, 3.4, 1.4, 0.0, 2.0, 0.0]), jaw.q_open)
        for j in arm.arm_indices:  # hold the arm still
            client.setJointMotorControl2(arm.id, j, client.VELOCITY_CONTROL, force=500.0)
        force = jaw.grip_force / len(jaw.fingers)
        gripper, block, q_closed = close_on_block(client, arm, jaw, force, 0.025, 0.02)
        assert gripper.state == HOLDING and not gripper.timed_out
        # each finger travelled (110 mm - 40 mm) / 2 = 35 mm onto the block
        np.testing.assert_allclose(q_closed, [0.035, 0.035], atol=2e-3)
        pushes = [client.getJointState(arm.id, j)[3] for j in arm.finger_indices]
        contacts = client.getContactPoints(arm.id, block)
        normal = {
            link: sum(c[9] for c in contacts if c[3] == arm.link_index[link])
            for link in ("left_finger", "right_finger")
        }
        np.testing.assert_allclose(np.abs(pushes), force, rtol=0.05)
        np.testing.assert_allclose(list(normal.values()), force, rtol=0.05)
    finally:
        client.disconnect()


def close_on_block(client, arm, hand, force: float, offset: float, half: float):
    """A fixed cube of half-size `half` [m] centred `offset` [m] along the palm link's z
    axis; the gripper closed on it with `force` [N] per finger until it is done (at most
    3 s), then held 0.5 s. Returns (the controller, the block's id, the finger positions
    when the closing was done)."""
    from handoff_core.sim.gripper import GripperController, GripperParams
    from handoff_core.sim.world import SimParams
    from handoff_core.transforms import quat_to_matrix

    state = client.getLinkState(arm.id, arm.palm_index, computeForwardKinematics=True)
    R_WL = quat_to_matrix(np.array(state[5]))
    p_WB = np.array(state[4]) + R_WL @ np.array([0.0, 0.0, offset])
    block = client.createMultiBody(
        0.0,
        client.createCollisionShape(client.GEOM_BOX, halfExtents=[half] * 3),
        basePosition=p_WB.tolist(),
        baseOrientation=state[5],
    )
    gripper = GripperController(arm, hand, force, GripperParams())
    gripper.close()
    dt = SimParams().time_step
    for _ in range(int(3.0 / dt)):
        client.stepSimulation()
        gripper.step(dt)
        if gripper.done:
            break
    q_closed = gripper.positions()
    for _ in range(int(0.5 / dt)):
        client.stepSimulation()
        gripper.step(dt)
    return gripper, block, q_closed


def test_the_committed_kg3_urdf_is_the_generators_output():
    from handoff_core.robot_description import build_gripper_urdf

    expected = build_gripper_urdf(config_path("grippers/kg3.yaml"))
    assert config_path("grippers/kg3.urdf").read_text() == expected


def test_the_panda_hand_from_the_pybullet_urdf_plans_and_closes_until_it_stalls():
    """The Franka hand described from pybullet_data's panda.urdf (read at run time):
    mesh links, contacts generated on the finger meshes, a grasp planned on the sphere,
    and in PyBullet its fingers close onto a 6 cm block and stall at 70 N / 2 each."""
    import pybullet
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

    from handoff_core.sim.gripper import HOLDING
    from handoff_core.sim.quiet import silenced_fds
    from handoff_core.sim.robot import SimArm
    from handoff_core.sim.world import SimParams

    hand = load_gripper(config_path("grippers/panda_hand.yaml"))
    assert hand.link_names == ["panda_hand", "panda_leftfinger", "panda_rightfinger"]
    assert {s.kind for s in hand.shapes} == {"mesh"}
    assert hand.reach == pytest.approx(0.08, abs=0.003)  # Franka: 80 mm stroke
    np.testing.assert_allclose(hand.underactuation.direction, [-1.0, -1.0])  # q = 0: closed
    p, n = hand.virtual_contacts(hand.q_open)
    assert n[0] @ n[1] < -0.99 and p[0, 0] == pytest.approx(-p[1, 0])
    plan = HanderPlanner(hand, None, None, np.eye(4)).plan(
        load_object("sphere"), np.eye(4), HanderParams(n_iterations=3000, k=1, seed=0)
    )
    assert plan.grasps and plan.grasps[0].hander.epsilon > 0.0

    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    with silenced_fds():
        client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        sim = SimParams()
        client.setGravity(0.0, 0.0, 0.0)
        client.setPhysicsEngineParameter(
            fixedTimeStep=sim.time_step, numSolverIterations=sim.solver_iterations
        )
        arm_joints = [f"panda_joint{i}" for i in range(1, 8)]
        arm = SimArm(client, "receiver", str(urdf), np.eye(4), hand, arm_joints)
        arm.reset(np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]), hand.q_open)
        for j in arm.arm_indices:
            client.setJointMotorControl2(arm.id, j, client.VELOCITY_CONTROL, force=500.0)
        force = hand.grip_force / len(hand.fingers)
        # the block between the fingers' middles, 58.4 mm + 35 mm along the hand's z
        gripper, block, _ = close_on_block(client, arm, hand, force, 0.0584 + 0.035, 0.03)
        assert gripper.state == HOLDING and not gripper.timed_out
        q = gripper.positions()
        assert np.all(q < 0.035) and np.all(q > 0.025), q  # stopped on the block
        pushes = [client.getJointState(arm.id, j)[3] for j in arm.finger_indices]
        np.testing.assert_allclose(np.abs(pushes), force, rtol=0.05)
        touching = {c[3] for c in client.getContactPoints(arm.id, block)}
        assert {arm.link_index["panda_leftfinger"], arm.link_index["panda_rightfinger"]} <= touching
    finally:
        client.disconnect()


def test_a_parallel_jaw_approaches_open_unless_its_description_says_not(tmp_path):
    """`closing.approach_open`: true by default for a parallel jaw (the Franka hand), false
    for the KG-3's under-actuated fingers, and a non-boolean value is refused."""
    assert load_gripper(config_path("grippers/panda_hand.yaml")).approach_open
    assert not load_gripper(config_path("grippers/kg3.yaml")).approach_open
    text = config_path("grippers/panda_hand.yaml").read_text()
    for value, expected in (("false", False), ("3", None)):
        path = tmp_path / f"hand_{value}.yaml"
        path.write_text(
            text.replace(
                "closing: {kind: parallel_jaw, step: 0.002}",
                f"closing: {{kind: parallel_jaw, step: 0.002, approach_open: {value}}}",
            )
        )
        if expected is None:
            with pytest.raises(GripperError, match=r"closing\.approach_open"):
                load_gripper(path)
        else:
            assert load_gripper(path).approach_open is expected
