"""A handoff that an error outside physics stops (a port whose server died, a cancel)
reports the phase it stopped in and the phases recorded until then, not "setup"."""

from __future__ import annotations

import pytest
from stopping_world import StopsAtPhase

from handoff_core.errors import HandoffError
from handoff_core.execution import ExecutionParams, HandoffExecutive
from handoff_core.execution.ports import SimWorldPort
from handoff_core.results import HandoffPlan

DRIVER_DIED = "the simulator driver (test): its server left the graph"


@pytest.fixture(scope="module")
def executive():
    return HandoffExecutive("cube", ExecutionParams(seed=1, n_hander=1000, n_receiver=1000))


def test_before_the_first_phase_it_is_setup(executive):
    assert executive.stopped("why") == ("setup", [])


def test_stopped_in_a_phase_names_it_with_its_record(executive):
    e = executive
    world = SimWorldPort(e.scene, ("hander", "receiver"), e.params.sim, e.obj)
    try:
        plan = HandoffPlan(e.obj.name, [], True, {}, {})
        with pytest.raises(HandoffError, match="left the graph"):
            e.run(plan, StopsAtPhase(world, "hander_grasp", DRIVER_DIED))
        phase, records = e.stopped("the simulator driver died")
    finally:
        world.close()
    assert phase == "hander_grasp"
    assert [r.phase.value for r in records] == ["hander_grasp"]
    assert not records[0].success and records[0].message == "the simulator driver died"
    assert records[0].wall_time >= 0.0


def test_an_empty_plan_fails_with_the_planners_reason_and_nothing_moves():
    """No hander grasp planned (e.g. an object wider than the hand opens): the handoff
    fails in its first phase with the plan's shortfall as the reason, the object where
    it settled."""
    import numpy as np

    from handoff_core.execution import HandoffFailure

    e = HandoffExecutive("cube", ExecutionParams(seed=1, n_hander=1000, n_receiver=1000))
    why = "found 0 of 6: 120 NO_FORCE_CLOSURE among the 120 candidates closed"
    plan = HandoffPlan(e.obj.name, [], True, {}, {}, shortfall=why)
    result = e.run(plan)
    assert result.failure is HandoffFailure.NO_HANDER_MOTION
    assert result.failed_phase.value == "hander_grasp"
    assert why in result.message and "no hander grasp of the cube" in result.message
    moved = np.linalg.norm(result.X_WO_final[:3, 3] - e.X_WO_rest[:3, 3])
    assert moved < 1e-3
