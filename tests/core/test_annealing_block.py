"""handoff_core.annealing_block: the hander's and the receiver's annealing steps in one
compiled loop give bit for bit the run of the step-by-step loop (states, costs, history,
avoid list, checks and jumps), through every way a block ends: an IK check, a chain in
the avoid list (its jump), a full archive buffer and a tenth of the budget."""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core import annealing, step_threads
from handoff_core import annealing_block as ab
from handoff_core.annealing import anneal
from handoff_core.cost_models import HanderCostModel, ReceiverCostModel
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.gripper import load_gripper
from handoff_core.heuristics import HeuristicWeights
from handoff_core.objects import load_object
from handoff_core.obstacles import HanderObstacle
from handoff_core.paths import config_path
from handoff_core.place_clearance import place_planes
from handoff_core.step_threads import ThreadChoice
from handoff_core.transforms import make_pose


def cost_models() -> dict[str, HanderCostModel]:
    """The hander's and the receiver's cost models on the standing small cylinder."""
    obj, gripper = load_object("small_cylinder"), load_gripper(config_path("grippers/kg3.yaml"))
    space = GraspStateSpace.for_grasp(obj, gripper)
    table_O = (np.array([0.0, 0.0, 1.0]), -0.0325)  # the cylinder standing on the table
    # a hander closed on the cylinder from above, and the place planes of its final pose
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.07]))
    hander = HanderObstacle(gripper, X_OGh, gripper.joint_positions(np.array([0.0, 0.8])))
    receiver = ReceiverCostModel(
        obj, gripper, space, hander, weights=HeuristicWeights(), vertex_k=8,
        target_angle=np.pi, clearance=0.005, place_planes=place_planes(obj, np.eye(3)),
    )  # fmt: skip
    return {
        "hander": HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, table_O),
        "receiver": receiver,
    }


@pytest.fixture(scope="module")
def costs() -> dict[str, HanderCostModel]:
    return cost_models()


@pytest.fixture(scope="module")
def cost(costs) -> HanderCostModel:
    return costs["hander"]


def run(
    cost: HanderCostModel, fused: bool, seed: int, progress: list, n_chains: int, checked: bool
) -> annealing.AnnealResult:
    """24,000 evaluations; with the check, a wide avoid radius (chains run into the avoid
    list)."""

    def reachable(s: np.ndarray) -> bool:  # an IK check that refuses a slice of the box
        return bool(s[0] < 0.6)

    return anneal(
        cost,
        cost.space.dimension,
        n_iterations=24_000,
        seed=seed,
        check_fn=reachable if checked else None,
        check_interval=300,
        avoid_radius=0.5,
        n_chains=n_chains,
        keep=8,
        periodic=cost.space.periodic,
        feasible_fn=cost.feasible if fused else (lambda s: cost.feasible(s)),
        progress=lambda stage, fraction, best: progress.append((fraction, best)),
    )


@pytest.mark.parametrize(
    "model, seed, n_chains, checked, ways_out",
    [("hander", 1, 32, True, {ab.DUE, ab.HITS}), ("hander", 4, 256, True, {ab.DUE, ab.HITS}),
     ("hander", 2, 32, False, {ab.DUE, ab.MERGE}),
     ("receiver", 3, 32, True, {ab.DUE, ab.HITS}), ("receiver", 2, 32, False, {ab.DUE, ab.MERGE})],
)  # fmt: skip
def test_the_compiled_loop_is_the_step_by_step_loop(
    costs, model, seed, n_chains, checked, ways_out, monkeypatch
):
    cost = costs[model]
    if not checked:  # no avoid list, no merges on its growth: a small buffer fills up

        class SmallBuffer(annealing._Archive):
            def __init__(self, D, capacity, radius, buffer, avoid, avoid_radius):
                super().__init__(D, capacity, radius, 2 * n_chains, avoid, avoid_radius)

        monkeypatch.setattr(annealing, "_Archive", SmallBuffer)

    statuses: list[int] = []
    steps = ab.batch_steps

    def counted(*args):
        out = steps(*args)
        statuses.append(out[0])
        return out

    monkeypatch.setattr(ab, "batch_steps", counted)
    fused_progress: list = []
    fused = run(cost, True, seed, fused_progress, n_chains, checked)
    assert set(statuses) == ways_out  # found by trying seeds
    calls = len(statuses)
    plain_progress: list = []
    plain = run(cost, False, seed, plain_progress, n_chains, checked)
    assert len(statuses) == calls  # the wrapped feasibility test took the plain loop
    assert fused.n_evaluations == plain.n_evaluations == 24_000
    np.testing.assert_array_equal(fused.states, plain.states)
    np.testing.assert_array_equal(fused.costs, plain.costs)
    np.testing.assert_array_equal(fused.history_evaluations, plain.history_evaluations)
    np.testing.assert_array_equal(fused.history_best, plain.history_best)
    np.testing.assert_array_equal(fused.avoid_list, plain.avoid_list)
    assert (fused.n_checks, fused.n_jumps) == (plain.n_checks, plain.n_jumps)
    assert (fused.avoid_list.shape[0] > 0) == checked and (fused.n_jumps > 0) == checked
    # progress at every tenth (and by the clock), the same best cost at the same point
    assert len(fused_progress) >= 10 and fused_progress[-1] == plain_progress[-1]
    assert fused_progress[-1] == (1.0, fused.history_best[-1])
    plain_at = dict(plain_progress)
    assert all(plain_at[f] == best for f, best in fused_progress if f in plain_at)


