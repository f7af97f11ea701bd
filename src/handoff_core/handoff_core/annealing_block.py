"""The annealing's batch steps in one compiled loop (numba), thesis §3.6 and §3.2.2.

`annealing.anneal` runs a batch step as a dozen calls from Python: the uniforms, the
proposals (eqs 3.11-3.12), the cost (eq 3.1), the acceptance (eq 3.13), the lazy
collision test, the chains' updates, the archive's buffer and the avoid list's query.
Between two IK checks (every `check_interval` evaluations, about 16 steps of 32 chains)
nothing in a step needs Python, so `batch_steps` runs those steps as one call: the
same kernels (`annealing_kernels`, `kernels`) in the same order, the uniforms drawn from
the run's own numpy Generator inside the loop (numba draws from its bit generator the
numbers numpy's `random` would), so a seed gives bit for bit the run of the step-by-step
loop (tests/core/test_annealing_block.py).

A call stops after the step at which Python has work: a chain moved into the avoid
list (`HITS`: it must jump, which may call the IK), an IK check or a tenth of the budget
is due (`DUE`), the budget is spent (`DUE`), or the archive's buffer cannot take the
step's candidates (`MERGE`: the step stops before its `offer`, whose rows and costs are
in `proposals` and `c_offer`). The cost is the hander's (`cost_models.HanderCostModel`
with the compiled backend: `fused_args`, `pair_args` None) or the receiver's
(`ReceiverCostModel`: eq 3.6's pair terms in `pair_args`, the collision test of
`pair_kernels`); other cost models take the step-by-step loop. numba compiles one loop
for each (`_pair_costs`, `_collisions`: chosen by the type of `pair_args`).

The rows of a step are independent: a step's contacts, costs, acceptance and collision
tests are `_step_rows` of all its rows, or with `n_threads` > 1 of `n_threads` slices of
them, one a thread (`_split_step`, numba `parallel=True`; one parallel region a step),
the same arithmetic row by row, so the same run to the bit. `kernel_threads` says how
many the process may use.
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from handoff_core import annealing_kernels as ak
from handoff_core import kernels, pair_kernels

DUE, HITS, MERGE = 0, 1, 2
"""Why `batch_steps` returned (module docstring)."""
MIN_SLICE = 4
"""Rows a thread is given at least (a parallel region costs about 4 us: GNU OpenMP)."""
_IMPORTED_IN = os.getpid()


def kernel_threads() -> int:
    """Threads `batch_steps` may split a step over: numba's thread count, or 1 in a
    process forked from the one that imported this module.

    numba's threading layer here is GNU OpenMP (a parallel region costs 4 us against
    TBB's 10 and the workqueue's 63), which is not fork-safe: numba terminates a forked
    process that starts a parallel region once its parent has run one. Algorithm 1's
    receiver workers are forked (`algorithm1.local_evaluator`), so they step serially; a
    spawned process is fresh and has its threads.
    """
    if os.getpid() != _IMPORTED_IN:
        return 1
    return int(numba.get_num_threads())


def _pair_costs(c_h, p_OC, X_OG, pair_args):
    """C_h as it is (the hander: `pair_args` None), or eq 3.6's C_r."""
    if pair_args is None:
        return c_h
    p_h, g_h, target, k_dg, k_ag = pair_args
    return kernels.receiver_costs(c_h, p_h, p_OC, g_h, X_OG, target, k_dg, k_ag)


def _collisions(X, q, collision_args, pair_args):
    """The hander's collision test (`pair_args` None) or the receiver's."""
    if pair_args is None:
        return kernels.collisions(X, q, *collision_args)
    return pair_kernels.receiver_collisions(X, q, *collision_args)


@overload(_pair_costs)
def _pair_costs_typed(c_h, p_OC, X_OG, pair_args):
    """`_pair_costs` for numba, chosen by the type of `pair_args` (no branch is compiled
    for the other cost model)."""
    if isinstance(pair_args, types.NoneType):
        return lambda c_h, p_OC, X_OG, pair_args: c_h

    def receiver(c_h, p_OC, X_OG, pair_args):
        p_h, g_h, target, k_dg, k_ag = pair_args
        return kernels.receiver_costs(c_h, p_h, p_OC, g_h, X_OG, target, k_dg, k_ag)

    return receiver


