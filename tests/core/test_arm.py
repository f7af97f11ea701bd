"""ArmModel (Pinocchio) on config/robots/jaco_kg3.urdf: FK, multi-start IK, reach, errors."""

import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handoff_core.arm import IkResult, load_arm
from handoff_core.errors import RobotError
from handoff_core.robot_description import dh_forward, load_arm_description

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "config" / "robots" / "jaco_kg3.urdf"
ARM_YAML = ROOT / "config" / "robots" / "jaco.yaml"


@pytest.fixture(scope="module")
def arm():
    return load_arm(URDF, "kg3_palm")


def _rotation_angle(R):
    return float(np.linalg.norm(pin.log3(R)))


def test_fingers_are_locked_out_leaving_the_six_arm_joints(arm):
    assert arm.nq == 6
    assert arm.joint_names == [f"jaco_joint_{i}" for i in range(1, 7)]
    np.testing.assert_allclose(arm.lower[1:3], np.radians([47, 19]))
    np.testing.assert_allclose(arm.upper[1:3], np.radians([313, 341]))
    np.testing.assert_allclose(arm.velocity_limit, np.radians([36, 36, 36, 48, 48, 48]))


def test_fk_matches_the_dh_table(arm):
    desc = load_arm_description(ARM_YAML)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = arm.random_configuration(rng)
        np.testing.assert_allclose(arm.fk(q), dh_forward(desc, q) @ desc.X_nG, atol=1e-9)
    batch = np.stack([arm.random_configuration(rng) for _ in range(3)])
    assert arm.fk(batch).shape == (3, 4, 4)


def test_candle_configuration_is_vertical(arm):
    # Kinova angles q2 = q3 = 180 deg: upper arm and forearm straight up from the shoulder
    # (D1 = 0.2755 m); the palm is then D1 + the straight-arm length above the base.
    q = np.radians([0.0, 180.0, 180.0, 0.0, 0.0, 0.0])
    X = arm.fk(q)
    np.testing.assert_allclose(X[:2, 3], [0.0, 0.0643], atol=2e-3)
    assert X[2, 3] > 0.2755 + 0.41 + 0.2073  # above the wrist: shoulder + arm + forearm


def test_fk_ik_round_trip_succeeds_on_99_percent(arm):
    rng = np.random.default_rng(42)
    n, ok, times = 300, 0, []
    for _ in range(n):
        q = arm.random_configuration(rng)
        X = arm.fk(q)
        arm.fk(arm.random_configuration(rng))  # leave stale kinematics data behind
        r = arm.ik(X, rng=rng)
        times.append(r.time)
        if not r.success:
            continue
        X_r = arm.fk(r.q)  # check independently of the solver's own bookkeeping
        assert np.linalg.norm(X_r[:3, 3] - X[:3, 3]) <= 1e-3
        assert _rotation_angle(X_r[:3, :3].T @ X[:3, :3]) <= 1e-2
        assert r.position_error <= 1e-3 and r.rotation_error <= 1e-2
        assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)
        ok += 1
    print(
        f"\nIK round trip: {ok}/{n} ok, median {np.median(times) * 1e3:.2f} ms, "
        f"p95 {np.percentile(times, 95) * 1e3:.2f} ms"
    )
    assert ok >= 0.99 * n


def test_ik_respects_joint_limits_even_from_a_seed_outside_them(arm):
    rng = np.random.default_rng(7)
    q_true = arm.random_configuration(rng)
    X = arm.fk(q_true)
    seed = arm.upper + 1.0  # outside every limit
    r = arm.ik(X, seed, rng=rng)
    assert r.success
    assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)
    # a seed at the solution converges at once
    r2 = arm.ik(X, q_true, restarts=0)
    assert r2.success and r2.starts == 1 and r2.iterations <= 2


