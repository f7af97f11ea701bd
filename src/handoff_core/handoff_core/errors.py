"""Exceptions raised by handoff_core; each carries a message a user can act on."""


class HandoffError(ValueError):
    """Base class: bad input or an infeasible request, never a programming error."""


class ObjectError(HandoffError):
    """The object description is unusable (unknown id, missing or bad mesh)."""


class GripperError(HandoffError):
    """The gripper description file is missing or invalid."""


class RobotError(HandoffError):
    """The arm description is missing or invalid."""


class SceneError(HandoffError):
    """The scene file is missing or invalid."""


class PlanningError(HandoffError):
    """Planning parameters are out of range or no feasible solution exists."""


class TrajectoryError(PlanningError):
    """A joint trajectory that is malformed (times, shapes, joints) or cannot be executed
    (beyond the joint limits, a jump from the current state)."""


class DeadlineExceededError(PlanningError):
    """A request's deadline passed before its plan was done (`handoff_core.deadline`).

    `stage` names the step it was in ("annealing", "receiver annealing", "receivers", ...),
    `fraction` in [0, 1] how much of that step was done and `best` the best figure found
    so far (the lowest cost while annealing, the latest Q_r for receivers; NaN if none);
    the message says the same for people.
    """

    def __init__(
        self, message: str, stage: str = "", fraction: float = 0.0, best: float = float("nan")
    ) -> None:
        super().__init__(message)
        self.stage = stage
        self.fraction = fraction
        self.best = best


class ExecutionCancelledError(HandoffError):
    """An executed handoff was cancelled (e.g. its ROS goal): it stops where it is."""
