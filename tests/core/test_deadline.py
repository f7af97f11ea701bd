"""Deadlines (handoff_core.deadline) stop a plan through its progress callback; the admission
queue (handoff_ros.admission) serves one request at a time and refuses beyond its bound."""

from __future__ import annotations

import math
import threading
import time

import pytest

from handoff_core.deadline import (
    DEFAULT_BASE,
    DEFAULT_PER_ITERATION,
    Deadline,
    choose_deadline,
    default_deadline,
)
from handoff_core.errors import DeadlineExceededError, PlanningError
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose
from handoff_ros.admission import AdmissionQueue, BusyError


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_default_grows_with_n_and_request_beats_parameter():
    assert default_deadline(0) == DEFAULT_BASE
    assert default_deadline(70_000) == pytest.approx(DEFAULT_BASE + 70_000 * DEFAULT_PER_ITERATION)
    assert choose_deadline(2.5, 7.0, 10**6) == 2.5
    assert choose_deadline(0.0, 7.0, 10**6) == 7.0
    assert choose_deadline(0.0, 0.0, 1000) == default_deadline(1000)
    for bad in (math.nan, math.inf, -1.0, 1e300):
        with pytest.raises(PlanningError, match="deadline"):
            choose_deadline(bad, 0.0, 1000)


def test_progress_raises_once_passed_with_what_was_found():
    clock = FakeClock()
    deadline = Deadline(2.0, clock=clock)
    seen = []
    progress = deadline.progress(lambda *a: seen.append(a))
    progress("annealing", 0.1, 0.5)
    clock.t += 2.5
    with pytest.raises(DeadlineExceededError) as info:
        progress("annealing", 0.4, 0.25)
    exc = info.value
    assert (exc.stage, exc.fraction, exc.best) == ("annealing", 0.4, 0.25)
    assert "annealing at 40%" in str(exc) and "best cost 0.25" in str(exc)
    assert len(seen) == 2


def test_hander_plan_stops_at_its_deadline():
    """A plan of 10^7 iterations (minutes) stops within the deadline plus one progress period."""
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene, "hander")
    obj = load_object("cube")
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
    deadline = Deadline(1.0)
    with pytest.raises(DeadlineExceededError) as info:
        planner.plan(obj, X_BO, HanderParams(n_iterations=10_000_000), deadline.progress())
    assert info.value.stage == "annealing" and 0.0 < info.value.fraction < 0.5
    assert math.isfinite(info.value.best)
    assert deadline.elapsed() < 1.0 + 2.0  # the annealing reports at least every 0.2 s


def test_admission_queue_is_fifo_bounded_and_refuses_with_a_position():
    queue = AdmissionQueue(max_waiting=2)
    order, positions, refused = [], {}, []
    release = threading.Event()

    def request(i: int) -> None:
        try:
            with queue.turn(Deadline(30.0)) as ahead:
                positions[i] = ahead
                order.append(i)
                if i == 0:
                    release.wait(10.0)
        except BusyError as exc:
            refused.append((i, exc.position))

    threads = []
    for i in range(5):
        t = threading.Thread(target=request, args=(i,))
        t.start()
        threads.append(t)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and sum(queue.load()) + len(refused) < min(i + 1, 5):
            time.sleep(0.01)
    release.set()
    for t in threads:
        t.join(10.0)
    assert order == [0, 1, 2]
    assert positions == {0: 0, 1: 1, 2: 2}
    assert refused == [(3, 4), (4, 4)]
    assert queue.load() == (False, 0)


def test_admission_queue_gives_up_at_the_deadline():
    queue = AdmissionQueue(max_waiting=4)
    started = threading.Event()
    release = threading.Event()

    def hold() -> None:
        with queue.turn(Deadline(30.0)):
            started.set()
            release.wait(10.0)

    t = threading.Thread(target=hold)
    t.start()
    started.wait(5.0)
    with (
        pytest.raises(DeadlineExceededError, match="1 requests still ahead"),
        queue.turn(Deadline(0.2)),
    ):
        pass
    release.set()
    t.join(5.0)
    assert queue.load() == (False, 0)
