"""K honoured (issue 14): restarts supply distinct pre-grasps until K pass, or say why not."""

from __future__ import annotations

import numpy as np

from handoff_core.annealing import AnnealResult, near_states
from handoff_core.grasp_search import (
    MAX_RESTARTS,
    ScoredGrasps,
    SearchOutcome,
    search_until_k,
)
from handoff_core.params import HanderParams
from handoff_core.results import GraspResult, RejectionCode


def _result(states: np.ndarray) -> AnnealResult:
    n = len(states)
    return AnnealResult(
        states=states,
        costs=np.arange(n, dtype=float),
        history_evaluations=np.zeros(1, dtype=np.int64),
        history_best=np.zeros(1),
        n_evaluations=100,
        avoid_list=np.zeros((0, states.shape[1])),
        n_checks=1,
        n_jumps=0,
    )


def _grasp(x: float) -> GraspResult:
    return GraspResult(
        gripper="g", X_OG=np.eye(4), amplitudes=np.zeros(1), finger_joint_names=[],
        q_fingers=np.zeros(0), contacts=[], cost=x,
    )  # fmt: skip


def _run(runs: list[np.ndarray], good, k: int) -> tuple[SearchOutcome, list[HanderParams]]:
    """search_until_k over scripted runs; `good(state)` says whether a candidate passes."""
    asked: list[HanderParams] = []

    def search(params: HanderParams) -> AnnealResult:
        asked.append(params)
        return _result(runs[len(asked) - 1])

    def close(result: AnnealResult, k_left: int) -> ScoredGrasps:
        out = ScoredGrasps([], [], 0)
        for s in result.states:
            if len(out.accepted) >= k_left:
                break
            out.n_closed += 1
            g = _grasp(float(s[0]))
            if good(s):
                out.accepted.append(g)
            else:
                g.reject(RejectionCode.NO_FORCE_CLOSURE, "no force closure")
                out.rejected.append(g)
        return out

    params = HanderParams(n_iterations=1000, k=k, seed=4)
    return search_until_k(params, search, close, None), asked


def test_the_first_run_alone_when_it_gives_k():
    states = np.array([[0.0, 0.0], [0.5, 0.5], [-0.5, 0.5]])
    outcome, asked = _run([states], lambda s: True, k=2)
    assert len(outcome.scored.accepted) == 2 and outcome.shortfall == ""
    assert len(asked) == 1 and asked[0].seed == 4 and asked[0].n_iterations == 1000


def test_restarts_add_distinct_grasps_until_k():
    first = np.array([[0.0, 0.0], [0.5, 0.5]])  # only the first passes
    # the restart finds the rejected state again (skipped) and two new ones
    second = np.array([[0.5, 0.5 + 1e-3], [-0.6, 0.2], [0.9, -0.9]])
    outcome, asked = _run([first, second], lambda s: s[1] != 0.5, k=3)
    accepted = sorted(g.cost for g in outcome.scored.accepted)
    assert accepted == [-0.6, 0.0, 0.9]
    assert outcome.scored.n_closed == 4  # the near-duplicate was never closed again
    assert asked[1].seed != asked[0].seed and asked[1].n_iterations == 500
    assert outcome.shortfall == "" and len(outcome.runs) == 2


def test_a_plan_short_of_k_says_why():
    runs = [np.array([[0.0, 0.0], [0.4, 0.4]])] + [np.array([[0.9, 0.9]])] * MAX_RESTARTS
    outcome, asked = _run(runs, lambda s: s[0] == 0.0, k=3)
    assert len(asked) == 1 + MAX_RESTARTS
    assert outcome.shortfall.startswith("found 1 of 3: 2 NO_FORCE_CLOSURE among the 3 candidates")
    assert f"from {1 + MAX_RESTARTS} annealing runs" in outcome.shortfall


def test_near_states_wraps_periodic_coordinates():
    periodic = np.array([True, False])
    others = np.array([[0.99, 0.0]])
    states = np.array([[-0.99, 0.0], [0.0, 0.0]])
    assert near_states(states, others, 0.1, periodic).tolist() == [True, False]
    assert near_states(states, others, 0.1, None).tolist() == [False, False]
