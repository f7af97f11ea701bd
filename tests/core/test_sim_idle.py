"""The simulator at rest (issue 14): no physics steps while nothing moves, the world as it was.

Counts steps, never times: the driver steps while the object settles, then sleeps; the
object stays where it lies, joint states stay available, and a command wakes it.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import wait_until
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import SimDriver


def _wait(predicate) -> bool:
    return wait_until(predicate, 30.0, 0.02)


@pytest.mark.parametrize("real_time", [False, True])
def test_idle_driver_stops_stepping_and_keeps_the_world(real_time):
    scene = load_scene()
    driver = SimDriver(scene, ["hander"], obj=load_object("cube"), real_time=real_time)
    driver.start()
    try:
        assert _wait(lambda: driver.idle_waits > 0), "the simulator never came to rest"
        pose = driver.call(lambda w: w.object.pose())  # a command: it settles again, then rests
        waits = driver.idle_waits
        assert _wait(lambda: driver.idle_waits > waits + 2)
        steps, waits = driver.steps, driver.idle_waits
        states = [driver.joint_states("hander") for _ in range(3)]
        assert _wait(lambda: driver.idle_waits >= waits + 5)
        assert driver.steps == steps  # at rest: no physics step at all
        assert all(s is not None for s in states)
        np.testing.assert_allclose(driver.joint_states("hander").positions, states[0].positions)
        # the settling after a command lets it creep by micrometres and 0.1 mrad (PyBullet)
        now = driver.call(lambda w: w.object.pose())
        np.testing.assert_allclose(now[:3, 3], pose[:3, 3], atol=1e-4)
        np.testing.assert_allclose(now[:3, :3], pose[:3, :3], atol=1e-3)
        # the object lies on the table (it settled before the driver slept)
        top = scene.table.top_plane_in(np.eye(4))
        assert pose[2, 3] > top[1]
        # a command wakes it: the fingers close and open, then it rests again
        driver.gripper_command("hander", close=True)
        assert driver.steps > steps
        driver.gripper_command("hander", close=False)
        rested = driver.idle_waits
        assert _wait(lambda: driver.idle_waits > rested + 2), "no rest after the command"
        steps, rested = driver.steps, driver.idle_waits
        assert _wait(lambda: driver.idle_waits > rested + 2)
        assert driver.steps == steps
    finally:
        driver.stop()
