"""Replacing the simulated object reuses its PyBullet shapes, so the simulator's memory
stays flat over successive executions (issue 12's soak: `/reset_scene` between goals).

PyBullet frees a mesh shape only when its client disconnects; before the shapes were
cached, 380 replacements grew the process by 39 MB."""

from __future__ import annotations

import pytest

from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.world import SimParams, SimWorld


def resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


@pytest.fixture(scope="module")
def world():
    w = SimWorld(load_scene(), ["hander", "receiver"], SimParams())
    yield w
    w.close()


def test_the_same_object_gets_the_same_shapes_another_gets_its_own(world):
    cube, sphere = load_object("cube"), load_object("sphere")
    first = world.set_object(cube).shape_ids
    assert world.set_object(load_object("cube")).shape_ids == first  # equal content
    assert world.set_object(sphere).shape_ids != first
    assert world.set_object(cube).shape_ids == first
    assert world.client.getNumBodies() == 4  # two arms, the table, the object


def test_memory_stays_flat_over_successive_replacements(world):
    objects = [load_object(o) for o in ("cube", "sphere", "small_cylinder", "small_box")]
    for obj in objects:
        world.set_object(obj)
    before = resident_mb()
    for i in range(200):
        world.set_object(objects[i % len(objects)])
    grown = resident_mb() - before
    assert grown < 8.0, f"{grown:.1f} MB over 200 replacements"
    assert world.client.getNumBodies() == 4