@overload(_collisions)
def _collisions_typed(X, q, collision_args, pair_args):
    """`_collisions` for numba, chosen by the type of `pair_args`."""
    if isinstance(pair_args, types.NoneType):
        return lambda X, q, collision_args, pair_args: kernels.collisions(X, q, *collision_args)
    return lambda X, q, collision_args, pair_args: pair_kernels.receiver_collisions(
        X, q, *collision_args
    )


@njit(cache=True)
def _step_rows(
    lo, hi, proposals, c_current, T, r, jumped, c_new, moved, ok, pose_args, cost_args,
    collision_args, pair_args,
):  # fmt: skip
    """Rows lo..hi-1 of a step: their contacts and costs (C_h, or eq 3.6's C_r), eq
    3.13's verdicts (`accept_row`: `c_new`, `moved`, out) and the collision test of
    those that move to a finite cost (`ok`, out; True for the others)."""
    X_OG, q, p_OC, n_OC = kernels.grasp_contacts(proposals[lo:hi], *pose_args)
    c_raw = _pair_costs(kernels.hander_costs(p_OC, n_OC, *cost_args)[0], p_OC, X_OG, pair_args)
    rows = np.empty(hi - lo, dtype=np.int64)
    m = 0
    for b in range(lo, hi):
        c_new[b], moved[b] = ak.accept_row(c_current[b], c_raw[b - lo], T[b], r[b], jumped[b])
        ok[b] = True
        if moved[b] and np.isfinite(c_new[b]):
            rows[m] = b - lo
            m += 1
    X_sub = np.empty((m, 4, 4))
    q_sub = np.empty((m, q.shape[1]))
    for i in range(m):
        X_sub[i] = X_OG[rows[i]]
        q_sub[i] = q[rows[i]]
    bad = _collisions(X_sub, q_sub, collision_args, pair_args)
    for i in range(m):
        ok[lo + rows[i]] = not bad[i]