def test_unreachable_pose_fails_fast_with_a_reason(arm):
    X = np.eye(4)
    X[:3, 3] = arm.shoulder + np.array([2.0, 0.0, 0.0])
    t0 = time.perf_counter()
    r = arm.ik(X, rng=np.random.default_rng(0))
    dt = time.perf_counter() - t0
    assert isinstance(r, IkResult)
    assert not r.success
    assert "reach" in r.reason and "2.000 m" in r.reason
    assert r.iterations == 0 and r.starts == 0
    assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)
    print(f"\nunreachable pose rejected in {dt * 1e6:.0f} us")


def test_reach_is_about_0p9_m(arm):
    # Palm surface G: 0.110 m past the last wrist centre; Kinova's 0.9 m is to the hand
    # centre (DH frame 6), 0.05 m further along the approach.
    assert 0.84 <= arm.reach <= 0.90
    rng = np.random.default_rng(5)
    hand_centre = max(
        np.linalg.norm(X[:3, 3] + 0.05 * X[:3, 2] - arm.shoulder)
        for X in (arm.fk(arm.random_configuration(rng)) for _ in range(1500))
    )
    assert 0.87 <= hand_centre <= 0.93
    # the reach bounds every FK sample and the pre-filter accepts every FK position
    P = np.array([arm.fk(arm.random_configuration(rng))[:3, 3] for _ in range(500)])
    assert np.all(np.linalg.norm(P - arm.shoulder, axis=1) <= arm.reach + 1e-9)
    assert np.all(arm.reachable(P))
    assert not arm.reachable(arm.shoulder + np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(arm.shoulder, [0.0, 0.0, 0.2755], atol=1e-9)


@pytest.mark.parametrize("backend", ["numba", "pinocchio"])
def test_ik_rejects_an_invalid_target(backend):
    arm = load_arm(URDF, "kg3_palm", backend)
    mirrored = np.diag([1.0, 1.0, -1.0, 1.0])  # orthonormal, det -1
    mirrored[:3, 3] = [0.3, 0.0, 0.5]
    with pytest.raises(RobotError, match="rotation"):
        arm.ik(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(RobotError, match="rotation"):
        arm.ik(mirrored)
    with pytest.raises(RobotError, match="pose"):
        arm.ik(np.eye(3))
    not_finite = np.eye(4)
    not_finite[0, 3] = np.nan
    with pytest.raises(RobotError, match="finite"):
        arm.ik(not_finite)
    X = arm.fk(0.5 * (arm.lower + arm.upper))
    with pytest.raises(RobotError, match=r"q_seed must have shape \(6,\)"):
        arm.ik(X, np.zeros(3))
    with pytest.raises(RobotError, match=r"rest must have shape \(6,\)"):
        arm.ik(X, rest=np.zeros(7))
    assert arm.ik(X, restarts=2).success  # the arm still solves after the refusals


def test_malformed_urdf_raises_robot_error(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotError, match=r"bad\.urdf"):
        load_arm(bad, "a")
    with pytest.raises(RobotError, match="does not exist"):
        load_arm(tmp_path / "none.urdf", "a")
    with pytest.raises(RobotError, match="no frame 'nowhere'"):
        load_arm(URDF, "nowhere")


def test_continuous_arm_joints_are_rejected(tmp_path):
    urdf = tmp_path / "cont.urdf"
    urdf.write_text(
        "<robot name='c'><link name='a'/><link name='b'/>"
        "<joint name='j' type='continuous'><parent link='a'/><child link='b'/>"
        "<axis xyz='0 0 1'/></joint></robot>"
    )
    with pytest.raises(RobotError, match="one coordinate"):
        load_arm(urdf, "b")


def test_random_configuration_within_limits(arm):
    rng = np.random.default_rng(9)
    Q = np.array([arm.random_configuration(rng) for _ in range(100)])
    assert np.all(arm.lower <= Q) and np.all(arm.upper >= Q)
    assert arm.model.nq == 6 and arm.data is not None
