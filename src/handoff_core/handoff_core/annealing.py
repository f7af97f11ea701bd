"""Very Fast Simulated Re-Annealing (Ingber) on [-1, 1]^D, thesis §3.6 and §3.2.2.

The search runs `n_chains` Markov chains in lock-step: every step proposes one
neighbour per chain (eq 3.12) and evaluates all of them with a single batched
call to the cost function, then applies the acceptance test (eq 3.13) per
chain. Temperatures follow eq 3.11 in each chain's own step count. An optional
feasibility check (the thesis' IK check) feeds an avoid list (§3.2.2).
Ingber's re-annealing proper (rescaling the temperatures by the cost's
sensitivity to each variable) is not described in the thesis and not done.

Distances between states (avoid radius, distinctness of the kept states) are
Euclidean in normalized coordinates; a periodic variable (period 2, e.g. an
angle mapped from [-1, 1]) is measured by its chord on a circle of
circumference 2, which equals the wrapped difference for small differences.

The per-step work (eqs 3.11-3.13, the archive's merge, the avoid list's queries) runs
in the compiled kernels of `annealing_kernels`, fed with the uniforms this module draws
from the run's generator in a fixed order and shape per step, so a seed gives the same
run as the numpy formulation it replaced (that module's docstring).

Every run keeps its best cost against the evaluations (`AnnealResult.history_best`,
thesis Fig 5.1); `recording()` hands the finished runs to a caller that cannot reach
them otherwise (a planner returns its grasps, not its annealing runs).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np

from handoff_core import annealing_block as ab
from handoff_core import annealing_kernels as ak
from handoff_core.errors import PlanningError
from handoff_core.progress import ProgressFn
from handoff_core.step_threads import process_choice

PROGRESS_PERIOD = 0.2
"""Longest wall time [s] between two progress calls of `anneal` (a deadline's granularity)."""

_RECORDED: ContextVar[list[tuple[str, AnnealResult]] | None] = ContextVar(
    "anneal_recorded", default=None
)
"""The list `recording()` collects finished runs into (None: nobody records)."""

CostFn = Callable[[np.ndarray], np.ndarray]
FeasibleFn = Callable[[np.ndarray], np.ndarray]
CheckFn = Callable[[np.ndarray], bool]


def temperature(k: np.ndarray | float, t0: float, D: int, c: float = 1.0) -> np.ndarray | float:
    """Eq 3.11: T = T0 exp(-c k^(1/D)) at annealing step k of a D-dimensional search.

    The thesis writes c = 1; Ingber's VFSR keeps c as a tuning constant. Units
    of T are those of T0 (normalized coordinates for neighbour generation,
    cost units for acceptance).
    """
    return t0 * np.exp(-c * np.power(k, 1.0 / D))


def _periodic_mask(D: int, periodic: np.ndarray | None) -> np.ndarray:
    """`(D,)` bool, all False for None (the kernels take a mask)."""
    if periodic is None:
        return np.zeros(D, dtype=bool)
    return np.ascontiguousarray(periodic, dtype=bool)


def neighbors(
    states: np.ndarray,
    T: np.ndarray | float,
    rng: np.random.Generator,
    periodic: np.ndarray | None = None,
) -> np.ndarray:
    """Eq 3.12: one random neighbour per state, `(B, D)` -> `(B, D)` in [-1, 1].

    Each variable moves by S_n = S_c + T (-1)^round(R(0,1)) (1 + 1/T)^R(-1,1)
    with T the generation temperature (scalar or per chain `(B,)`), so the
    step length is log-uniform on [T^2/(1+T), 1+T] with median T and a random
    sign. Ingber's VFSR generator y = sgn(u-1/2) T [(1+1/T)^|2u-1| - 1] is
    log-uniform in |y| + T on [T, 1+T]: it gives steps below T with probability
    only ln 2 / ln(1 + 1/T) (15 % at T = 0.01) against 50 % here. With D
    variables moving at once the largest step dominates a move, so Ingber's
    form almost never makes a small move in D = 8 until T is tiny; the thesis'
    form keeps a useful share of local moves at a given T, which is why it is
    used. Coordinates leaving [-1, 1] are reflected back at the bound (keeping
    the proposal symmetric, unlike clipping, which piles states on the faces);
    `periodic` `(D,)` bool marks variables that wrap around instead.
    """
    states = np.array(states, dtype=float, order="C")
    T = np.array(np.broadcast_to(np.asarray(T, dtype=float), states.shape[:1]), order="C")
    u = rng.random((2, *states.shape))
    # T (1 + 1/T)^R as T exp(R ln(1 + 1/T)): one log per chain, exp is cheaper than power.
    out = np.empty_like(states)
    ak.neighbors(states, T, u, _periodic_mask(states.shape[1], periodic), out)
    return out


def accept_moves(
    c_current: np.ndarray,
    c_new: np.ndarray,
    T: np.ndarray | float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Eq 3.13: jump where exp((c_c - c_n) / T) > R(0, 1); `(B,)` bool.

    An infinite cost marks an infeasible state: a finite proposal from an
    infeasible state is always accepted, an infinite proposal from a feasible
    state never, and between two infeasible states the chain moves (a random
    walk, so it can leave an infeasible plateau).
    """
    c_new = np.array(c_new, dtype=float, order="C", ndmin=1)
    c_current = np.array(np.broadcast_to(np.asarray(c_current, dtype=float), c_new.shape))
    T = np.array(np.broadcast_to(np.asarray(T, dtype=float), c_new.shape))
    # log(R) < delta is exp(delta) > R without overflow; R in (0, 1].
    out = np.empty(c_new.shape, dtype=bool)
    ak.accept(c_current, c_new, T, rng.random(c_new.shape), out)
    return out


@dataclass(frozen=True)
class Schedule:
    """Temperatures of eq 3.11 for neighbour generation and for acceptance.

    Generation works in normalized coordinates and acceptance in cost units,
    so each has its own T0 and c. `t0_accept=None` sets the acceptance T0 to
    the standard deviation of the finite costs of the initial states (the
    typical cost difference between random states; 1 if undefined).

    The thesis writes eq 3.11 with c = 1, but with D = 8 and a few thousand
    steps per chain exp(-k^(1/8)) only falls to ~0.05: the chains never cool
    enough to settle. Unless `c_generate` / `c_accept` are given, c follows
    Ingber's rule c = m exp(-n/D), with T = T0 exp(-m) the temperature wanted
    at the last step k = exp(n), i.e. c = -ln(final) / K^(1/D) for a run of K
    steps per chain.

    Defaults and why: T0 = 1 for generation spans the whole box at the start
    (steps up to 1 + T = 2, the box width). `final_generate` = 1e-3 ends with
    median steps of 1e-3 of the half range (about 0.05 mm of standoff or
    3 mrad of roll for a grasp), finer than the heuristics can tell apart.
    `final_accept` = 1e-4 of the initial cost spread leaves the chains almost
    greedy at the end. On shifted sphere and Rastrigin functions in D = 8,
    ratios 1e-2 got stuck in side minima and gave 3-5x larger errors, while
    smaller ones than these gained little.
    """

    t0_generate: float = 1.0
    final_generate: float = 1e-3
    t0_accept: float | None = None
    final_accept: float = 1e-4
    c_generate: float | None = None
    c_accept: float | None = None

    def __post_init__(self) -> None:
        for name in ("t0_generate", "t0_accept", "c_generate", "c_accept"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise PlanningError(f"schedule {name} must be > 0, got {value}")
        for name in ("final_generate", "final_accept"):
            if not 0 < getattr(self, name) < 1:
                raise PlanningError(f"schedule {name} must be in (0, 1), got {getattr(self, name)}")

    def constants(self, D: int, n_steps: int) -> tuple[float, float]:
        """c of eq 3.11 for (generation, acceptance) in a run of `n_steps` per chain."""
        scale = max(n_steps, 1) ** (1.0 / D)
        c_gen = self.c_generate or -np.log(self.final_generate) / scale
        c_acc = self.c_accept or -np.log(self.final_accept) / scale
        return float(c_gen), float(c_acc)


@dataclass(frozen=True)
class AnnealResult:
    """Outcome of `anneal`.

    - `states` `(M, D)`, `costs` `(M,)`: the best M <= keep distinct states
      visited (pairwise farther than `distinct_radius`), best first; states
      near the avoid list or failing the final check are excluded; M = 0 if no
      finite cost was ever seen.
    - `history_evaluations` `(H,)`, `history_best` `(H,)`: best cost after each
      batch against the number of cost evaluations so far (thesis Fig 5.1).
    - `n_evaluations`: cost evaluations performed (= n_iterations).
    - `avoid_list` `(A, D)`: states found infeasible by the check.
    - `n_checks`: calls to the check function; `n_jumps`: random jumps made.
    """

    states: np.ndarray
    costs: np.ndarray
    history_evaluations: np.ndarray
    history_best: np.ndarray
    n_evaluations: int
    avoid_list: np.ndarray
    n_checks: int
    n_jumps: int


@contextmanager
def recording() -> Iterator[list[tuple[str, AnnealResult]]]:
    """Collect (stage, result) of every `anneal` run that finishes in this context.

    For the best-cost trace of a planner's annealing (thesis Fig 5.1:
    `history_evaluations`, `history_best`) without changing what the planner returns.
    The list is yielded and filled in run order; outside such a context `anneal` only
    reads an unset context variable. Nested contexts record into the innermost;
    runs in other processes (receiver workers) are not seen.
    """
    runs: list[tuple[str, AnnealResult]] = []
    token = _RECORDED.set(runs)
    try:
        yield runs
    finally:
        _RECORDED.reset(token)


class _PointSet:
    """Growable set of states with fast "any within radius" queries (kept embedded)."""

    def __init__(self, D: int, periodic: np.ndarray | None, capacity: int = 64):
        self.periodic = _periodic_mask(D, periodic)
        self.n_emb = _embed_dim(D, periodic)
        self.states = np.empty((capacity, D))
        self.emb = np.empty((capacity, self.n_emb))
        self.n = 0

    def add(self, state: np.ndarray) -> None:
        if self.n == self.states.shape[0]:
            grow = self.states.shape[0]
            self.states = np.concatenate([self.states, np.empty_like(self.states[:grow])])
            self.emb = np.concatenate([self.emb, np.empty_like(self.emb[:grow])])
        self.states[self.n] = state
        ak.embed_row(self.states[self.n], self.periodic, self.emb[self.n])
        self.n += 1

    def near(self, states: np.ndarray, radius: float) -> np.ndarray:
        """`(B,)` bool: state within `radius` of a member (`states` (B, D) C-contiguous)."""
        out = np.zeros(states.shape[0], dtype=bool)
        if self.n:
            ak.near(states, self.periodic, self.emb, self.n, float(radius * radius), out)
        return out


def near_states(
    states: np.ndarray, others: np.ndarray, radius: float, periodic: np.ndarray | None = None
) -> np.ndarray:
    """`(B,)` bool: state b lies within `radius` of one of `others (M, D)`.

    Distances as everywhere here: Euclidean in normalized coordinates, periodic
    variables by their chord (see the module docstring).
    """
    states = np.array(states, dtype=float, order="C", ndmin=2)
    found = _PointSet(states.shape[1], periodic, capacity=max(len(others), 1))
    for other in np.atleast_2d(np.asarray(others, dtype=float)).reshape(-1, states.shape[1]):
        found.add(other)
    return found.near(states, radius)


def _embed_dim(D: int, periodic: np.ndarray | None) -> int:
    return D + (0 if periodic is None else int(periodic.sum()))


class _Archive:
    """The best `capacity` visited states, pairwise farther apart than `radius`,
    none within `avoid_radius` of the avoid list.

    Candidates that beat the current worst kept cost are buffered and merged
    by greedy non-maximum suppression (take the cheapest state, drop all
    states within `radius` of it, repeat), so the per-step cost is one masked
    copy rather than a distance query per improving chain. Merging again
    after the avoid list grows drops states found infeasible late and reopens
    the archive to worse but feasible ones.
    """

    def __init__(
        self,
        D: int,
        capacity: int,
        radius: float,
        buffer: int,
        avoid: _PointSet,
        avoid_radius: float,
    ):
        self.capacity = capacity
        self.r2 = float(radius * radius)
        self.avoid = avoid
        self.avoid_radius = float(avoid_radius)
        self.states = np.empty((0, D))
        self.costs = np.empty(0)
        self._buf_states = np.empty((buffer, D))
        self._buf_costs = np.empty(buffer)
        self._n_buf = 0
        self._threshold = np.inf

    def offer(self, states: np.ndarray, costs: np.ndarray) -> None:
        """Buffer the rows of `states (B, D)` whose `costs (B,)` beat the kept worst."""
        n = ak.offer(self._buf_states, self._buf_costs, self._n_buf, states, costs, self._threshold)
        if n < 0:
            self._merge()
            n = ak.offer(self._buf_states, self._buf_costs, 0, states, costs, self._threshold)
        self._n_buf = n

    def _merge(self) -> None:
        n = self._n_buf
        pool = np.concatenate([self.states, self._buf_states[:n]])
        pool_costs = np.concatenate([self.costs, self._buf_costs[:n]])
        self._n_buf = 0
        avoid = self.avoid
        chosen = ak.merge(
            pool, pool_costs, avoid.periodic, avoid.n_emb, avoid.emb, avoid.n,
            self.avoid_radius * self.avoid_radius, self.capacity, self.r2,
        )  # fmt: skip
        self.states, self.costs = pool[chosen], pool_costs[chosen]
        full = chosen.size == self.capacity
        self._threshold = float(self.costs[-1]) if full else np.inf

    def refresh(self) -> None:
        """Re-apply the avoid list to the kept states."""
        self._merge()

    def sorted(self) -> tuple[np.ndarray, np.ndarray]:
        """Kept states and costs, best first."""
        self._merge()
        return self.states.copy(), self.costs.copy()


def _fused_args(cost_fn: CostFn, feasible_fn: FeasibleFn | None) -> tuple | None:
    """The arguments of `annealing_block.batch_steps` for this cost and feasibility test,
    or None when they are not the compiled hander or receiver cost model's own
    (step-by-step loop)."""
    fused_args = getattr(cost_fn, "fused_args", None)
    if fused_args is None or feasible_fn != getattr(cost_fn, "feasible", None):
        return None
    return fused_args()


def _evaluate(cost_fn: CostFn, states: np.ndarray) -> np.ndarray:
    costs = np.asarray(cost_fn(states), dtype=float)
    if costs.shape != (states.shape[0],):
        raise PlanningError(
            f"cost function must return shape ({states.shape[0]},), got {costs.shape}"
        )
    return np.where(np.isnan(costs), np.inf, costs)


def _feasible(feasible_fn: FeasibleFn, states: np.ndarray) -> np.ndarray:
    ok = np.asarray(feasible_fn(states), dtype=bool)
    if ok.shape != (states.shape[0],):
        raise PlanningError(
            f"feasibility function must return shape ({states.shape[0]},), got {ok.shape}"
        )
    return ok


def anneal(
    cost_fn: CostFn,
    D: int,
    *,
    n_iterations: int,
    seed: int | np.random.Generator,
    n_chains: int = 32,
    schedule: Schedule | None = None,
    check_fn: CheckFn | None = None,
    check_interval: int = 500,
    avoid_radius: float = 0.1,
    keep: int = 10,
    distinct_radius: float = 0.1,
    max_jump_tries: int = 20,
    verify_final: bool = True,
    periodic: np.ndarray | None = None,
    initial: np.ndarray | None = None,
    progress: ProgressFn | None = None,
    stage: str = "annealing",
    feasible_fn: FeasibleFn | None = None,
) -> AnnealResult:
    """Minimize `cost_fn` over [-1, 1]^D by VFSR (eqs 3.11-3.13) with an avoid list.

    - `cost_fn(states (B, D)) -> (B,)`; +inf (or nan) marks an infeasible state.
    - `n_iterations`: total cost evaluations (the thesis' n_h), including the
      `n_chains` initial states; each step evaluates all chains as one batch,
      the last step only as many as the budget leaves.
    - `seed`: int or numpy Generator; the same int gives the same result.
    - `schedule`: eq 3.11 temperatures (see `Schedule`), in each chain's step count.
    - `check_fn(state (D,)) -> bool` (§3.2.2, the IK-feasibility check): every
      `check_interval` evaluations one chain's current state is checked, round
      robin over the chains. An infeasible state goes to the avoid list and its
      chain jumps to a random state, re-checked until feasible (at most
      `max_jump_tries`, then it jumps unchecked). A chain whose state comes
      within `avoid_radius` of an avoid-list state jumps the same way. A jumped
      chain's new state is evaluated in the next batch and always taken. Each
      chain is thus checked every `check_interval` of its own steps, the
      thesis' "every 500 iterations" of its single chain.
    - `n_chains`: chains run in lock-step. More chains make bigger, cheaper
      batches but fewer steps per chain for the same budget; 32 was the best
      compromise on the D = 8 test functions (16 is slightly more accurate,
      64 needs ~2x the evaluations for the same accuracy).
    - `keep`: number of distinct best states returned (pairwise farther than
      `distinct_radius`). With `verify_final` and a `check_fn`, the best
      candidates are checked in cost order and only feasible ones returned.
    - `periodic` `(D,)` bool: variables that wrap around instead of reflecting.
    - `initial` `(M, D)`, M <= n_chains: starting states of the first chains
      (the others start uniformly at random).
    - `progress(stage, fraction, best_cost)`: called after each tenth of the budget, and
      at least every `PROGRESS_PERIOD` s (so a callback can stop a run at its deadline).
    - `feasible_fn(states (m, D)) -> bool (m,)`: an expensive feasibility test
      (e.g. collisions) applied lazily, only to proposals that pass the
      acceptance test (and to initial and jumped states): a proposal that
      would be rejected anyway need not be tested, since a rejected state
      changes nothing and is never kept (acceptance always takes an improving
      move, so the states left untested are worse than their chain's). An
      infeasible proposal costs +inf and is not taken.
    """
    schedule = schedule or Schedule()
    if D < 1:
        raise PlanningError(f"dimension D must be >= 1, got {D}")
    if n_chains < 1 or keep < 1 or check_interval < 1 or max_jump_tries < 1:
        raise PlanningError("n_chains, keep, check_interval and max_jump_tries must be >= 1")
    if n_iterations < n_chains:
        raise PlanningError(f"n_iterations ({n_iterations}) must be at least n_chains ({n_chains})")
    if periodic is not None:
        periodic = np.asarray(periodic, dtype=bool)
        if periodic.shape != (D,):
            raise PlanningError(f"periodic must have shape ({D},), got {periodic.shape}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    B = n_chains

    states = rng.uniform(-1.0, 1.0, (B, D))
    if initial is not None:
        initial = np.atleast_2d(np.asarray(initial, dtype=float))
        if initial.shape[1] != D or initial.shape[0] > B:
            raise PlanningError(f"initial must be (M <= {B}, {D}), got {initial.shape}")
        if np.any(np.abs(initial) > 1.0):
            raise PlanningError("initial states must lie in [-1, 1]")
        states[: initial.shape[0]] = initial
    costs = _evaluate(cost_fn, states)
    if feasible_fn is not None:
        costs = np.where(_feasible(feasible_fn, states), costs, np.inf)
    n_eval = B

    finite = costs[np.isfinite(costs)]
    t0_accept = schedule.t0_accept
    if t0_accept is None:
        spread = float(np.std(finite)) if finite.size > 1 else 0.0
        t0_accept = spread if spread > 0 else 1.0

    n_steps = -(-(n_iterations - B) // B)
    c_gen, c_acc = schedule.constants(D, n_steps)
    avoid = _PointSet(D, periodic)
    archive = _Archive(
        D,
        max(4 * keep, keep + 16),
        distinct_radius,
        buffer=max(1024, 4 * B),
        avoid=avoid,
        avoid_radius=avoid_radius,
    )
    archive.offer(states, costs)
    steps = np.zeros(B, dtype=np.int64)
    pending = np.zeros(B, dtype=bool)
    jump_states = np.zeros((B, D))
    n_checks = 0
    n_jumps = 0
    next_check = check_interval
    rr = 0

    hist_eval = np.empty(n_steps + 1, dtype=np.int64)
    hist_best = np.empty(n_steps + 1)
    best = float(costs.min())
    hist_eval[0], hist_best[0] = n_eval, best
    next_tenth = 1
    next_report = time.monotonic() + PROGRESS_PERIOD

    def random_clear_state() -> np.ndarray:
        cand = rng.uniform(-1.0, 1.0, (16, D))
        ok = np.flatnonzero(~avoid.near(cand, avoid_radius))
        return cand[ok[0]] if ok.size else cand[0]

    def jump(b: int) -> None:
        nonlocal n_checks, n_jumps
        for _ in range(max_jump_tries):
            x = random_clear_state()
            if check_fn is None:
                break
            n_checks += 1
            if check_fn(x):
                break
            avoid.add(x)
        else:
            x = random_clear_state()
        jump_states[b] = x
        pending[b] = True
        n_jumps += 1

    periodic_mask = _periodic_mask(D, periodic)
    inv_D = 1.0 / D
    avoid_r2 = float(avoid_radius * avoid_radius)
    t0_gen, t0_acc = float(schedule.t0_generate), float(t0_accept)
    T_acc = np.empty(B)
    jumped_all = np.zeros(B, dtype=bool)
    moved_all = np.zeros(B, dtype=bool)
    tested_all = np.zeros(B, dtype=np.int64)
    hit_all = np.zeros(B, dtype=np.int64)
    fused = _fused_args(cost_fn, feasible_fn)
    threads = process_choice(ab.kernel_threads() if fused is not None else 1)
    block_proposals, block_offers = np.empty((B, D)), np.empty(B)
    step = 1
    while step <= n_steps:
        n_avoid = avoid.n
        n_hit = 0
        if fused is not None:  # the steps up to the next one Python has work at
            first, n_threads, t_call = step, threads.threads(), time.perf_counter()
            status, step, n_eval, best, archive._n_buf, n_hit, nb = ab.batch_steps(
                rng, step, n_steps, n_eval, n_iterations,
                next_check if check_fn is not None else n_iterations,
                next_tenth if progress is not None else 11,
                states, costs, steps, inv_D, t0_gen, c_gen, t0_acc, c_acc, periodic_mask,
                pending, jump_states, T_acc, jumped_all, moved_all, tested_all, hit_all,
                avoid.emb, n_avoid, avoid_r2, archive._buf_states, archive._buf_costs,
                archive._n_buf, archive._threshold, hist_eval, hist_best, best,
                block_proposals, block_offers, *fused, n_threads,
            )  # fmt: skip
            threads.record(n_threads, step - first, time.perf_counter() - t_call)
            if status == ab.MERGE:  # the step's offer, merging the full buffer first
                archive.offer(block_proposals[:nb], block_offers[:nb])
                hist_eval[step], hist_best[step] = n_eval, best
                if n_avoid:
                    n_hit = ak.hits(
                        states[:nb], moved_all[:nb], jumped_all[:nb], periodic_mask,
                        avoid.emb, n_avoid, avoid_r2, hit_all,
                    )  # fmt: skip
        else:
            nb = min(B, n_iterations - n_eval)
            # eqs 3.11 and 3.12 (the uniforms are drawn for every chain, jumped or not)
            u = rng.random((2, nb, D))
            proposals = np.empty((nb, D))
            jumped, moved, tested = jumped_all[:nb], moved_all[:nb], tested_all[:nb]
            ak.propose(
                states, steps, nb, inv_D, t0_gen, c_gen, t0_acc, c_acc, u, periodic_mask,
                pending, jump_states, proposals, T_acc, jumped,
            )  # fmt: skip
            c_raw = np.array(cost_fn(proposals), dtype=float)
            if c_raw.shape != (nb,):
                raise PlanningError(f"cost function must return shape ({nb},), got {c_raw.shape}")
            n_eval += nb
            c_new = np.empty(nb)
            # eq 3.13; a nan cost counts as +inf, a jumped chain always moves
            m = ak.accept_step(
                costs[:nb], c_raw, T_acc[:nb], rng.random(nb), jumped, c_new, moved, tested
            )
            if feasible_fn is not None:
                c_offer = np.empty(nb)
                ok = np.zeros(0, dtype=bool)
                if m:
                    ok = np.array(_feasible(feasible_fn, proposals[tested[:m]]), dtype=bool)
                ak.screen(tested[:m], ok, jumped, c_new, moved, c_offer)
            else:
                c_offer = c_new
            best = min(
                best, ak.apply_moves(states[:nb], costs[:nb], proposals, c_new, moved, c_offer)
            )
            archive.offer(proposals, c_offer)
            hist_eval[step], hist_best[step] = n_eval, best
            if n_avoid:
                n_hit = ak.hits(
                    states[:nb], moved, jumped, periodic_mask, avoid.emb, n_avoid,
                    avoid_r2, hit_all,
                )  # fmt: skip

        for b in hit_all[:n_hit].tolist():
            jump(b)
        if check_fn is not None:
            while n_eval >= next_check:
                next_check += check_interval
                b = rr % B
                rr += 1
                if pending[b]:
                    continue
                n_checks += 1
                if not check_fn(states[b].copy()):
                    avoid.add(states[b].copy())
                    jump(b)
        if avoid.n > n_avoid:
            archive.refresh()
        if progress is not None and (
            10 * n_eval >= next_tenth * n_iterations or time.monotonic() >= next_report
        ):
            while 10 * n_eval >= next_tenth * n_iterations:
                next_tenth += 1
            next_report = time.monotonic() + PROGRESS_PERIOD
            progress(stage, n_eval / n_iterations, best)
        step += 1

    if progress is not None and next_tenth <= 10:
        progress(stage, 1.0, best)

    out_states, out_costs = archive.sorted()
    if verify_final and check_fn is not None:
        ok: list[int] = []
        for i in range(out_states.shape[0]):
            if len(ok) == keep:
                break
            n_checks += 1
            if check_fn(out_states[i].copy()):
                ok.append(i)
            else:
                avoid.add(out_states[i].copy())
        out_states, out_costs = out_states[ok], out_costs[ok]
    result = AnnealResult(
        states=out_states[:keep],
        costs=out_costs[:keep],
        history_evaluations=hist_eval,
        history_best=hist_best,
        n_evaluations=n_eval,
        avoid_list=avoid.states[: avoid.n].copy(),
        n_checks=n_checks,
        n_jumps=n_jumps,
    )
    recorded = _RECORDED.get()
    if recorded is not None:
        recorded.append((stage, result))
    return result
