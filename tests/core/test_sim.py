"""handoff_core.sim: trajectory execution, object bodies, arm tracking, KG-3 closing, driver,
trial; and the one Trajectory type's interpolation, limits and message-free checks."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pytest
import trimesh

from handoff_core.errors import TrajectoryError
from handoff_core.gripper import load_gripper
from handoff_core.motion import MotionPlanner
from handoff_core.motion.limits import JointLimits
from handoff_core.motion.timing import time_parameterize
from handoff_core.motion.trajectory import (
    Trajectory,
    concatenate,
    dense_collision_check,
    monotone_slopes,
)
from handoff_core.objects import load_object, object_from_mesh
from handoff_core.scene import load_scene
from handoff_core.sim.bodies import DEFAULT_DENSITY, hull_vertices, mass_properties
from handoff_core.sim.driver import SimDriver
from handoff_core.sim.executor import START_GAP_TOLERANCE
from handoff_core.sim.trial import blend_posture, shake_trajectory
from handoff_core.sim.world import SimWorld
from handoff_core.transforms import invert_pose, make_pose
from handoff_core.trial_cli import register

NAMES = [f"jaco_joint_{i}" for i in range(1, 7)]
LIMITS = JointLimits(
    NAMES,
    np.array([-6.28, 0.82, 0.33, -6.28, -6.28, -6.28]),
    np.array([6.28, 5.46, 5.95, 6.28, 6.28, 6.28]),
    np.array([0.628, 0.628, 0.628, 0.838, 0.838, 0.838]),
    np.full(6, 3.49),
)
HOME = np.array([0.0, 3.40, 1.40, 0.0, 2.0, 0.0])
TRACKING_TOLERANCE = 0.01  # rad: final error of every executed trajectory (the driver's default)
CURVE_TOLERANCE = 1e-3
"""Largest executed deviation [rad] from the checked curve at any physics step: a tenth of
the dense check's resolution (MotionParams.dense_resolution, 0.01 rad, the joint step
between two checked configurations), so every executed configuration lies well within
the spacing the check vouches for (with the JACO's ~1 m reach, 1 mm at the palm against
the 1 cm padding of free motion). Measured: about 3e-5 rad."""


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def world(scene):
    w = SimWorld(scene, ["hander"])
    yield w
    w.close()


# ---------------------------------------------------------------------- trajectories


def _traj(times, positions, velocities=None, names=NAMES, accelerations=None):
    return Trajectory(
        list(names),
        np.asarray(times, float),
        np.asarray(positions, float),
        velocities,
        accelerations,
    )


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        (([1.0], [[0.0]], None, ["jaco_joint_9"]), "unknown joint names ['jaco_joint_9']"),
        (([1.0, 1.0], [HOME, HOME]), "strictly increasing"),
        (([1.0, 0.5], [HOME, HOME]), "point 1 at 0.5 s does not come after point 0"),
        (
            ([1.0], [HOME + np.array([0, 3.0, 0, 0, 0, 0])]),
            "jaco_joint_2 = 6.4 rad is outside its limits",
        ),
        (([1.0], [HOME], np.array([[0, 0, 0, 0, 0, 2.0]])), "jaco_joint_6 velocity 2 rad/s"),
        (
            ([1.0], [HOME], None, NAMES, np.array([[0, 0, 4.0, 0, 0, 0]])),
            "jaco_joint_3 acceleration 4 rad/s^2 exceeds",
        ),
        (([1.0, 1.1], [HOME, HOME + 0.2]), "(2 rad/s), beyond its limit"),
        (([1.0], [[np.nan] * 6]), "NaN"),
        (([], np.zeros((0, 6))), "no points"),
        (([1.0], [[0.0, 1.0]], None, NAMES[:3]), "positions must be"),
        (([-0.5], [HOME]), "negative"),
        (([1.0], [[1.0, 1.0]], None, [NAMES[1], NAMES[1]]), "duplicate"),
    ],
)
def test_bad_trajectories_are_refused_with_the_reason(args, reason):
    """Structure is checked on construction, limits by JointLimits.check: one error type."""
    with pytest.raises(TrajectoryError) as info:
        LIMITS.check(_traj(*args))
    assert reason in str(info.value)


def test_sampling_passes_through_the_points_and_never_overshoots():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    q = np.zeros((5, 6))
    q[:, 1] = [1.0, 2.0, 2.0, 1.5, 3.0]  # plateau and reversal: monotone slopes must not bulge
    q[:, 0] = [0.0, 0.1, 0.4, 0.5, 0.5]
    traj = _traj(t, q)
    for ti, qi in zip(t, q, strict=True):
        assert np.allclose(traj.sample(ti)[0], qi)
    dense = np.array([traj.sample(x)[0] for x in np.linspace(0, 4, 401)])
    for k in range(4):  # each segment stays between its end values
        seg = dense[100 * k : 100 * (k + 1) + 1]
        lo, hi = np.minimum(q[k], q[k + 1]), np.maximum(q[k], q[k + 1])
        assert np.all(seg >= lo - 1e-9) and np.all(seg <= hi + 1e-9)
    v = monotone_slopes(t, q)
    assert np.allclose(v[[0, -1]], 0.0) and v[2, 1] == 0.0  # rest at the ends, flat at the plateau


def test_sampled_velocity_is_the_derivative_of_the_position():
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.uniform(-0.2, 0.2, (6, 6)), axis=0) + HOME
    for v in (None, rng.uniform(-0.3, 0.3, (6, 6))):  # estimated and given velocities
        traj = _traj(np.arange(6) * 0.7, q, v)
        for x in np.linspace(0.05, 3.4, 17):
            h = 1e-6
            fd = (traj.sample(x + h)[0] - traj.sample(x - h)[0]) / (2 * h)
            assert np.allclose(traj.sample(x)[1], fd, atol=1e-5)
        # at the samples: the sample's position and velocity (C1 through every sample)
        pos, vel = traj.sample_many(traj.times[1:-1])
        assert np.allclose(pos, q[1:-1]) and np.allclose(vel, traj.point_velocities()[1:-1])


def test_dense_times_bound_the_joint_step_of_the_cubic_not_the_chord():
    """A segment whose samples coincide but whose velocities do not: the chord stands
    still, the cubic (1) bulges by h v / 4; the dense check must see the bulge."""
    h, v = 1.0, 0.8
    q = np.tile(HOME, (2, 1))
    dq = np.zeros((2, 6))
    dq[0, 0], dq[1, 0] = v, -v
    traj = _traj([0.0, h], q, dq)
    t = traj.dense_times(0.01)
    pos, _ = traj.sample_many(t)
    assert np.max(np.abs(np.diff(pos, axis=0))) <= 0.01 + 1e-12
    assert np.max(pos[:, 0] - HOME[0]) == pytest.approx(h * v / 4, rel=1e-3)
    assert t[0] == 0.0 and t[-1] == h and len(t) <= 2 + np.ceil(h * v / 0.01)
    hit = dense_collision_check(traj, lambda qk, _seg: qk[0] - HOME[0] < 0.1, 0.01)
    assert hit is not None and 0.0 < hit[0] < h  # the chord (q constant) would pass


def test_concatenate_joins_at_the_junction_and_refuses_a_gap():
    a = time_parameterize(np.array([HOME, HOME + 0.3]), NAMES, LIMITS.velocity, LIMITS.acceleration)
    b = time_parameterize(
        np.array([HOME + 0.3, HOME]), NAMES, LIMITS.velocity, LIMITS.acceleration, segment="back"
    )
    ab = concatenate([a, b])
    assert len(ab.times) == len(a.times) + len(b.times) - 1
    assert ab.duration == pytest.approx(a.duration + b.duration)
    assert [s[0] for s in ab.segments] == ["transit", "back"]
    np.testing.assert_allclose(ab.segment("back").positions, b.positions)
    np.testing.assert_allclose(ab.segment("back").times, b.times, atol=1e-12)
    LIMITS.check(ab)
    with pytest.raises(TrajectoryError, match=r"starts 0\.3 rad away"):
        concatenate([a, a])


def test_with_start_prepends_the_current_state_or_refuses_a_jump():
    traj = _traj([2.0], [HOME + 0.1])
    started = traj.with_start(HOME, tolerance=START_GAP_TOLERANCE)
    assert started.times.tolist() == [0.0, 2.0] and np.allclose(started.positions[0], HOME)
    with pytest.raises(TrajectoryError, match=r"more than 0\.05 rad away"):
        _traj([0.0, 1.0], [HOME + 0.2, HOME]).with_start(HOME, tolerance=START_GAP_TOLERANCE)


def test_shake_stays_within_the_arm_limits_and_returns_to_start():
    shake = shake_trajectory(HOME, NAMES, [0, 3, 5], 0.16, 1.0, 2.0)
    LIMITS.check(shake)
    assert np.max(np.abs(shake.velocities)) <= 0.51
    assert np.allclose(shake.positions[-1], HOME, atol=1e-9) and np.max(
        np.abs(shake.positions[:, 0] - HOME[0])
    ) == pytest.approx(0.16, abs=1e-3)


def test_approach_posture_blends_each_finger_on_its_own():
    g = load_gripper(load_scene().arm("hander").gripper)
    q_shape = g.joint_positions(np.array([0.3, 0.6]))
    q = blend_posture(g, np.array([0.0, 1.0, 0.5]), q_shape)
    thumb, index, pinkie = (f.joint_indices for f in g.fingers)
    assert np.allclose(q[thumb], g.q_open[thumb]) and np.allclose(q[index], q_shape[index])
    assert np.allclose(q[pinkie], 0.5 * (g.q_open[pinkie] + q_shape[pinkie]))


# ---------------------------------------------------------------------- object bodies


def test_cube_mass_properties_follow_from_volume_and_density():
    cube = load_object("cube")
    mp = mass_properties(cube.mesh, DEFAULT_DENSITY)
    a = 0.073
    assert mp.mass == pytest.approx(DEFAULT_DENSITY * a**3, rel=1e-9)
    assert np.allclose(mp.principal_moments, mp.mass * a**2 / 6, rtol=1e-6)
    assert np.allclose(mp.X_OI[:3, 3], 0.0, atol=1e-9)


def test_sphere_hull_is_reduced_and_stays_close_to_the_sphere():
    sphere = load_object("sphere")
    V = hull_vertices(sphere.mesh)
    assert len(V) <= 256
    r = np.linalg.norm(V, axis=1)
    assert np.all(r <= 0.038 + 1e-9)
    hull = trimesh.convex.convex_hull(V)
    inscribed = np.min(np.abs(np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])))
    assert inscribed > 0.038 - 0.001  # the reduced hull's faces are within 1 mm of the sphere


def test_object_pose_is_reported_in_its_own_frame_even_with_an_offset_centre_of_mass(world):
    cone = trimesh.creation.cone(radius=0.03, height=0.08, sections=24)  # COM 2 cm above O
    obj = object_from_mesh(cone.vertices, cone.faces, "cone")
    X = make_pose(np.eye(3), [0.4, 0.2, 1.2])
    body = world.set_object(obj, X)
    assert np.allclose(body.pose(), X, atol=1e-9)
    assert body.mass_properties.X_OI[2, 3] == pytest.approx(0.02, abs=1e-4)
    world.set_object(None)


def test_object_settles_on_the_table_where_the_scene_puts_it(world, scene):
    obj = load_object("small_box")
    body = world.set_object(obj)
    X0 = scene.object_pose_on_table(obj.vertices)
    world.run(0.5)
    X = body.pose()
    assert np.linalg.norm(X[:3, 3] - X0[:3, 3]) < 0.002
    assert world.object_on_table()
    v, w = body.velocity()
    assert np.linalg.norm(v) < 1e-3 and np.linalg.norm(w) < 1e-2
    world.set_object(None)


# ---------------------------------------------------------------------- arm and gripper


def _timed(limits: JointLimits, a: np.ndarray, b: np.ndarray) -> Trajectory:
    return time_parameterize(np.array([a, b]), limits.names, limits.velocity, limits.acceleration)


def test_arm_tracks_a_trajectory_within_tolerance(world):
    unit = world.unit("hander")
    q0 = unit.arm.arm_positions()
    goal = q0 + np.array([0.4, -0.3, 0.3, 0.5, -0.4, 0.6])
    traj = _timed(unit.arm.limits, q0, goal)
    unit.executor.start(unit.executor.prepare(traj))
    reports = []
    while not reports:
        reports = world.step()
    ((name, report),) = reports
    assert name == "hander" and report.success, report.message
    assert report.final_error < TRACKING_TOLERANCE and report.max_error < 2 * TRACKING_TOLERANCE
    assert np.max(np.abs(unit.arm.arm_positions() - goal)) < TRACKING_TOLERANCE
    unit.executor.start(unit.executor.prepare(_timed(unit.arm.limits, goal, q0)))
    while not world.step():
        pass


def test_executed_path_follows_the_checked_curve_at_every_control_step(scene):
    """A plan of the motion planner (transit around the table, straight approach to a
    grasp of the cube), run by the simulator: the joint positions measured after every
    physics step stay within CURVE_TOLERANCE of the curve the planner's dense check
    evaluated, the Trajectory's one interpolation at that time."""
    world = SimWorld(scene, ["hander"])
    try:
        unit = world.unit("hander")
        cube = load_object("cube")
        world.set_object(cube)
        planner = MotionPlanner.from_scene(scene)
        X_WO = world.object.pose()
        state = planner.home_world(cube.mesh, X_WO)
        state.arm_positions["hander"] = unit.arm.arm_positions()
        X_BO = invert_pose(unit.arm.X_WB) @ X_WO
        X_OG = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # from above
        result = planner.plan_to_pose("hander", X_BO @ X_OG, state, approach_distance=0.08)
        assert result.success, result.message
        traj = result.trajectory
        assert [s[0] for s in traj.segments] == ["transit", "approach"]
        unit.executor.start(unit.executor.prepare(traj))
        dt = world.params.time_step
        errors, reports, k = [], [], 0
        while not reports:
            reports = world.step()
            k += 1
            if k * dt <= traj.duration:
                errors.append(np.max(np.abs(unit.arm.arm_positions() - traj.position_at(k * dt))))
        ((_, report),) = reports
        assert report.success, report.message
        assert len(errors) == int(traj.duration / dt + 1e-9)  # every control step compared
        assert max(errors) < CURVE_TOLERANCE, max(errors)
        X_WG = unit.arm.palm_pose()
        assert np.linalg.norm(X_WG[:3, 3] - (X_WO @ X_OG)[:3, 3]) < 0.01
    finally:
        world.close()


