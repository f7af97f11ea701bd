"""The one progress callback of the planners.

`ProgressFn(stage, fraction, value)`: `stage` names the step ("annealing",
"receiver annealing", "receivers"), `fraction` in [0, 1] is how much of it is done,
`value` the best figure so far (the lowest cost while annealing, the latest Q_r
while evaluating receivers). A callback may raise to abort the plan (a node does so
when it shuts down); the exception propagates out of the planner.
"""

from __future__ import annotations

from collections.abc import Callable

ProgressFn = Callable[[str, float, float], None]
