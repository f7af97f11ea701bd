"""handoff_core.motion: collision scene, OMPL planning, approach, TOPP-RA, the pipeline,
Cartesian palm moves and the rejection codes of infeasible requests."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from handoff_core.errors import HandoffError, PlanningError
from handoff_core.gripper import load_gripper
from handoff_core.motion import CheckMode, CollisionChecker, MotionPlanner, Obstacle
from handoff_core.motion.approach import cartesian_path, interpolate_pose, pre_grasp_pose
from handoff_core.motion.collision import mesh_geometry
from handoff_core.motion.goals import nearest_equivalent
from handoff_core.motion.joint_planner import JointPlannerParams, plan_joint_path
from handoff_core.motion.timing import time_parameterize
from handoff_core.motion.trajectory import Trajectory, dense_collision_check
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose

TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # palm 25 mm above
BELOW = make_pose(np.eye(3), [0.0, 0.0, -0.0365 - 0.004])  # palm under the cube: in the table


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def planner(scene):
    return MotionPlanner.from_scene(scene)


@pytest.fixture(scope="module")
def cube_world(scene, planner):
    cube = load_object("cube")
    X_WO = scene.object_pose_on_table(cube.vertices)
    return planner.home_world(cube.mesh, X_WO)


@pytest.fixture(scope="module")
def checker(planner, cube_world):
    return planner.checker("hander", cube_world)


def _X_BO(planner, world):
    return invert_pose(planner.arm("hander").X_WB) @ world.X_WO


def _q_in_table(planner):
    """An IK solution with the palm 5 cm under the table top, pointing down."""
    kin = planner.arm("hander").kinematics
    X_BG = make_pose(np.diag([1.0, -1.0, -1.0]), [0.5, 0.1, -0.05])
    result = kin.ik(X_BG, rng=np.random.default_rng(0))
    assert result.success, result.reason
    return result.q


def _free_configurations(planner, checker, n, rng, mode=CheckMode.FREE):
    kin = planner.arm("hander").kinematics
    out = []
    while len(out) < n:
        q = kin.random_configuration(rng)
        if checker.is_valid(q, mode):
            out.append(q)
    return out


def _ratios(traj: Trajectory, v: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """Largest |velocity| / limit and |acceleration| / limit over the samples."""
    return (
        float(np.max(np.abs(traj.velocities) / v)),
        float(np.max(np.abs(traj.accelerations) / a)),
    )


def _assert_trajectory_ok(planner, checker, traj: Trajectory, q_start, q_goal):
    entry = planner.arm("hander")
    np.testing.assert_allclose(traj.positions[0], q_start, atol=1e-9)
    np.testing.assert_allclose(traj.positions[-1], q_goal, atol=1e-9)
    np.testing.assert_allclose(traj.velocities[[0, -1]], 0.0, atol=1e-9)
    entry.limits.check(traj)
    # finite differences agree with the reported velocities (the samples are a real motion)
    dq = np.diff(traj.positions, axis=0) / np.diff(traj.times)[:, None]
    v_mid = 0.5 * (traj.velocities[1:] + traj.velocities[:-1])
    assert np.max(np.abs(dq - v_mid)) < 0.05
    assert np.max(np.abs(dq) / entry.velocity_limit) <= 1.0 + 1e-6

    def valid(q, segment):
        return checker.is_valid(q, CheckMode.APPROACH if segment == "approach" else CheckMode.EXACT)

    # denser than the planner's own check (0.01 rad)
    assert dense_collision_check(traj, valid, 0.004) is None


# ---------------------------------------------------------------- collision scene


def test_pairs_cover_environment_and_non_adjacent_self_pairs(planner, checker):
    geom = planner.arm("hander").geometry
    model = geom.model
    n_arm = geom.ngeoms
    obstacles = {ob.name for ob in checker.obstacles}
    assert {"table", "object"} <= obstacles
    assert any(name.startswith("receiver/") for name in obstacles)
    seen_env = set()
    for cp in checker.geometry.collisionPairs:
        a, b = cp.first, cp.second
        if b >= n_arm:  # arm vs obstacle: only moving links
            assert geom.parent_joints[a] != 0
            seen_env.add((a, b))
            continue
        ja, jb = geom.parent_joints[a], geom.parent_joints[b]
        assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja
    moving = sum(1 for j in geom.parent_joints if j != 0)
    assert len(seen_env) == moving * len(checker.obstacles)


def test_home_is_free_and_table_and_self_collisions_are_found(planner, checker, scene):
    entry = planner.arm("hander")
    assert checker.is_valid(entry.home, CheckMode.FREE)
    assert checker.collisions(entry.home) == []
    rng = np.random.default_rng(3)
    X_BW = invert_pose(entry.X_WB)
    top_B = (X_BW @ np.array([0.55, 0.0, scene.table.top_height, 1.0]))[2]
    in_table = self_hit = None
    for _ in range(4000):
        q = entry.kinematics.random_configuration(rng)
        p = entry.kinematics.fk(q)[:3, 3]
        pairs = checker.collisions(q)
        if in_table is None and p[2] < top_B - 0.1 and 0.25 < p[0] < 0.85 and abs(p[1]) < 0.3:
            in_table = (q, pairs)
        if (
            self_hit is None
            and pairs
            and all(not b.startswith(("table", "object", "receiver")) for _, b in pairs)
        ):
            self_hit = (q, pairs)
        if in_table and self_hit:
            break
    q, pairs = in_table
    assert not checker.is_valid(q, CheckMode.EXACT)
    assert any(b == "table" for _, b in pairs), pairs
    q, pairs = self_hit
    assert not checker.is_valid(q, CheckMode.EXACT)
    links = entry.geometry.links
    assert all(a in links and b in links for a, b in pairs)


def test_other_arm_is_an_obstacle(planner, scene):
    hander, receiver = planner.arm("hander"), planner.arm("receiver")
    p_W = scene.X_WO_handoff[:3, 3]
    # both palms at the same point, facing each other along world x
    R_h = np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    R_r = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    ik_h = hander.kinematics.ik(invert_pose(hander.X_WB) @ make_pose(R_h, p_W))
    ik_r = receiver.kinematics.ik(invert_pose(receiver.X_WB) @ make_pose(R_r, p_W))
    assert ik_h.success and ik_r.success
    apart = planner.checker("hander", planner.home_world())
    world = planner.home_world()
    world.arm_positions["receiver"] = ik_r.q
    together = planner.checker("hander", world)
    pairs = together.collisions(ik_h.q)
    assert pairs and all(b.startswith("receiver/") for _, b in pairs), pairs
    assert apart.collisions(ik_h.q) == []


def test_approach_mode_lets_open_fingers_touch_the_target_but_not_penetrate(planner, scene):
    entry = planner.arm("hander")
    q = entry.home.copy()
    q[1:3] = [3.6, 1.6]
    X_BG = entry.kinematics.fk(q)
    gripper = load_gripper(scene.arm("hander").gripper)
    reach = float(np.max(gripper.convex_hull_points(gripper.q_open)[:, 2]))  # fingertips
    assert reach > 0.03  # open fingers stand well in front of the palm surface

    def checker_with(mesh, depth):
        # the object's near face (its -z face) at `depth` [m] in front of the palm surface
        h = mesh.extents[2]
        X_BO = X_BG @ make_pose(np.eye(3), [0.0, 0.0, depth + h / 2])
        return CollisionChecker(
            entry.geometry,
            [Obstacle("target", "object", mesh_geometry(mesh), X_BO)],
            padding=0.01,
            contact_tolerance=0.003,
            finger_tolerance=0.005,
        )

    slab = trimesh.creation.box((0.30, 0.30, 0.05))  # wider than the open hand
    grazed = checker_with(slab, reach - 0.002)  # fingertips 2 mm into it, palm well off
    pairs = grazed.collisions(q, CheckMode.EXACT)
    assert pairs and all(b == "target" and a != "kg3_palm" for a, b in pairs)
    assert grazed.is_valid(q, CheckMode.APPROACH)
    deep = checker_with(slab, reach - 0.01)  # 10 mm: the fingers would push into it
    assert not deep.is_valid(q, CheckMode.APPROACH)
    assert all(a.startswith("kg3_") and a != "kg3_palm" for a, _ in deep.collisions(q))
    assert not checker_with(slab, reach + 0.006).is_valid(q, CheckMode.FREE)  # 1 cm padding
    assert checker_with(slab, reach + 0.006).is_valid(q, CheckMode.EXACT)

    peg = trimesh.creation.box((0.02, 0.02, 0.04))  # between the fingers: only the palm
    assert not checker_with(peg, 0.004).is_valid(q, CheckMode.FREE)
    assert checker_with(peg, 0.004).is_valid(q, CheckMode.EXACT)
    assert checker_with(peg, -0.002).is_valid(q, CheckMode.APPROACH)  # within 3 mm
    pressed = checker_with(peg, -0.006)
    assert not pressed.is_valid(q, CheckMode.APPROACH)
    assert pressed.collisions(q, CheckMode.APPROACH) == [("kg3_palm", "target")]


# ---------------------------------------------------------------- pieces


def test_nearest_equivalent_turns_wrap_towards_the_reference(planner):
    kin = planner.arm("hander").kinematics
    q = np.array([5.5, 2.0, 2.0, -6.0, 0.5, 3.0])
    ref = np.array([-0.5, 2.0, 2.0, 0.0, 6.0, 3.0])
    out = nearest_equivalent(q, ref, kin.lower, kin.upper)
    # joint 5: 0.5 + 2 pi would be nearer 6.0 but lies beyond the 2 pi limit
    expected = [5.5 - 2 * np.pi, 2.0, 2.0, -6.0 + 2 * np.pi, 0.5, 3.0]
    np.testing.assert_allclose(out, expected)
    np.testing.assert_allclose(kin.fk(out), kin.fk(q), atol=1e-9)


def test_cartesian_approach_is_a_straight_line_at_constant_orientation(planner):
    kin = planner.arm("hander").kinematics
    q_grasp = np.array([0.3, 3.6, 1.6, 0.2, 2.0, 0.4])
    X_BG = kin.fk(q_grasp)
    X_BP = pre_grasp_pose(X_BG, 0.1)
    np.testing.assert_allclose(X_BP[:3, 3], X_BG[:3, 3] - 0.1 * X_BG[:3, 2], atol=1e-12)
    np.testing.assert_allclose(X_BP[:3, :3], X_BG[:3, :3])
    q_pre = kin.ik(X_BP, q_seed=q_grasp).q
    path = cartesian_path(kin, q_pre, X_BG, step=0.005)
    assert path.success, path.reason
    assert len(path.q) >= 21  # 20 steps of 5 mm, halved where the joints move fast
    np.testing.assert_allclose(kin.fk(path.q[-1])[:3, 3], X_BG[:3, 3], atol=1e-3)
    a, b = X_BP[:3, 3], X_BG[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    for q in path.q:
        X = kin.fk(q)
        off = X[:3, 3] - a
        assert np.linalg.norm(off - (off @ u) * u) < 1.5e-3
        assert np.linalg.norm(pin.log3(X[:3, :3].T @ X_BG[:3, :3])) < 1.5e-2
    assert np.max(np.abs(np.diff(path.q, axis=0))) < 0.1
    stiff = cartesian_path(kin, q_pre, X_BG, step=0.005, max_joint_step=1e-5)
    assert not stiff.success and "joint jump" in stiff.reason and "step 1/20" in stiff.reason
    mid = interpolate_pose(X_BP, X_BG, 0.5)
    np.testing.assert_allclose(mid[:3, 3], 0.5 * (a + b))


def test_time_parameterization_respects_limits_and_rests_at_the_ends(planner):
    entry = planner.arm("hander")
    v, a = entry.velocity_limit, entry.acceleration_limit
    rng = np.random.default_rng(11)
    for k in (2, 3, 6):
        wp = entry.home + np.cumsum(rng.uniform(-0.8, 0.8, (k, 6)), axis=0)
        for smooth in (True, False):
            traj = time_parameterize(wp, entry.joint_names, v, a, dt=0.02, smooth=smooth)
            np.testing.assert_allclose(traj.positions[[0, -1]], wp[[0, -1]], atol=1e-9)
            np.testing.assert_allclose(traj.velocities[[0, -1]], 0.0, atol=1e-12)
            r_v, r_a = _ratios(traj, v, a)
            assert r_v <= 1.0 and r_a <= 1.0
            assert r_v > 0.5  # and uses them: not needlessly slow
            slow = time_parameterize(wp, entry.joint_names, v, a, smooth=smooth, min_duration=30)
            assert slow.duration == pytest.approx(30.0, abs=0.03)
            np.testing.assert_allclose(slow.positions[[0, -1]], wp[[0, -1]], atol=1e-9)
            assert np.all(np.diff(traj.times) <= 0.02 + 1e-9)
            if not smooth:  # the polyline itself: every waypoint is visited
                for w in wp:
                    assert np.min(np.max(np.abs(traj.positions - w), axis=1)) < 1e-6
    with pytest.raises(PlanningError):
        time_parameterize(wp, entry.joint_names, -v, a)


def test_dense_check_finds_a_trajectory_through_the_table(planner, checker):
    entry = planner.arm("hander")
    q_down = _q_in_table(planner)
    assert ("kg3_palm", "table") in checker.collisions(q_down, CheckMode.EXACT)
    traj = time_parameterize(
        np.array([entry.home, q_down, entry.home]),
        entry.joint_names,
        entry.velocity_limit,
        entry.acceleration_limit,
    )
    hit = dense_collision_check(traj, lambda q, _s: checker.is_valid(q, CheckMode.EXACT), 0.01)
    assert hit is not None and 0.0 < hit[0] < traj.duration and hit[1] == "transit"


def test_joint_planner_goes_around_a_wall_and_reports_a_closed_one():
    lower, upper = np.full(2, -1.0), np.full(2, 1.0)

    def with_gap(q):  # a wall at |x| < 0.1 with a gap at y > 0.8
        return not (abs(q[0]) < 0.1 and q[1] < 0.8)

    params = JointPlannerParams(timeout=2.0, resolution=0.01)
    start, goal = np.array([-0.5, 0.0]), np.array([0.5, 0.0])
    path = plan_joint_path(with_gap, start, goal[None], lower, upper, params)
    assert path.success, path.reason
    np.testing.assert_allclose(path.path[[0, -1]], [start, goal])
    r = params.resolution  # OMPL checks motions every r: corners may be cut by less

    def clear_of_the_core(q):  # the wall shrunk by r on every side
        return not (abs(q[0]) < 0.1 - r and q[1] < 0.8 - r)

    for a, b in zip(path.path[:-1], path.path[1:], strict=True):
        for t in np.linspace(0.0, 1.0, 200):
            assert clear_of_the_core(a + t * (b - a))
    closed = plan_joint_path(
        lambda q: abs(q[0]) >= 0.1, start, goal[None], lower, upper, replace_timeout(params, 0.2)
    )
    assert not closed.success and "no path" in closed.reason and closed.path.shape == (0, 2)


def replace_timeout(params, timeout):
    from dataclasses import replace

    return replace(params, timeout=timeout)


# ---------------------------------------------------------------- pipeline


def test_random_joint_goals_plan_and_pass_the_dense_check(planner, checker, cube_world):
    rng = np.random.default_rng(2024)
    home = planner.arm("hander").home
    for q_goal in _free_configurations(planner, checker, 5, rng):
        result = planner.plan_to_joints("hander", q_goal, cube_world)
        assert result.success, result.message
        assert result.code is RejectionCode.NONE
        assert result.trajectory.segments[0][0] == "transit"
        _assert_trajectory_ok(planner, checker, result.trajectory, home, q_goal)


def test_random_palm_poses_plan_from_a_measured_start(planner, checker, cube_world):
    rng = np.random.default_rng(7)
    kin = planner.arm("hander").kinematics
    q_start, *goals = _free_configurations(planner, checker, 4, rng)
    world = planner.home_world(cube_world.object_mesh, cube_world.X_WO)
    world.arm_positions["hander"] = q_start
    for q in goals:
        X_BG = kin.fk(q)
        result = planner.plan_to_pose("hander", X_BG, world)
        assert result.success, result.message
        X_end = kin.fk(result.trajectory.positions[-1])
        assert np.linalg.norm(X_end[:3, 3] - X_BG[:3, 3]) <= 1e-3
        assert np.linalg.norm(pin.log3(X_end[:3, :3].T @ X_BG[:3, :3])) <= 1e-2
        _assert_trajectory_ok(planner, checker, result.trajectory, q_start, result.q_goal)


def test_grasp_motion_ends_with_a_straight_approach(planner, checker, cube_world):
    kin = planner.arm("hander").kinematics
    X_BG = _X_BO(planner, cube_world) @ TOP
    result = planner.plan_to_pose("hander", X_BG, cube_world, approach_distance=0.1)
    assert result.success, result.message
    traj = result.trajectory
    assert [s[0] for s in traj.segments] == ["transit", "approach"]
    _assert_trajectory_ok(planner, checker, traj, planner.arm("hander").home, result.q_goal)
    t0, t1 = traj.segment_time("approach")
    X_pre = pre_grasp_pose(X_BG, 0.1)
    np.testing.assert_allclose(kin.fk(traj.position_at(t0))[:3, 3], X_pre[:3, 3], atol=1e-3)
    inside = (traj.times >= t0) & (traj.times <= t1)
    for q in traj.positions[inside]:
        p = kin.fk(q)[:3, 3]
        off = p - X_BG[:3, 3]
        lateral = off - (off @ X_BG[:3, 2]) * X_BG[:3, 2]
        assert np.linalg.norm(lateral) < 2e-3  # on the approach line
    np.testing.assert_allclose(kin.fk(traj.positions[-1])[:3, 3], X_BG[:3, 3], atol=1e-3)
    # the transit keeps away from the cube; the fingers reach around it only at the end
    X_end = kin.fk(traj.positions[-1])
    assert X_end[2, 3] > _X_BO(planner, cube_world)[2, 3]


def test_ranked_grasps_skip_infeasible_ones_and_keep_their_reasons(planner, cube_world):
    X_BO = _X_BO(planner, cube_world)
    far = make_pose(np.eye(3), [2.0, 0.0, 0.0])
    deep = TOP @ make_pose(np.eye(3), [0.0, 0.0, 0.033])  # palm 8 mm into the cube
    ranked = planner.plan_ranked_grasps(
        "hander", X_BO, [far, BELOW, deep, TOP, TOP], cube_world, 0.1
    )
    assert ranked.chosen == 3
    assert len(ranked.attempts) == 4  # stops at the first feasible grasp
    codes = [a.result.code for a in ranked.attempts]
    assert codes[0] is RejectionCode.NO_IK and "reach" in ranked.attempts[0].result.message
    assert codes[1] in (
        RejectionCode.NO_IK,
        RejectionCode.GOAL_COLLISION,
        RejectionCode.APPROACH_COLLISION,
    )
    assert codes[2] is RejectionCode.APPROACH_COLLISION
    assert "vs object" in ranked.attempts[2].result.message  # the hand runs into the cube
    assert ranked.result.success and codes[3] is RejectionCode.NONE
    np.testing.assert_allclose(ranked.attempts[3].X_BG, X_BO @ TOP)
    assert all(a.seconds > 0 for a in ranked.attempts)
    sheared = X_BO @ TOP @ np.diag([1.0, 2.0, 1.0, 1.0])  # not a rigid pose: no error
    (bad,) = planner.plan_ranked_grasps("hander", np.eye(4), [sheared], cube_world, 0.1).attempts
    assert bad.result.code is RejectionCode.INVALID_GOAL and "rotation" in bad.result.message


def test_bad_inputs_are_refused_with_a_reason(planner, cube_world):
    kin = planner.arm("hander").kinematics
    with pytest.raises(PlanningError, match="unknown arm 'left'"):
        planner.plan_to_joints("left", np.zeros(6), cube_world)
    with pytest.raises(PlanningError, match="5 joint positions"):
        planner.plan_to_joints("hander", np.full(5, 2.0), cube_world)
    q = planner.arm("hander").home.copy()
    q[1] = 0.1
    with pytest.raises(PlanningError, match="jaco_joint_2"):
        planner.plan_to_joints("hander", q, cube_world)
    q[1] = np.nan
    with pytest.raises(PlanningError, match="NaN"):
        planner.plan_to_joints("hander", q, cube_world)
    X = kin.fk(planner.arm("hander").home)
    bad = X.copy()
    bad[0, 3] = np.nan
    with pytest.raises(PlanningError, match="finite"):
        planner.plan_to_pose("hander", bad, cube_world)
    with pytest.raises(HandoffError, match="approach distance"):
        planner.plan_to_pose("hander", X, cube_world, approach_distance=-0.1)
    far = make_pose(np.eye(3), [0.0, 0.0, 3.0])
    result = planner.plan_to_pose("hander", far, cube_world)
    assert not result.success and result.code is RejectionCode.NO_IK and result.trajectory is None
    result = planner.plan_to_joints("hander", _q_in_table(planner), cube_world)
    assert not result.success and result.code is RejectionCode.GOAL_COLLISION
    assert "table" in result.message


# ---------------------------------------------------------------- straight palm moves


def _grasped(planner, cube_world):
    """The configuration at the end of a planned top grasp of the cube."""
    X_BG = _X_BO(planner, cube_world) @ TOP
    result = planner.plan_to_pose("hander", X_BG, cube_world, approach_distance=0.1)
    assert result.success, result.message
    return X_BG, result.q_goal


def test_lift_is_a_straight_timed_checked_palm_line(planner, checker, cube_world):
    """plan_cartesian from a grasp: straight up 10 cm at a mean palm speed <= 5 cm/s, with
    the held object left out of the world; the timed curve passes the dense check."""
    kin = planner.arm("hander").kinematics
    X_BG, q_grasp = _grasped(planner, cube_world)
    held = planner.home_world()  # the cube is in the hand
    held.arm_positions["hander"] = q_grasp
    up_B = invert_pose(planner.arm("hander").X_WB)[:3, :3] @ np.array([0.0, 0.0, 1.0])
    X_BU = kin.fk(q_grasp)
    X_BU[:3, 3] += 0.10 * up_B
    lift = planner.plan_cartesian("hander", X_BU, held, speed=0.05, segment="lift")
    assert lift.success and lift.code is RejectionCode.NONE, lift.message
    traj = lift.trajectory
    assert [s[0] for s in traj.segments] == ["lift"] and traj.duration >= 0.10 / 0.05 - 1e-6
    np.testing.assert_allclose(traj.positions[0], q_grasp, atol=1e-9)
    np.testing.assert_allclose(kin.fk(traj.positions[-1])[:3, 3], X_BU[:3, 3], atol=1e-3)
    p0 = kin.fk(q_grasp)[:3, 3]
    for q in traj.sample_many(traj.dense_times(0.01))[0]:  # the executed curve, not samples
        X = kin.fk(q)
        off = X[:3, 3] - p0
        assert np.linalg.norm(off - (off @ up_B) * up_B) < 2e-3  # on the vertical line
        assert np.linalg.norm(pin.log3(X[:3, :3].T @ X_BG[:3, :3])) < 2e-2
    planner.arm("hander").limits.check(traj)
    with_cube = planner.home_world(cube_world.object_mesh, cube_world.X_WO)
    with_cube.arm_positions["hander"] = q_grasp
    assert planner.plan_cartesian("hander", X_BU, with_cube).success  # APPROACH tolerances
    lifted = planner.home_world()
    lifted.arm_positions["hander"] = lift.q_goal
    X_down = X_BU.copy()
    X_down[:3, 3] -= 0.20 * up_B  # 10 cm below the grasp: into the table
    down = planner.plan_cartesian("hander", X_down, lifted)
    assert not down.success and down.code is RejectionCode.TRAJECTORY_COLLISION
    assert "table" in down.message


def test_cartesian_moves_report_their_codes(planner, cube_world):
    kin = planner.arm("hander").kinematics
    home = planner.home_world()
    X = kin.fk(planner.arm("hander").home)
    X_far = X.copy()
    X_far[:3, 3] += np.array([1.5, 0.0, 0.0])  # out of reach: no continuous IK
    far = planner.plan_cartesian("hander", X_far, home)
    assert not far.success and far.code is RejectionCode.CARTESIAN_IK
    assert "no straight palm motion" in far.message
    buried = planner.home_world()
    buried.arm_positions["hander"] = _q_in_table(planner)
    start = planner.plan_cartesian("hander", X, buried, keep_start_contacts=False)
    assert start.code is RejectionCode.START_COLLISION and "table" in start.message
    # by default the contacts of the start are left unchecked, the rest is checked
    X_BU = kin.fk(buried.arm_positions["hander"])
    X_BU[:3, 3] += np.array([0.0, 0.0, 0.03])
    kept = planner.plan_cartesian("hander", X_BU, buried)
    assert kept.success, kept.message
    assert "not checked (in contact at the start): kg3_palm vs table" in kept.message
    with pytest.raises(PlanningError, match="palm speed"):
        planner.plan_cartesian("hander", X, home, speed=-1.0)
