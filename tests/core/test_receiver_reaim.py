"""The receiver re-aims its approach at an object that crept in the hander's hand
(`ExecutionParams.reaim_tolerance`, `HandoffExecutive._approach_receiver`): a world that
moves the object while the receiver travels, a motion port that records its requests."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.errors import PlanningError
from handoff_core.execution import ExecutionParams, HandoffExecutive
from handoff_core.execution.codes import Phase
from handoff_core.execution.receiver_phase import REAIM_ROUNDS
from handoff_core.execution.records import PhaseRecord
from handoff_core.motion.trajectory import Trajectory
from handoff_core.motion.types import MotionResult
from handoff_core.results import RejectionCode
from handoff_core.sim.tasks import MoveOutcome
from handoff_core.transforms import make_pose

JOINTS = [f"j{i}" for i in range(6)]
X_OG = make_pose(np.eye(3), [0.0, 0.0, 0.05])
Q_PRE = np.zeros(6)


def two_segments(tag: float) -> Trajectory:
    """A transit then an approach, tagged by the value of their first joint."""
    q = np.full((3, 6), tag)
    q[:, 1] = [0.0, 0.1, 0.2]
    return Trajectory(
        JOINTS, np.array([0.0, 1.0, 2.0]), q, segments=[("transit", 0, 1), ("approach", 1, 2)]
    )


class CreepingWorld:
    """The object at `poses[k]` after the k-th move (the last one from then on); every
    executed trajectory is kept as (tag, segment names)."""

    def __init__(self, X_WO: np.ndarray, shifts: list[float]) -> None:
        self.poses = [X_WO.copy()]
        for s in shifts:
            X = X_WO.copy()
            X[0, 3] += s
            self.poses.append(X)
        self.moves: list[tuple[float, list[str]]] = []

    def move(self, arm, trajectory, guard_support=False) -> MoveOutcome:
        names = [s for s, _, _ in trajectory.segments]
        self.moves.append((float(trajectory.positions[0, 0]), names))
        return MoveOutcome(True, False, False, True, "ran", duration=1.0)

    def object_pose(self) -> np.ndarray:
        return self.poses[min(len(self.moves), len(self.poses) - 1)].copy()

    def finger_positions(self, arm) -> np.ndarray:
        return np.zeros(6)

    def arm_positions(self, arm) -> np.ndarray:
        return np.zeros(6)


class RecordingMotion:
    """Answers each request with `two_segments(1 + its index)`, or fails."""

    def __init__(self, succeed: bool = True) -> None:
        self.requests, self.succeed = [], succeed

    def plan(self, request) -> MotionResult:
        self.requests.append(request)
        if not self.succeed:
            return MotionResult(False, RejectionCode.APPROACH_COLLISION, "collision on approach")
        return MotionResult(True, RejectionCode.NONE, "planned", two_segments(len(self.requests)))


@pytest.fixture(scope="module")
def executive():
    return HandoffExecutive("cube", ExecutionParams(seed=1, n_hander=1000, n_receiver=1000))


def approach(executive, shifts, motion=None, tolerance=0.005):
    e = executive
    e.params = ExecutionParams(seed=1, n_hander=1000, n_receiver=1000, reaim_tolerance=tolerance)
    e.world = CreepingWorld(e.X_WO_target, shifts)
    e.planner = motion or RecordingMotion()
    e.record = PhaseRecord(Phase.RECEIVER_GRASP)
    X_BO = e._X_B("receiver", e.world.object_pose())
    e._approach_receiver(X_OG, Q_PRE, two_segments(0.0), X_BO)
    return e.world, e.planner, e.record.numbers


def test_an_object_that_stays_put_gets_the_planned_approach(executive):
    world, motion, numbers = approach(executive, [0.0])
    assert world.moves == [(0.0, ["transit"]), (0.0, ["approach"])]
    assert motion.requests == [] and numbers["reaimed"] == 0.0
    assert numbers["reaim_shift"] == pytest.approx(0.0, abs=1e-12)


def test_a_crept_object_is_approached_where_it_is_now(executive):
    world, motion, numbers = approach(executive, [0.01, 0.01])  # 10 mm in the transit
    (request,) = motion.requests
    assert request.arm == "receiver" and request.goal == "pose"
    assert request.approach_distance == executive.params.approach_distance
    X_BO_now = executive._X_B("receiver", world.poses[1])
    np.testing.assert_allclose(request.target, X_BO_now @ X_OG, atol=1e-12)
    # the new motion's transit, then its approach; the planned approach never ran
    assert world.moves == [(0.0, ["transit"]), (1.0, ["transit"]), (1.0, ["approach"])]
    assert numbers["reaimed"] == 1.0
    assert numbers["reaim_shift"] == pytest.approx(0.0, abs=1e-12)  # measured after it


def test_an_object_that_keeps_creeping_is_re_aimed_a_bounded_number_of_times(executive):
    shifts = [0.01 * (k + 1) for k in range(REAIM_ROUNDS + 3)]
    world, motion, numbers = approach(executive, shifts)
    assert len(motion.requests) == REAIM_ROUNDS
    assert numbers["reaimed"] == REAIM_ROUNDS
    assert world.moves[-1] == (float(REAIM_ROUNDS), ["approach"])
    assert numbers["reaim_shift"] == pytest.approx(0.01)


def test_a_failed_new_motion_leaves_the_planned_approach(executive):
    world, motion, numbers = approach(executive, [0.01], RecordingMotion(succeed=False))
    assert len(motion.requests) == 1
    assert world.moves == [(0.0, ["transit"]), (0.0, ["approach"])]
    assert numbers["reaimed"] == 0.0 and numbers["reaim_shift"] == pytest.approx(0.01)


def test_below_the_tolerance_or_with_it_infinite_nothing_is_re_planned(executive):
    world, motion, _ = approach(executive, [0.004])
    assert motion.requests == [] and world.moves[-1] == (0.0, ["approach"])
    world, motion, numbers = approach(executive, [0.05], tolerance=float("inf"))
    assert world.moves == [(0.0, ["transit", "approach"])]  # one move, not split
    assert motion.requests == [] and "reaimed" not in numbers


@pytest.mark.parametrize("value", [-0.001, float("nan")])
def test_a_bad_reaim_tolerance_is_refused(value):
    with pytest.raises(PlanningError, match="reaim_tolerance"):
        ExecutionParams(reaim_tolerance=value).validate()


def test_it_is_off_by_default_and_then_the_trajectory_runs_whole(executive):
    assert ExecutionParams().reaim_tolerance == float("inf")


def test_a_trajectory_without_segments_runs_whole(executive):
    """As one from the graph's motion planner (PlanArmTrajectory carries no segments)."""
    e = executive
    e.params = ExecutionParams(seed=1, n_hander=1000, n_receiver=1000, reaim_tolerance=0.0)
    e.world, e.planner = CreepingWorld(e.X_WO_target, [0.05]), RecordingMotion()
    e.record = PhaseRecord(Phase.RECEIVER_GRASP)
    bare = two_segments(0.0)
    bare = Trajectory(JOINTS, bare.times, bare.positions)
    e._approach_receiver(X_OG, Q_PRE, bare, e._X_B("receiver", e.world.object_pose()))
    assert e.world.moves == [(0.0, [])] and e.planner.requests == []