@njit(cache=True, parallel=True)
def _split_step(
    proposals, c_current, T, r, jumped, c_new, moved, ok, pose_args, cost_args,
    collision_args, pair_args, n_threads,
):  # fmt: skip
    """`_step_rows` of a whole step in `n_threads` slices of rows, one a thread."""
    nb = proposals.shape[0]
    nt = max(1, min(n_threads, nb // MIN_SLICE))
    for t in prange(nt):
        _step_rows(
            t * nb // nt, (t + 1) * nb // nt, proposals, c_current, T, r, jumped, c_new,
            moved, ok, pose_args, cost_args, collision_args, pair_args,
        )  # fmt: skip


@njit(cache=True)
def batch_steps(
    rng, step, n_steps, n_eval, n_iterations, stop_eval, next_tenth,
    states, costs, steps, inv_D, t0_gen, c_gen, t0_acc, c_acc, periodic,
    pending, jump_states, T_acc, jumped_all, moved_all, tested_all, hit_all,
    avoid_emb, n_avoid, avoid_r2, buf_states, buf_costs, n_buf, threshold,
    hist_eval, hist_best, best, proposals_out, c_offer_out,
    pose_args, cost_args, collision_args, pair_args, n_threads,
):  # fmt: skip
    """Batch steps `step`, `step` + 1, ... (at most up to `n_steps`) of the hander's
    (`pair_args` None) or the receiver's annealing; returns (status, last step done,
    n_eval, best, n_buf, n_hit, its nb).

    `stop_eval`: stop once n_eval reaches it (the next IK check; n_iterations without
    one); `next_tenth`: stop once 10 n_eval reaches next_tenth n_iterations (progress).
    The arrays are `anneal`'s, updated in place; `hit_all[:n_hit]` are the chains that
    moved into the avoid list at the last step. `n_threads` > 1 splits each step's rows
    over that many threads (`kernel_threads`).
    """
    B, D = states.shape
    while True:
        nb = min(B, n_iterations - n_eval)
        u = rng.random((2, nb, D))
        proposals = np.empty((nb, D))
        jumped, moved, tested = jumped_all[:nb], moved_all[:nb], tested_all[:nb]
        ak.propose(
            states, steps, nb, inv_D, t0_gen, c_gen, t0_acc, c_acc, u, periodic,
            pending, jump_states, proposals, T_acc, jumped,
        )  # fmt: skip
        n_eval += nb
        c_new = np.empty(nb)
        r = rng.random(nb)  # eq 3.13's uniforms: nothing draws between these and u
        ok_all = np.empty(nb, dtype=np.bool_)
        row_args = (proposals, costs[:nb], T_acc[:nb], r, jumped, c_new, moved, ok_all)
        if n_threads > 1:  # a parallel region only here (`kernel_threads`)
            _split_step(*row_args, pose_args, cost_args, collision_args, pair_args, n_threads)
        else:
            _step_rows(0, nb, *row_args, pose_args, cost_args, collision_args, pair_args)
        m = 0
        for b in range(nb):  # the rows the collision test screened, in order
            if moved[b] and np.isfinite(c_new[b]):
                tested[m] = b
                m += 1
        rows = tested[:m]
        ok = ok_all[rows]
        c_offer = np.empty(nb)
        ak.screen(rows, ok, jumped, c_new, moved, c_offer)
        best = min(best, ak.apply_moves(states[:nb], costs[:nb], proposals, c_new, moved, c_offer))
        filled = ak.offer(buf_states, buf_costs, n_buf, proposals, c_offer, threshold)
        if filled < 0:
            proposals_out[:nb] = proposals
            c_offer_out[:nb] = c_offer
            return MERGE, step, n_eval, best, n_buf, 0, nb
        n_buf = filled
        hist_eval[step], hist_best[step] = n_eval, best
        n_hit = 0
        if n_avoid:
            n_hit = ak.hits(
                states[:nb], moved, jumped, periodic, avoid_emb, n_avoid, avoid_r2, hit_all
            )
        if n_hit:
            return HITS, step, n_eval, best, n_buf, n_hit, nb
        if step >= n_steps or n_eval >= stop_eval or 10 * n_eval >= next_tenth * n_iterations:
            return DUE, step, n_eval, best, n_buf, 0, nb
        step += 1


def warm() -> None:
    """Compile `batch_steps` into numba's cache for both cost models: short annealings of
    the KG-3 on the cube, as hander and as receiver (their argument types are those of
    every hander and receiver cost model: shape kinds, tables, vertex grids and place
    planes differ in values, not types)."""
    from handoff_core.annealing import anneal
    from handoff_core.cost_models import HanderCostModel, ReceiverCostModel
    from handoff_core.grasp_state import GraspStateSpace
    from handoff_core.gripper import load_gripper
    from handoff_core.heuristics import HeuristicWeights
    from handoff_core.objects import load_object
    from handoff_core.obstacles import HanderObstacle
    from handoff_core.paths import config_path
    from handoff_core.transforms import make_pose

    obj, gripper = load_object("cube"), load_gripper(config_path("grippers/kg3.yaml"))
    space = GraspStateSpace.for_grasp(obj, gripper)
    hander = HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, (np.eye(3)[2], -0.05))
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.08]))
    obstacle = HanderObstacle(gripper, X_OGh, gripper.q_open)
    receiver = ReceiverCostModel(
        obj, gripper, space, obstacle, weights=HeuristicWeights(), vertex_k=8,
        target_angle=np.pi, clearance=0.005, place_planes=np.array([[0.0, 0.0, -1.0, -0.04]]),
    )  # fmt: skip
    receiver.feasible(space.random(4, np.random.default_rng(0)))  # called from Python too
    for cost in (hander, receiver):
        anneal(cost, space.dimension, n_iterations=96, seed=0, periodic=space.periodic,
               feasible_fn=cost.feasible, check_fn=lambda s: True, check_interval=32)  # fmt: skip