def test_other_cost_models_take_the_step_by_step_loop(cost, costs):
    assert cost.fused_args() is not None and cost.fused_args()[3] is None
    assert costs["receiver"].fused_args()[3] is not None  # eq 3.6's pair terms
    assert annealing._fused_args(cost, lambda s: cost.feasible(s)) is None
    numpy = HanderCostModel(
        cost.obj, cost.gripper, cost.space, cost.weights, 8, cost.table_O, backend="numpy"
    )
    assert numpy.fused_args() is None


class FixedThreads(ThreadChoice):
    """Every call given the most threads allowed, or with `alternate` 1 and the most in
    turn (the timed choice of `step_threads` left out)."""

    alternate = False

    def threads(self) -> int:
        self.calls += 1
        if self.alternate and self.calls % 2:
            return 1
        return self.n_threads

    def record(self, used: int, steps: int, seconds: float) -> None:
        pass


class AlternatingThreads(FixedThreads):
    alternate = True


def anneal_with_threads(
    cost: HanderCostModel, n_threads: int, monkeypatch, choice: type = FixedThreads
) -> tuple:
    """A checked run (`run`, seed 5) whose `batch_steps` calls may use `n_threads`, given
    them as `choice` says; returns the result and the thread counts the calls were given."""
    given: list[int] = []
    steps = ab.batch_steps

    def recorded(*args):
        given.append(args[-1])
        return steps(*args)

    with monkeypatch.context() as patch:
        patch.setattr(ab, "batch_steps", recorded)
        patch.setattr(ab, "kernel_threads", lambda: n_threads)
        patch.setattr(annealing, "process_choice", choice)
        return run(cost, True, 5, [], 32, True), given


@pytest.mark.parametrize("model", ["hander", "receiver"])
def test_a_step_split_over_threads_is_the_serial_step(costs, model, monkeypatch):
    serial, given_1 = anneal_with_threads(costs[model], 1, monkeypatch)
    split, given_2 = anneal_with_threads(costs[model], 2, monkeypatch)
    assert set(given_1) == {1} and set(given_2) == {2} and given_2
    np.testing.assert_array_equal(split.states, serial.states)
    np.testing.assert_array_equal(split.costs, serial.costs)
    np.testing.assert_array_equal(split.history_best, serial.history_best)
    np.testing.assert_array_equal(split.avoid_list, serial.avoid_list)
    assert (split.n_checks, split.n_jumps) == (serial.n_checks, serial.n_jumps)


@pytest.mark.parametrize("model", ["hander", "receiver"])
def test_a_run_switching_between_split_and_serial_calls_is_the_serial_run(
    costs, model, monkeypatch
):
    """`step_threads.ThreadChoice` may change a run's thread count from call to call."""
    serial, _ = anneal_with_threads(costs[model], 1, monkeypatch)
    mixed, given = anneal_with_threads(costs[model], 2, monkeypatch, AlternatingThreads)
    assert given.count(1) > 1 and given.count(2) > 1
    np.testing.assert_array_equal(mixed.states, serial.states)
    np.testing.assert_array_equal(mixed.costs, serial.costs)
    np.testing.assert_array_equal(mixed.history_best, serial.history_best)
    np.testing.assert_array_equal(mixed.avoid_list, serial.avoid_list)


def test_a_run_of_the_compiled_loop_times_its_calls_in_both_modes(costs, monkeypatch):
    """Unpatched, a run's calls are given what the process's `ThreadChoice` says: the
    split first, one thread on the second call, each call recorded with its steps."""
    monkeypatch.setattr(step_threads, "_CHOICES", {})
    _, given = anneal_with_threads(costs["hander"], 2, monkeypatch, step_threads.process_choice)
    choice = step_threads.process_choice(2)
    assert given[:2] == [2, 1] and choice.calls == len(given)
    assert set(choice.per_step) == {True, False} and min(choice.per_step.values()) > 0


def _forked_run(model: str) -> tuple:
    """In a forked worker: its thread count and the costs of a checked run."""
    return ab.kernel_threads(), run(cost_models()[model], True, 5, [], 32, True).costs


def test_a_process_forked_after_a_split_step_steps_serially(costs, monkeypatch):
    """GNU OpenMP is not fork-safe: numba terminates a forked process that starts a
    parallel region once its parent ran one (Algorithm 1's receiver workers)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    split, _ = anneal_with_threads(costs["hander"], 2, monkeypatch)  # a parallel region here
    assert ab.kernel_threads() >= 1
    fork = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(1, mp_context=fork) as pool:  # a terminated worker raises here
        threads, child_costs = pool.submit(_forked_run, "hander").result(timeout=300)
    assert threads == 1
    np.testing.assert_array_equal(child_costs, split.costs)
