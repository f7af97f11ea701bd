"""The whole handoff executed in PyBullet (thesis §1, steps 1-5), without ROS.

Modules: `codes` (Phase, HandoffFailure), `params` (ExecutionParams), `records`
(PhaseRecord, HandoffResult), `monitor` (StepMonitor: contacts, distances, slip at every
physics step), `attached` (planning with held objects and closed hands), `choice`
(checks of candidates before moving), `motions` (straight palm moves, the final pose),
`executive` (HandoffExecutive: the five phases), `cli` (`handoff execute`).
"""

from handoff_core.execution.codes import PHASES, HandoffFailure, Phase
from handoff_core.execution.executive import HandoffExecutive, plan_for_pose, run_handoff
from handoff_core.execution.params import ExecutionParams
from handoff_core.execution.records import HandoffResult, PhaseRecord

__all__ = [
    "PHASES",
    "ExecutionParams",
    "HandoffExecutive",
    "HandoffFailure",
    "HandoffResult",
    "Phase",
    "PhaseRecord",
    "plan_for_pose",
    "run_handoff",
]
