"""Joint-space motion planning with OMPL (RRTConnect by default) and path simplification.

The configuration space is the box of the arm's joint limits (R^n, Euclidean metric
[rad]). A plain Python callable q -> bool is OMPL's state validity checker; motions are
checked by OMPL's discrete motion validator every `resolution` [rad] (L2 norm of the
joint step). Several goal configurations may be given (e.g. several IK solutions of
one pre-grasp pose): the planner connects to any of them (`ob.GoalStates`).

OMPL's random generator is process-global and can be seeded only before its first use:
`plan_joint_path` seeds it once, from the first `seed` it is given.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from handoff_core.errors import PlanningError

PLANNERS: dict[str, Callable] = {
    "RRTConnect": og.RRTConnect,
    "RRT": og.RRT,
    "PRM": og.PRM,
    "KPIECE1": og.KPIECE1,
    "BKPIECE1": og.BKPIECE1,
    "LBKPIECE1": og.LBKPIECE1,
    "RRTstar": og.RRTstar,
    "BITstar": og.BITstar,
}
"""OMPL geometric planners selectable by name. Asymptotically optimal ones (RRTstar,
BITstar) use their whole time budget."""

_seeded: list[int] = []


def seed_ompl(seed: int) -> None:
    """Seed OMPL's global RNG with seed + 1 (OMPL refuses 0); effective only once, before
    OMPL first draws a number."""
    if not _seeded:
        ou.setLogLevel(ou.LOG_WARN)
        ou.RNG.setSeed(int(seed) + 1)
        _seeded.append(int(seed))


@dataclass(frozen=True)
class JointPlannerParams:
    """Settings of one OMPL search (`validate()` raises PlanningError when out of range)."""

    planner: str = "RRTConnect"
    """A key of PLANNERS."""
    timeout: float = 1.0
    """Time limit of the search [s]."""
    resolution: float = 0.02
    """Joint step of the motion checks [rad]."""
    range: float = 0.0
    """Length of an RRT extension [rad] (0: OMPL's default, 20 % of the space extent)."""
    simplify_timeout: float = 0.1
    """Time for path simplification [s] (0: no simplification)."""
    seed: int = 0
    """Seed of OMPL's process-global generator (effective once, see `seed_ompl`)."""

    def validate(self) -> None:
        if self.planner not in PLANNERS:
            raise PlanningError(f"unknown planner {self.planner!r}; known: {sorted(PLANNERS)}")
        if not self.timeout > 0 or not self.resolution > 0 or self.range < 0:
            raise PlanningError("planner timeout and resolution must be > 0, range >= 0")
        if self.simplify_timeout < 0:
            raise PlanningError("simplify_timeout must be >= 0")


@dataclass(frozen=True)
class JointPath:
    """Outcome of `plan_joint_path`.

    path: (K, n) waypoints [rad] from the start to one of the goals (empty on failure);
    goal_index: which goal was reached; status: OMPL's planner status text;
    planning_seconds / simplify_seconds: wall time [s]; states_checked: validity calls.
    """

    success: bool
    path: np.ndarray
    goal_index: int
    status: str
    reason: str
    planning_seconds: float
    simplify_seconds: float
    states_checked: int


def simplify_path(simplifier: og.PathSimplifier, path: og.PathGeometric, timeout: float) -> None:
    """Shorten a valid path in place: rope shortcuts (straight pulls from every vertex to
    the farthest reachable one), then random vertex reduction and partial shortcuts while
    they keep changing the path and time remains (checked between rounds) [s]."""
    t0 = time.perf_counter()
    simplifier.ropeShortcutPath(path)
    while path.getStateCount() > 2 and time.perf_counter() - t0 < timeout:
        changed = simplifier.reduceVertices(path, 10, 5)
        changed |= simplifier.partialShortcutPath(path, 10, 5)
        if not changed:
            break


def plan_joint_path(
    is_valid: Callable[[np.ndarray], bool],
    q_start: np.ndarray,
    q_goals: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: JointPlannerParams,
) -> JointPath:
    """Plan a valid joint path from q_start (n,) to any of q_goals (G, n) [rad].

    Start and goals must lie within [lower, upper] and be valid; the caller checks that
    and reports why not (this function answers "planning_timeout" for anything OMPL
    cannot solve within params.timeout).
    """
    params.validate()
    seed_ompl(params.seed)
    q_start = np.asarray(q_start, dtype=float)
    q_goals = np.atleast_2d(np.asarray(q_goals, dtype=float))
    n = q_start.shape[0]
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    counter = [0]
    buffer = np.empty(n)

    def validity(state: ob.State) -> bool:
        counter[0] += 1
        for i in range(n):
            buffer[i] = state[i]
        return bool(is_valid(buffer))

    ss.setStateValidityChecker(validity)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(min(1.0, params.resolution / space.getMaximumExtent()))
    planner = PLANNERS[params.planner](si)
    if params.range > 0 and hasattr(planner, "setRange"):
        planner.setRange(params.range)
    ss.setPlanner(planner)

    def to_state(q: np.ndarray) -> ob.State:
        s = space.allocState()
        for i in range(n):
            s[i] = float(q[i])
        return s

    ss.setStartState(to_state(q_start))
    goal = ob.GoalStates(si)
    for qg in q_goals:
        goal.addState(to_state(qg))
    ss.setGoal(goal)
    t0 = time.perf_counter()
    status = ss.solve(params.timeout)
    t_plan = time.perf_counter() - t0
    text = status.asString()
    if not ss.haveExactSolutionPath():
        return JointPath(
            False,
            np.empty((0, n)),
            -1,
            text,
            f"{params.planner} found no path within {params.timeout:.3g} s ({text})",
            t_plan,
            0.0,
            counter[0],
        )
    t1 = time.perf_counter()
    solution = ss.getSolutionPath()
    if params.simplify_timeout > 0 and solution.getStateCount() > 2:
        simplify_path(ss.getPathSimplifier(), solution, params.simplify_timeout)
    t_simplify = time.perf_counter() - t1
    states = solution.getStates()
    path = np.array([[s[i] for i in range(n)] for s in states])
    path[0] = q_start
    goal_index = int(np.argmin(np.linalg.norm(q_goals - path[-1], axis=1)))
    path[-1] = q_goals[goal_index]
    return JointPath(True, path, goal_index, text, "", t_plan, t_simplify, counter[0])