def test_fingers_close_in_free_air_with_the_coupling_until_their_limits(world):
    g = world.unit("hander").gripper
    g.open()
    while not g.done:
        world.step()
    g.close()
    world.run(0.4)
    q = g.positions()
    prox, dist = q[[0, 2, 4]], q[[1, 3, 5]]
    assert np.all(prox > 0.3) and np.allclose(dist / prox, 0.5, atol=0.08)  # free coupling 0.5
    while not g.done:
        world.step()
    assert not g.timed_out
    assert np.allclose(g.positions(), world.unit("hander").model.joint_upper, atol=0.02)
    g.open()
    while not g.done:
        world.step()
    assert np.allclose(g.positions(), 0.0, atol=0.03)


def test_fingers_stall_on_an_object_held_by_contact_only(world):
    unit = world.unit("hander")
    world.client.setGravity(0, 0, 0)
    try:
        R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # cylinder axis along y of G
        body = world.set_object(
            load_object("small_cylinder"), unit.arm.palm_pose() @ make_pose(R, [0, 0, 0.05])
        )
        unit.gripper.close(8.0)
        while not unit.gripper.done:
            world.step()
        assert not unit.gripper.timed_out
        links = world.object_contacts("hander")
        assert {"kg3_thumb_distal", "kg3_index_distal", "kg3_pinkie_distal"} <= set(links)
        q = unit.gripper.positions()
        assert np.all(q < unit.model.joint_upper - 0.1)  # stopped by the object, not the limits
        assert world.client.getNumConstraints() == 0  # nothing welds the object to the hand
        forces = [f for _, f in unit.arm.contacts_with(body.id)]
        assert 1.0 < sum(forces) < 100.0
    finally:
        world.client.setGravity(0, 0, -9.81)
        world.set_object(None)
        unit.gripper.open()
        while not unit.gripper.done:
            world.step()


