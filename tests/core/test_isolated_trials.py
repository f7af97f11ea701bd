"""Evaluation tasks in fresh forks (`evaluation.isolated`): a trial depends on itself alone."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from handoff_core.evaluation import isolated, trial
from handoff_core.evaluation.spec import EvaluationError, TrialSpec
from handoff_core.motion.joint_planner import JointPlannerParams, plan_joint_path

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")

LOWER, UPPER = -np.pi * np.ones(3), np.pi * np.ones(3)


def _detour() -> np.ndarray:
    """An OMPL path around a ball obstacle in a 3-joint space (RRTConnect, random)."""
    centre = np.zeros(3)

    def is_valid(q: np.ndarray) -> bool:
        return float(np.linalg.norm(q - centre)) > 1.5

    start, goal = np.array([-2.5, 0.0, 0.0]), np.array([[2.5, 0.1, 0.0]])
    path = plan_joint_path(is_valid, start, goal, LOWER, UPPER, JointPlannerParams())
    assert path.success, path.reason
    return path.path


def _fail() -> None:
    raise ValueError("bad trial")


def _die() -> None:
    os._exit(3)


def test_a_forked_task_returns_its_value_and_raises_its_error():
    assert isolated.in_fork(sum, [1, 2, 3]) == 6
    with pytest.raises(ValueError, match="bad trial"):
        isolated.in_fork(_fail)
    with pytest.raises(EvaluationError, match="without an answer"):
        isolated.in_fork(_die)


def _two_detours() -> tuple[np.ndarray, np.ndarray]:
    return _detour(), _detour()


def test_motions_in_a_fork_do_not_depend_on_the_tasks_before():
    first = isolated.in_fork(_detour)
    isolated.in_fork(_two_detours)  # another task draws from OMPL's generator in between
    again = isolated.in_fork(_detour)
    np.testing.assert_array_equal(first, again)
    # in one process the generator moves on: the same query, another path
    a, b = isolated.in_fork(_two_detours)
    assert not np.array_equal(a, b)


def _outcome(record: dict) -> str:
    """What a trial did, without its wall times."""
    phases = [
        {k: v for k, v in p["numbers"].items() if "time" not in k and "duration" not in k}
        for p in record["phases"]
    ]
    fields = ("failure", "message", "final_position_error", "final_rotation_error")
    return json.dumps([[record[f] for f in fields], phases], sort_keys=True, default=str)


def test_a_trial_gives_the_same_outcome_whatever_ran_before_it():
    budget = {"n_hander": 2000, "k_hander": 3, "n_receiver": 2000, "k_receiver": 3}
    spec = TrialSpec("cube", "thesis", 1, 1, replan="on", placement="optimize", **budget)
    planned = isolated.plan_group(spec)
    first = isolated.run_trial(spec, planned)
    trial.plan_group(spec)  # the worker's own state moves on (IK, annealing; no motion)
    isolated.run_trial(TrialSpec("cube", "thesis", 1, 2, replan="on", **budget), planned)
    again = isolated.run_trial(spec, planned)
    assert first["phases"] and _outcome(first) == _outcome(again)
    assert first["pid"] != again["pid"] != os.getpid()
