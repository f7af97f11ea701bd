"""The methods an evaluation compares, all with the same budget and the same executive.

- `thesis`: Algorithm 1 as built (eqs 3.1-3.10), the hander's IK checked at the pick and
  at the handoff pose (`HanderParams.handoff_ik`).
- `baseline`: Ciocarlie et al. [11] as the thesis used it (§5.3.4): the hander's grasps
  by annealing on the eigengrasp contact energy only (c_d and c_a of eq 3.1,
  k_c = k_o = 0), ranked by their own GWS quality q_h; the receiver's planned the same
  way on the object alone (no hander obstacle, no c_dg / c_ag, no hull penalty), so
  they are tried in their GWS order at execution. Its hander IK is checked at the pick
  only (`handoff_ik` off), as in the thesis' use of it; the executive still refuses a
  grasp it cannot present.
- Ablations of the thesis: `no-receiver-ranking` (hander ranked by q_h, not Q_p),
  `no-hull-penalty` (no H_q / H of §3.3.2), `no-pair-heuristics` (k_dg = k_ag = 0,
  eq 3.6); variants: `tip-grip` (the hander's grasps with more than one under-actuated
  finger touching by its tip alone refused, `tip_grip`).

A `Method` holds overrides of `HanderParams` and `ReceiverParams` fields; the
receiver overrides apply both to the plan and to the executive's receiver searches on
the held object (`ExecutionParams.receiver_overrides`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from handoff_core.evaluation.spec import EvaluationError
from handoff_core.heuristics import HeuristicWeights
from handoff_core.params import HanderParams, ReceiverParams


@dataclass(frozen=True)
class Method:
    """A named planner configuration: HanderParams / ReceiverParams field overrides."""

    name: str
    description: str
    hander: dict = field(default_factory=dict)
    receiver: dict = field(default_factory=dict)

    def hander_params(self, **budget) -> HanderParams:
        """HanderParams of the method with `budget` (n_iterations, k, seed, ...)."""
        return replace(HanderParams(**budget), **self.hander)

    def receiver_params(self, **budget) -> ReceiverParams:
        """ReceiverParams of the method with `budget` (n_iterations, k, seed, target_angle)."""
        return replace(ReceiverParams(**budget), **self.receiver)


_CONTACT_ONLY = HeuristicWeights(k_c=0.0, k_o=0.0)
"""c_d and c_a of eq 3.1 only: the eigengrasp contact energy of Ciocarlie et al."""

METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "thesis",
            "Algorithm 1 as built: hander ranked by Q_p (eq 3.10), hander IK at the pick "
            "and at the handoff pose, grasps that cannot hold the object's weight refused",
        ),
        Method(
            "baseline",
            "Ciocarlie et al. [11]: contact energy only (k_c = k_o = 0), ranked by q_h; "
            "receivers planned on the object alone, in GWS order",
            hander={
                "weights": _CONTACT_ONLY,
                "rank_by": "q_h",
                "handoff_ik": False,
                "hold_weight": False,
            },
            receiver={
                "weights": replace(_CONTACT_ONLY, k_dg=0.0, k_ag=0.0),
                "hull_penalized": False,
                "avoid_hander": False,
                "place_clear": False,
                "hold_weight": False,
            },
        ),
        Method(
            "no-receiver-ranking",
            "Algorithm 1, hander ranked by q_h instead of Q_p",
            hander={"rank_by": "q_h"},
        ),
        Method(
            "no-hull-penalty",
            "Algorithm 1 without the convex-hull penalties H_q, H (§3.3.2)",
            receiver={"hull_penalized": False},
        ),
        Method(
            "no-pair-heuristics",
            "Algorithm 1 without the pair terms c_dg, c_ag (k_dg = k_ag = 0, eq 3.6)",
            receiver={"weights": HeuristicWeights(k_dg=0.0, k_ag=0.0)},
        ),
        Method(
            "no-weight-hold",
            "Algorithm 1 without the weight checks (HanderParams and ReceiverParams "
            "hold_weight False): the thesis' GWS re-rank alone",
            hander={"hold_weight": False},
            receiver={"hold_weight": False},
        ),
        Method(
            "tip-grip",
            "Algorithm 1 with the hander's grasps in which more than one under-actuated "
            "finger touches with its tip alone refused (HanderParams.max_tip_fingers 1)",
            hander={"max_tip_fingers": 1},
        ),
        Method(
            "physics-trial",
            "Algorithm 1 with the hander's grasps tried in the simulator before they are "
            "accepted (HanderParams.physics_trial True)",
            hander={"physics_trial": True},
        ),
        Method(
            "receiver-trial",
            "Algorithm 1 with the receiving grasps tried in the simulator before they are "
            "accepted (ReceiverParams.physics_trial True: the hand alone closes on the "
            "object pinned at the handoff orientation, then the pin is removed)",
            receiver={"physics_trial": True},
        ),
    )
}
"""Every method by name, the thesis first."""


def method(name: str) -> Method:
    """The method called `name`, or EvaluationError listing the known ones."""
    if name not in METHODS:
        raise EvaluationError(f"unknown method {name!r}; methods: {', '.join(METHODS)}")
    return METHODS[name]
