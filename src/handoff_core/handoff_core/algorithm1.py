"""Algorithm 1 of the thesis: hander grasps ranked by the receivers they allow.

1-2. `HanderPlanner.plan`: n_h annealing iterations, top K_h, closing, GWS re-rank.
3-6. `evaluate_pairs`: for each of the top K_h one receiver job (n_r iterations, top
     K_r closed, GWS and convex-hull tested, Q_r of eq 3.9), evaluated by a
     callable: `ReceiverPlanner.evaluate` in this process or in worker processes
     (`plan_handoff`), or the receiver_grasp_planner services over DDS (the
     hander node's ReceiverClients).
7.   `rank_handoff`: order by Q_p = (Q_r + q_h) / 2 (eq 3.10).

Every path builds the jobs here, so every receiver run i uses seed + i and the GWS
parameters the hander grasps were scored with: q_h and Q_r are on one quality scale
by construction.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from handoff_core.gripper import GripperModel
from handoff_core.gws import GwsParams
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import GraspObject
from handoff_core.params import HanderParams, ReceiverParams
from handoff_core.progress import ProgressFn
from handoff_core.ranking import rank_handoff
from handoff_core.receiver_planner import ReceiverPlanner
from handoff_core.results import GraspResult, HandoffPlan, ReceiverEvaluation


@dataclass(frozen=True)
class ReceiverJob:
    """Algorithm 1 step 4 for one hander grasp: what every evaluator must honour.

    `index` i of the hander grasp in the plan (before step 7), the `hander` grasp,
    the receiver search `seed` (the plan's seed + i) and the `gws` parameters of the
    hander's quality scale, which the receiver's GWS must use.
    """

    index: int
    hander: GraspResult
    seed: int
    gws: GwsParams


ReceiverEvaluator = Callable[[list[ReceiverJob]], list[ReceiverEvaluation]]
"""Evaluates the receiver jobs of one plan, one evaluation per job, in job order."""


def receiver_jobs(plan: HandoffPlan, seed: int, gws: GwsParams) -> list[ReceiverJob]:
    """One job per hander grasp of `plan` (steps 1-2 done): seeds seed + i, GWS `gws`."""
    return [
        ReceiverJob(index=i, hander=ranked.hander, seed=seed + i, gws=gws)
        for i, ranked in enumerate(plan.grasps)
    ]


def job_params(params: ReceiverParams, job: ReceiverJob) -> ReceiverParams:
    """`params` with the job's seed and GWS parameters."""
    return replace(params, seed=job.seed, gws_mu=job.gws.mu, gws_cone_edges=job.gws.cone_edges)


def evaluate_pairs(
    plan: HandoffPlan,
    evaluate: ReceiverEvaluator,
    *,
    seed: int,
    gws: GwsParams,
    rank_by: str = "Q_p",
) -> HandoffPlan:
    """Algorithm 1 steps 3-7 on a plan of hander grasps: receivers, Q_r, rank by Q_p.

    Builds the jobs (`receiver_jobs`), has `evaluate` answer them, ranks the hander
    grasps by Q_p with q_h on the `gws` scale and records the stage's wall time
    (`timing["receivers"]`, added to `timing["total"]`); `rank_by` as in
    `ranking.rank_handoff`. Returns `plan`, updated.
    """
    start = time.perf_counter()
    jobs = receiver_jobs(plan, seed, gws)
    evaluations = evaluate(jobs)
    plan.grasps = rank_handoff([job.hander for job in jobs], evaluations, gws, rank_by)
    plan.pairs_evaluated = True
    plan.timing["receivers"] = time.perf_counter() - start
    plan.timing["total"] = plan.timing.get("total", 0.0) + plan.timing["receivers"]
    return plan


def local_evaluator(
    receiver: ReceiverPlanner,
    obj: GraspObject,
    hander_gripper: GripperModel,
    params: ReceiverParams,
    progress: ProgressFn | None = None,
    workers: int = 1,
) -> ReceiverEvaluator:
    """An evaluator running `receiver.evaluate` here, or in `workers` forked processes
    (whose annealing steps on one thread: `annealing_block.kernel_threads`).

    Reports stage "receivers" with the latest Q_r after each evaluation.
    """

    def evaluate(jobs: list[ReceiverJob]) -> list[ReceiverEvaluation]:
        args = [(obj, job.hander, hander_gripper, job_params(params, job)) for job in jobs]
        evaluations: list[ReceiverEvaluation] = []
        if workers > 1 and len(jobs) > 1:
            context = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=context) as pool:
                results = pool.map(receiver.evaluate, *zip(*args, strict=True))
                for evaluation in results:
                    evaluations.append(evaluation)
                    if progress is not None:
                        progress("receivers", len(evaluations) / len(jobs), evaluation.Q_r)
            return evaluations
        for a in args:
            evaluations.append(receiver.evaluate(*a))
            if progress is not None:
                progress("receivers", len(evaluations) / len(jobs), evaluations[-1].Q_r)
        return evaluations

    return evaluate


def plan_handoff(
    hander: HanderPlanner,
    receiver: ReceiverPlanner,
    obj: GraspObject,
    X_BO: np.ndarray,
    hander_params: HanderParams,
    receiver_params: ReceiverParams,
    progress: ProgressFn | None = None,
    workers: int = 1,
) -> HandoffPlan:
    """All of Algorithm 1 for `obj` at `X_BO` (object pose in the hander's base frame).

    Receiver run i uses seed `receiver_params.seed + i`, so runs differ but the
    whole plan is reproducible, whatever the number of `workers` (processes
    evaluating receivers in parallel), and the hander's GWS parameters. Raises
    PlanningError for bad parameters.
    """
    receiver_params.validate()
    plan = hander.plan(obj, X_BO, hander_params, progress=progress)
    evaluate = local_evaluator(receiver, obj, hander.gripper, receiver_params, progress, workers)
    return evaluate_pairs(
        plan,
        evaluate,
        seed=receiver_params.seed,
        gws=hander_params.gws,
        rank_by=hander_params.rank_by,
    )