# ---------------------------------------------------------------------- driver and trial


def test_driver_refuses_bad_trajectories_and_keeps_running(scene):
    events = []
    driver = SimDriver(scene, ["hander"], real_time=False, on_event=events.append)
    driver.start()
    try:
        q0 = driver.joint_states("hander").positions[:6].copy()
        for bad in (
            _traj([1.0], [[0.0]], names=["elbow"]),
            _traj([1.0], [HOME + np.array([0, 0, 9.0, 0, 0, 0])]),
            _traj([0.0, 1.0], [HOME + np.array([0, 0.2, 0, 0, 0, 0]), HOME]),  # a jump
        ):
            with pytest.raises(TrajectoryError):
                driver.submit_trajectory("hander", bad)
        assert [e.success for e in events] == [False] * 3
        assert "more than 0.05 rad away" in events[2].message
        assert all("refused: " in e.message for e in events)
        time.sleep(0.1)
        assert driver.running
        assert np.allclose(driver.joint_states("hander").positions[:6], q0, atol=1e-3)
    finally:
        driver.stop()


def _trial_cli(argv):
    parser = argparse.ArgumentParser(prog="handoff")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["trial", *argv])
    return args.func(args)


def test_trial_cli_refuses_an_unknown_object(capsys):
    assert _trial_cli(["--object", "teapot"]) == 2
    assert "unknown object id 'teapot'" in capsys.readouterr().err


def test_grasp_trial_runs_end_to_end_on_the_cube(capsys):
    status = _trial_cli(["--object", "cube", "--seed", "0", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert status == 0 and result["success"] and result["stage"] == "done", result["reason"]
    assert result["lift_achieved"] > 0.05 and result["contacts_final"]
    assert result["finger_force"] == pytest.approx(40.0 / 3)  # gripper yaml grip force / 3 fingers
    assert result["friction_pad_object"] == pytest.approx(0.5)
    assert set(result["executions"]) == {"transfer", "approach", "lift", "hold"}
    assert all(e["success"] for e in result["executions"].values())
    # every arm motion but the shake came from the motion stack, each with its code
    assert {k: v["code"] for k, v in result["motions"].items()} == {
        "transfer": "NONE",
        "lift": "NONE",
    }
    assert result["lift_straight"]
    assert 1.0 < result["normal_force_final"] < 150.0  # squeezed by the finger motors only
