"""Fixtures shared by the core tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from handoff_core.execution import ExecutionParams
from handoff_core.execution.attached import HandModels
from handoff_core.execution.choice import GraspChecks
from handoff_core.execution.final_pose import final_pose_on_table
from handoff_core.motion import MotionPlanner
from handoff_core.objects import load_object
from handoff_core.scene import load_scene


@pytest.fixture(scope="session")
def scene_checks() -> Callable[[str], GraspChecks]:
    """A builder of the executive's `GraspChecks` for a named object in the default scene,
    the target its final pose set on the table (`HandoffExecutive` builds them so)."""

    def build(name: str) -> GraspChecks:
        scene = load_scene()
        obj = load_object(name)
        X_WO_final = final_pose_on_table(scene, scene.X_WO_final, obj.vertices)
        return GraspChecks(
            HandModels(MotionPlanner.from_scene(scene)), obj, ExecutionParams(), X_WO_final
        )

    return build
