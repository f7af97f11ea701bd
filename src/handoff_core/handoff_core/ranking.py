"""Algorithm 1 steps 5 and 7: receiver pairs ranked, Q_r (eq 3.9), Q_p (eq 3.10), hander ranking.

All qualities are on the one scale of `quality.normalized_quality` (dimensionless,
[0, 1] for a grasp, down to -H_q for a pair whose convex hulls intersect, §3.3.2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from handoff_core.errors import PlanningError
from handoff_core.gws import GwsParams
from handoff_core.quality import HULL_PENALTY, normalized_quality
from handoff_core.results import GraspResult, RankedGrasp, ReceiverEvaluation, ReceiverPair


def mean_receiver_quality(
    pair_qualities: Sequence[float] | np.ndarray,
    k_r: int,
    hull_penalty: float = HULL_PENALTY,
) -> float:
    """Eq 3.9: Q_r = (1 / K_r) sum_{i=1..K_r} q_r,i over the K_r best pair qualities.

    Only the `k_r` best values are averaged. When fewer than K_r receiving
    grasps were found, each missing one counts as the worst possible pair
    quality, -H_q (no quality and intersecting hulls), so a hander grasp that
    leaves room for fewer receiving grasps is ranked lower.
    """
    if k_r < 1:
        raise PlanningError(f"K_r must be >= 1, got {k_r}")
    q = np.sort(np.asarray(pair_qualities, dtype=float).reshape(-1))[::-1][:k_r]
    if np.any(~np.isfinite(q)):
        raise PlanningError("pair qualities must be finite")
    missing = k_r - q.size
    return float((q.sum() - missing * hull_penalty) / k_r)


def final_quality_Qp(Q_r: float, q_h: float) -> float:
    """Eq 3.10: Q_p = (Q_r + q_h) / 2, the final quality of a hander grasp."""
    Q_r, q_h = float(Q_r), float(q_h)
    if not (math.isfinite(Q_r) and math.isfinite(q_h)):
        raise PlanningError(f"Q_r and q_h must be finite, got {Q_r}, {q_h}")
    return 0.5 * (Q_r + q_h)


def rank_pairs(pairs: Sequence[ReceiverPair]) -> list[ReceiverPair]:
    """Algorithm 1 step 5: receiver pairs best first by pair quality q_r,i (§3.3.2).

    Ties (equal pair quality) put non-intersecting hulls first, then the lower
    final cost C_f.
    """
    return sorted(pairs, key=lambda p: (-p.pair_quality, p.hull_intersects, p.final_cost))


def rank_handoff(
    hander_grasps: Sequence[GraspResult],
    evaluations: Sequence[ReceiverEvaluation],
    gws: GwsParams | None = None,
    rank_by: str = "Q_p",
) -> list[RankedGrasp]:
    """Algorithm 1 step 7: hander grasps ordered by Q_p = (Q_r + q_h) / 2 (eq 3.10), best first.

    `evaluations[i]` belongs to `hander_grasps[i]`. q_h is the hander grasp's
    GWS epsilon and volume on the scale of `quality.normalized_quality`, with
    `gws` (default: that of the evaluation, which must match the GWS
    parameters the hander grasps were scored with). Ties keep the input order.
    `rank_by` "q_h" orders by q_h alone instead (Q_r and Q_p are still computed): how
    a planner that ignores the receiver ranks (`params.HanderParams.rank_by`).
    """
    if rank_by not in ("Q_p", "q_h"):
        raise PlanningError(f"rank_by must be 'Q_p' or 'q_h', got {rank_by!r}")
    if len(hander_grasps) != len(evaluations):
        raise PlanningError(
            f"need one receiver evaluation per hander grasp, got {len(hander_grasps)} "
            f"grasps and {len(evaluations)} evaluations"
        )
    ranked = []
    for grasp, evaluation in zip(hander_grasps, evaluations, strict=True):
        q_h = float(normalized_quality(grasp.epsilon, grasp.volume, gws or evaluation.gws))
        ranked.append(
            RankedGrasp(
                rank=0,
                hander=grasp,
                q_h=q_h,
                Q_r=evaluation.Q_r,
                Q_p=final_quality_Qp(evaluation.Q_r, q_h),
                receivers=list(evaluation.pairs),
                rejected_receivers=list(evaluation.rejected),
                receivers_code=evaluation.rejection_code,
                receivers_reason=evaluation.reason,
            )
        )
    ranked.sort(key=(lambda r: -r.Q_p) if rank_by == "Q_p" else (lambda r: -r.q_h))
    for i, r in enumerate(ranked):
        r.rank = i + 1
    return ranked
