"""The multi-step tasks (handoff_core.sim.tasks) give the same physical outcome stepped by
the executive's in-process port (SimWorldPort) and by the real-time driver's loop
(SimDriver.run_task): a trajectory ends at the same joints, a guarded move stops when the
object lands on the table, a release stops once the fingers are free of the object.

Every assertion is on simulated time and state, never on wall time.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from handoff_core.execution.ports import SimWorldPort
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.timing import time_parameterize
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import SimDriver, TaskCancelledError
from handoff_core.sim.tasks import FingerTask, ReleaseTask, TrajectoryTask, WaitTask
from handoff_core.sim.world import GRAVITY, SimParams
from handoff_core.transforms import invert_pose, make_pose

ARMS = ("hander", "receiver")
TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])
"""A top grasp of the cube: palm 25 mm above its top face, pointing down (X_OG)."""
DROP = 0.05
"""Height [m] the cube is dropped from, above its rest pose."""


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def cube():
    return load_object("cube")


@pytest.fixture(scope="module")
def planner(scene):
    return MotionPlanner.from_scene(scene)


CONTACTS: list = []
"""The driver's robot-robot contact changes (`on_contact`)."""


@pytest.fixture(scope="module")
def driver(scene, cube):
    sim = SimDriver(scene, list(ARMS), obj=cube, real_time=False, on_contact=CONTACTS.append)
    sim.start()
    yield sim
    sim.stop()


@pytest.fixture
def port(scene, cube):
    world = SimWorldPort(scene, ARMS, SimParams(), cube)
    yield world
    world.close()


def _ik(planner, scene, X_WG: np.ndarray, arm: str = "hander") -> np.ndarray:
    entry = planner.arm(arm)
    X_BG = invert_pose(scene.arm(arm).X_WB) @ X_WG
    ik = entry.kinematics.ik(X_BG, q_seed=entry.home, rng=np.random.default_rng(0))
    assert ik.success, ik.reason
    return ik.q


def _move(planner, q0: np.ndarray, q1: np.ndarray, min_duration: float = 0.0):
    entry = planner.arm("hander")
    lim = entry.limits
    return time_parameterize(
        np.array([q0, q1]),
        entry.joint_names,
        lim.velocity,
        lim.acceleration,
        min_duration=min_duration,
    )


def _rest_pose(scene, cube) -> np.ndarray:
    return scene.object_pose_on_table(cube.vertices)


def _high_pose(planner, scene, cube) -> np.ndarray:
    """Joints with the palm 15 cm above the cube's grasp, pointing down."""
    X_WG = _rest_pose(scene, cube) @ TOP
    X_WG[2, 3] += 0.15
    return _ik(planner, scene, X_WG)


def test_a_trajectory_ends_at_the_same_joints_both_ways(planner, scene, cube, port, driver):
    home = planner.arm("hander").home
    q_high = _high_pose(planner, scene, cube)
    there = _move(planner, home, q_high)
    direct = port.move("hander", there)
    through = driver.execute("hander", there)
    for outcome in (direct, through):
        assert outcome.completed and outcome.success and not outcome.stopped, outcome.message
        assert outcome.duration == pytest.approx(there.duration)
    q_direct = port.arm_positions("hander")
    q_through = driver.state().arms["hander"].positions
    np.testing.assert_allclose(q_through, q_direct, atol=1e-3)
    np.testing.assert_allclose(q_direct, q_high, atol=0.01)  # the tracking tolerance
    back = driver.execute("hander", _move(planner, q_high, home))
    assert back.completed and back.success, back.message


def test_a_refused_trajectory_moves_nothing_both_ways(planner, port, driver):
    home = planner.arm("hander").home
    far = home.copy()
    far[0] += 1.0
    jump = _move(planner, far, home)  # starts 1 rad away from the arm
    q_before = driver.state().arms["hander"].positions
    for outcome in (port.move("hander", jump), driver.execute("hander", jump)):
        assert outcome.refused and not outcome.completed and not outcome.success
        assert "refused" in outcome.message
    np.testing.assert_allclose(driver.state().arms["hander"].positions, q_before, atol=1e-4)
    np.testing.assert_allclose(port.arm_positions("hander"), home, atol=1e-3)


def _fall_time() -> float:
    return math.sqrt(2 * DROP / GRAVITY)


