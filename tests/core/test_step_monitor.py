"""The step monitor's robot-robot distance: each query measures only the pairs nearer than
the phase's minimum so far, and the minimum is the one full-horizon queries give, down to
interpenetration (negative distances)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handoff_core.execution.monitor import DISTANCE_HORIZON, StepMonitor
from handoff_core.motion import MotionPlanner
from handoff_core.scene import load_scene
from handoff_core.sim.world import SimParams, SimWorld
from handoff_core.transforms import invert_pose, make_pose

DOWN = np.diag([1.0, -1.0, -1.0])  # palm z along -z_W


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def world(scene):
    w = SimWorld(scene, ["hander", "receiver"], SimParams())
    yield w
    w.close()


def _ik(planner: MotionPlanner, scene, arm: str, X_WG: np.ndarray, seed) -> np.ndarray:
    X_BG = invert_pose(scene.arm(arm).X_WB) @ X_WG
    ik = planner.arm(arm).kinematics.ik(X_BG, seed, restarts=20, rng=np.random.default_rng(0))
    assert ik.success, f"no IK for the {arm} at {X_WG[:3, 3]}"
    return ik.q


def _approach(scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """(hander joints, receiver joints): both palms face down 6 cm over the handoff
    height, the hander's over the handoff point, the receiver's from 25 cm to 5 cm beside it."""
    planner = MotionPlanner.from_scene(scene)
    p = scene.X_WO_handoff[:3, 3]
    q_h = _ik(planner, scene, "hander", make_pose(DOWN, p + np.array([0.0, 0.0, 0.06])), None)
    out, q_r = [], None
    for d in np.linspace(0.25, 0.05, 12):
        q_r = _ik(planner, scene, "receiver", make_pose(DOWN, p + np.array([d, 0.0, 0.06])), q_r)
        out.append((q_h, q_r))
    return out


def _full_horizon_distance(world: SimWorld, monitor: StepMonitor) -> float:
    points = world.client.getClosestPoints(monitor.a.id, monitor.b.id, DISTANCE_HORIZON)
    return min((float(p[8]) for p in points), default=math.inf)


def test_the_phase_minimum_is_that_of_full_horizon_queries(world, scene):
    monitor = StepMonitor(world, ("hander", "receiver"), None)
    monitor.begin("approach")
    hander, receiver = world.unit("hander"), world.unit("receiver")
    seen, pruned = [], 0
    poses = _approach(scene)
    for q_h, q_r in poses:
        hander.arm.reset(q_h, hander.model.q_open)
        receiver.arm.reset(q_r, receiver.model.q_open)
        seen.append(_full_horizon_distance(world, monitor))
        below = monitor.current.min_robot_distance
        near = world.client.getClosestPoints(monitor.a.id, monitor.b.id, min(below, 1.0))
        full = world.client.getClosestPoints(monitor.a.id, monitor.b.id, DISTANCE_HORIZON)
        pruned += len(full) - len(near)
        monitor.after_step()
        assert monitor.current.min_robot_distance == min(seen)  # after every step
    assert seen[0] > 0.05 and min(seen) < 0.0  # apart at first, then interpenetrating
    assert monitor.current.min_robot_distance == min(seen)
    assert pruned > 0  # the bounded queries measured fewer pairs
    receiver.arm.reset(poses[0][1], receiver.model.q_open)  # apart again
    assert monitor.robot_distance() == seen[0]
    assert monitor.robot_distance(below=seen[0] / 2) == math.inf  # no pair that near
