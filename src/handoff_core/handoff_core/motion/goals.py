"""Goal configurations for a palm pose: several IK solutions, nearest to the start.

Revolute joints whose range spans more than 2 pi (the JACO's joints 1, 4, 5, 6 over
[-2 pi, 2 pi]) reach the same pose at q and q +- 2 pi; each solution is shifted by
whole turns towards the start configuration (within the limits), so the planner does not
turn a wrist a full revolution for nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from handoff_core.arm import ArmModel
from handoff_core.results import RejectionCode

TWO_PI = 2.0 * np.pi


def nearest_equivalent(
    q: np.ndarray, q_ref: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """q (n,) shifted per joint by whole turns to be nearest q_ref, staying within limits."""
    q = np.asarray(q, dtype=float).copy()
    turns = np.round((np.asarray(q_ref) - q) / TWO_PI)
    shifted = q + turns * TWO_PI
    ok = (shifted >= lower) & (shifted <= upper)
    q[ok] = shifted[ok]
    return q


@dataclass
class GoalCandidates:
    """Accepted goal configurations (best first) and why others were refused.

    ik_solutions: distinct IK solutions found; rejected: (q, code, text) of each refused
    one; ik_reason: the IK failure text when no solution was found at all.
    """

    accepted: list[np.ndarray] = field(default_factory=list)
    payloads: list[object] = field(default_factory=list)
    rejected: list[tuple[np.ndarray, RejectionCode, str]] = field(default_factory=list)
    ik_solutions: int = 0
    ik_reason: str = ""


def goal_candidates(
    arm: ArmModel,
    X_BG: np.ndarray,
    q_ref: np.ndarray,
    accept: Callable[[np.ndarray], tuple[RejectionCode, str, object]],
    *,
    seeds: Sequence[np.ndarray] = (),
    max_accepted: int = 3,
    attempts: int = 8,
    restarts: int = 20,
    distinct: float = 0.1,
    rng: np.random.Generator | None = None,
) -> GoalCandidates:
    """IK solutions of X_BG (4, 4) accepted by `accept(q) -> (code, text, payload)`
    (code NONE: accepted, with its payload; any other: refused, for that reason).

    The first attempt is seeded with q_ref and may use `restarts` random restarts; later
    attempts are seeded with `seeds`, then random configurations, with two restarts each.
    When q_ref and every seed fail, there is taken to be no IK solution. Solutions closer than
    `distinct` [rad] (L-inf) to one already seen are skipped. Stops after
    `max_accepted` accepted solutions or `attempts` IK calls; accepted solutions are
    sorted by distance to q_ref.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    out = GoalCandidates()
    seen: list[np.ndarray] = []
    seed_list = [np.asarray(q_ref, dtype=float), *(np.asarray(s, dtype=float) for s in seeds)]
    for attempt in range(attempts):
        seed = seed_list[attempt] if attempt < len(seed_list) else None
        result = arm.ik(X_BG, q_seed=seed, restarts=restarts if attempt == 0 else 2, rng=rng)
        if not result.success:
            if attempt == 0:
                out.ik_reason = result.reason
            if not seen and attempt + 1 >= len(seed_list):
                break  # q_ref with all its restarts and every seed failed: no solution
            continue
        q = nearest_equivalent(result.q, q_ref, arm.lower, arm.upper)
        if any(np.max(np.abs(q - s)) < distinct for s in seen):
            continue
        seen.append(q)
        out.ik_solutions += 1
        code, text, payload = accept(q)
        if code is RejectionCode.NONE:
            out.accepted.append(q)
            out.payloads.append(payload)
            if len(out.accepted) >= max_accepted:
                break
        else:
            out.rejected.append((q, code, text))
    order = np.argsort([np.linalg.norm(q - q_ref) for q in out.accepted], kind="stable")
    out.accepted = [out.accepted[i] for i in order]
    out.payloads = [out.payloads[i] for i in order]
    return out