def test_a_guarded_move_stops_when_the_dropped_object_touches_the_table(
    planner, scene, cube, port, driver
):
    home = planner.arm("hander").home
    q_high = _high_pose(planner, scene, cube)
    slow = _move(planner, home, q_high, min_duration=4.0)
    X_air = _rest_pose(scene, cube)
    X_air[2, 3] += DROP
    # in-process: the cube falls from the start of the move
    port.world.set_object(cube, X_air)
    t0 = port.time
    direct = port.move("hander", slow, guard_support=True)
    assert direct.stopped and not direct.completed and direct.success, direct.message
    assert direct.stopped_at - t0 == pytest.approx(_fall_time(), abs=0.02)
    assert port.object_on_table()
    # through the driver: the cube floats (no gravity) until the move runs, then falls
    driver.call(lambda w: (w.client.setGravity(0, 0, 0), w.set_object(cube, X_air)))
    outcome = {}
    mover = threading.Thread(
        target=lambda: outcome.update(o=driver.execute("hander", slow, guard_support=True))
    )
    mover.start()
    deadline = time.monotonic() + 30
    while not driver.read(lambda w: w.unit("hander").executor.busy):
        assert time.monotonic() < deadline, "the guarded move never started"
        time.sleep(0.005)
    t_fall = driver.call(lambda w: (w.client.setGravity(0, 0, -GRAVITY), w.time)[1])
    mover.join(60)
    through = outcome["o"]
    assert through.stopped and not through.completed and through.success, through.message
    assert through.stopped_at - t_fall == pytest.approx(_fall_time(), abs=0.02)
    state = driver.state()
    assert state.object_on_table
    assert np.max(np.abs(state.arms["hander"].positions - q_high)) > 0.05  # stopped short
    back = _move(planner, state.arms["hander"].positions, home)
    assert driver.execute("hander", back).success
    driver.reset(None, None)


def test_a_release_stops_once_the_fingers_are_free(planner, scene, cube, port, driver):
    q_grasp = _ik(planner, scene, _rest_pose(scene, cube) @ TOP)
    q_open = port.world.unit("hander").gripper.q_open
    results = []
    for world_port in (port, None):
        if world_port is not None:
            world_port.world.unit("hander").arm.reset(q_grasp, q_open)
            world_port.wait(0.3)
            closed = world_port.fingers("hander")
            released = world_port.release("hander", q_open, 0.05)
            q_after = world_port.finger_positions("hander")
        else:
            driver.reset(None, None)
            driver.call(lambda w: w.unit("hander").arm.reset(q_grasp, q_open))
            driver.run_task(WaitTask(0.3))
            closed = driver.run_task(FingerTask("hander"))
            released = driver.run_task(ReleaseTask("hander", q_open, 0.05))
            q_after = driver.state().arms["hander"].finger_positions
        assert not closed.timed_out and len(closed.contacts) >= 3  # the cube is gripped
        assert released.contacts == []  # free of the object ...
        full = float(np.max(np.abs(closed.positions - q_open)))
        assert 0.0 < released.opening < full - 0.2  # ... long before the fingers were open
        np.testing.assert_allclose(q_after, released.positions, atol=0.02)  # and stopped there
        results.append(released)
    assert results[0].opening == pytest.approx(results[1].opening, abs=0.05)
    driver.reset(None, None)


def test_a_new_trajectory_preempts_the_running_one_and_a_cancel_stops_it(
    planner, scene, cube, driver
):
    home = planner.arm("hander").home
    q_high = _high_pose(planner, scene, cube)
    slow = _move(planner, home, q_high, min_duration=20.0)
    errors = []

    def run() -> None:
        try:
            driver.execute("hander", slow)
        except TaskCancelledError as exc:
            errors.append(exc)

    mover = threading.Thread(target=run)
    mover.start()
    deadline = time.monotonic() + 30
    while not driver.read(lambda w: w.unit("hander").executor.busy):
        assert time.monotonic() < deadline, "the move never started"
        time.sleep(0.005)
    assert driver.cancel_tasks("hander") == 1
    mover.join(30)
    assert len(errors) == 1 and errors[0].reason == "cancelled"
    assert errors[0].outcome.stopped and not errors[0].outcome.completed
    assert not driver.read(lambda w: w.unit("hander").executor.busy)
    with pytest.raises(TaskCancelledError, match="scene reset"):
        threading.Timer(0.2, lambda: driver.reset(None, None)).start()
        driver.run_task(WaitTask(1e4), timeout=60)
    with pytest.raises(Exception, match="no simulated arm 'elbow'"):
        driver.run_task(TrajectoryTask("elbow", slow))


def test_the_monitor_marks_phases_and_reports_contacts_of_the_robots(planner, scene, driver):
    driver.reset(None, None)
    state = driver.monitor_command()
    assert state.phase == "setup" and state.stats.holder == "" and not state.airborne
    marked = driver.monitor_command("carry", "hander", True, True, wait=0.1)
    assert marked.phase == "carry" and marked.airborne and marked.stats.holder == "hander"
    # the wait's steps at least (the world may still settle after the reset)
    assert marked.stats.steps >= round(0.1 / SimParams().time_step)
    assert marked.sim_time >= state.sim_time + 0.1 - 1e-9
    assert not marked.stats.robots_touched and marked.stats.min_robot_distance > 0.1
    np.testing.assert_allclose(driver.object_pose()[1], marked.X_WO, atol=1e-3)
    with pytest.raises(Exception, match="holder 'elbow'"):
        driver.monitor_command(holder="elbow", set_holder=True)
    with pytest.raises(Exception, match="wait must be"):
        driver.monitor_command(wait=math.nan)
    assert CONTACTS == []  # the arms never touched so far
    # both palms teleported 2 cm apart, facing each other: the hands overlap
    R_h = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # z of G along +x of W
    R_r = np.array([[0.0, 0, -1], [0, -1, 0], [-1, 0, 0]])  # z of G along -x of W
    p, dx = np.array([0.55, 0.0, 1.0]), np.array([0.01, 0.0, 0.0])
    q_h = _ik(planner, scene, make_pose(R_h, p - dx))
    q_r = _ik(planner, scene, make_pose(R_r, p + dx), "receiver")

    def overlap(w) -> None:
        for arm, q in (("hander", q_h), ("receiver", q_r)):
            w.unit(arm).arm.reset(q, w.unit(arm).model.q_open)

    driver.call(overlap)
    touched = driver.monitor_command(wait=0.05)
    assert touched.stats.robots_touched and touched.stats.min_robot_distance <= 0.0
    assert len(CONTACTS) == 1 and CONTACTS[0].begin and CONTACTS[0].phase == "carry"
    assert CONTACTS[0].pairs and all(" vs receiver/" in c for c in CONTACTS[0].pairs)
    assert CONTACTS[0].pairs[0].startswith("hander/")
    assert set(CONTACTS[0].pairs) <= set(touched.stats.robot_contact_links)
    reset = driver.reset(None, None)  # the arms go home: the contact ends in the setup phase
    assert "scene reset" in reset
    fresh = driver.monitor_command(wait=0.05)
    assert fresh.phase == "setup" and fresh.stats.holder == "" and not fresh.airborne
    assert not fresh.stats.robots_touched
    assert [c.begin for c in CONTACTS] == [True, False] and CONTACTS[1].phase == "setup"
    assert CONTACTS[1].sim_time > CONTACTS[0].sim_time


def test_a_lockstep_driver_steps_the_same_physics_as_the_in_process_port(
    planner, scene, cube, port
):
    """With `lockstep` the world stands still between commands, as in SimWorldPort: the
    same commands give the same simulated times and states (to rounding)."""
    sim = SimDriver(scene, list(ARMS), obj=cube, real_time=False, lockstep=True)
    sim.start()
    try:
        home = planner.arm("hander").home
        there = _move(planner, home, _high_pose(planner, scene, cube))
        q_shape = np.full(6, 0.4)
        port.wait(0.3)
        sim.monitor_command(wait=0.3)
        direct = [port.move("hander", there), port.fingers("hander", q_shape)]
        through = [sim.execute("hander", there), sim.run_task(FingerTask("hander", q_shape))]
        port.wait(0.2)
        state = sim.monitor_command(wait=0.2)
        assert state.sim_time == pytest.approx(port.time, abs=1e-9)
        assert through[0].duration == pytest.approx(direct[0].duration, abs=1e-9)
        np.testing.assert_allclose(through[1].positions, direct[1].positions, atol=1e-9)
        for arm in ARMS:
            np.testing.assert_allclose(
                state.arms[arm].positions, port.arm_positions(arm), atol=1e-9
            )
        np.testing.assert_allclose(state.X_WO, port.object_pose(), atol=1e-9)
        assert state.stats.steps == port.stats().steps
        idle = sim.steps
        time.sleep(0.2)
        assert sim.steps == idle  # nothing runs: no step
    finally:
        sim.stop()
