"""Soak: successive handoff executions against one simulator over real DDS (issue 12).

One graph with the executive (both grasp planners, arm_motion_planner, jaco_sim_driver in
lockstep, handoff_executive; no recorder), N goals to /execute_handoff in a row: objects
mixed, a small n, seeds changing, every fifth goal bad on purpose (an unknown object),
`/reset_scene` after each. Success is not required (a small n fails often), but every
goal must END with a result within GOAL_BOUND, none with a communication or internal
error, and no node may die. Before the first goal and after each goal and its reset, the
driver's /handoff/sim_monitor answers how many PyBullet bodies and constraints and Python
threads it has and its resident memory: bodies, constraints and threads must stay what
they were before the first goal (no leaks), except the ROS executor's worker threads,
which its thread pool starts on demand up to EXECUTOR_THREADS; the resident memory after
the last goal must be within MEMORY_BOUND of that after the first (which loads what any
execution needs). HANDOFF_SOAK_EXECUTIONS sets N: 2 in `make test` (one execution in
physics, one refusal), 200 in `make soak`. Prints executions, outcomes by failure code,
p50 / p99 time per goal, the counts before and after, and the driver's memory growth.
"""

from __future__ import annotations

import collections
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("handoff_msgs")

from integration.support import GoalSender, node_logs, running_graph

from handoff_bringup.specs import GraphOptions
from handoff_core.execution.codes import HandoffFailure
from handoff_msgs.action import ExecuteHandoff
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import ResetScene, SimMonitor
from handoff_ros import graph as names
from handoff_ros.graph import HANDOFF_NODES
from jaco_sim_driver.node import EXECUTOR_THREADS

EXECUTIONS = max(1, int(os.environ.get("HANDOFF_SOAK_EXECUTIONS", "2")))
OBJECTS = ("small_cylinder", "sphere", "cube", "small_box")
PLAN = {"n_hander": 1500, "k_hander": 2, "n_receiver": 1500, "k_receiver": 2}
"""A small search: each goal is cheap (most fail, which the soak does not mind)."""
BAD_EVERY = 5
"""Goals 2, 7, 12, ... name an unknown object (refused before anything moves). Goal 1
(the small cylinder, seed 1) grasps and lifts in physics and fails there
(HANDER_GRASP_FAILED): the quick mode's two goals are one execution and one refusal."""
GOAL_BOUND = 300.0
"""Longest time [s] one goal may take to end (planning, five phases, the re-plan)."""
MEMORY_BOUND = 50.0
"""Allowed growth of the driver's resident memory [MB] between the first execution and
the last."""
STATUS_SUCCEEDED = 4


def goal(i: int) -> ExecuteHandoff.Goal:
    """Goal i (from 0): a known object (an unknown one every BAD_EVERY-th), seed i + 1,
    at rest on the table."""
    bad = i % BAD_EVERY == 1
    out = ExecuteHandoff.Goal(**PLAN, seed=i + 1)
    out.object = ObjectDescription(id="teapot" if bad else OBJECTS[i % len(OBJECTS)])
    out.object.pose.pose.orientation.w = 0.0  # unset: at rest on the table
    return out


@dataclass(frozen=True)
class Resources:
    """What the driver holds (its /handoff/sim_monitor answer after a reset)."""

    bodies: int
    constraints: int
    threads: int  # Python threads other than the executor's workers
    workers: int  # the executor's worker threads (started on demand, <= EXECUTOR_THREADS)
    memory: float  # resident set size [MB]


def outcome_name(result: ExecuteHandoff.Result) -> str:
    """The failure code of a failed handoff; for a goal that ended before the phases
    (failure code NONE): "refused" (bad input) or "not planned" (/plan_handoff failed)."""
    code = HandoffFailure(result.failure.code)
    if code != HandoffFailure.NONE:
        return code.name
    if result.message.startswith("refused: "):
        return "refused"
    assert result.message.startswith("/plan_handoff refused"), result.message
    return "not planned"


def resources(client) -> Resources:
    """The driver's resources after a /reset_scene (the scene's object at rest)."""
    reset = ResetScene.Request()
    reset.object.pose.pose.orientation.w = 0.0
    answer = client.call(ResetScene, names.RESET_SCENE, reset, 60.0)
    assert answer.success, answer.message
    m = client.call(SimMonitor, names.SIM_MONITOR, SimMonitor.Request(), 30.0)
    assert m.success, m.message
    workers = m.pool_threads
    return Resources(m.bodies, m.constraints, m.threads - workers, workers, m.resident_memory)


def test_successive_executions(tmp_path: Path, capsys):
    options = GraphOptions(
        nodes=HANDOFF_NODES,
        record=False,
        bag_dir=tmp_path,
        ready_timeout=240.0,
        parameters={names.SIM: {"real_time": "false", "lockstep": "true"}},
    )
    seconds: list[float] = []
    outcomes: collections.Counter[str] = collections.Counter()
    counts: list[Resources] = []
    with running_graph(options) as (graph, client):
        sender = GoalSender(client)
        counts.append(resources(client))  # before the first goal
        for i in range(EXECUTIONS):
            start = time.monotonic()
            outcome = sender.send(goal(i), timeout=GOAL_BOUND)
            seconds.append(time.monotonic() - start)
            assert not graph.check(), node_logs(graph)[-8000:]
            assert outcome.accepted, f"goal {i + 1} was rejected"
            result = outcome.result
            assert result is not None, f"goal {i + 1} ended without a result"
            if outcome.status == STATUS_SUCCEEDED:
                assert result.success
                outcomes["SUCCEEDED"] += 1
            else:
                assert not result.success and result.message.strip(), (i + 1, result.message)
                assert "internal error" not in result.message, (i + 1, result.message)
                outcomes[outcome_name(result)] += 1
            counts.append(resources(client))
            if (i + 1) % 10 == 0:  # progress of a long soak
                with capsys.disabled():
                    print(
                        f"\n  goal {i + 1}: {dict(outcomes)}; median {np.median(seconds):.1f} s, "
                        f"max {max(seconds):.1f} s; {counts[-1]}",
                        flush=True,
                    )
        logs = node_logs(graph)
    exits = {e.label: e for e in graph.exits}
    assert all(e.expected for e in exits.values()), "\n".join(e.describe() for e in exits.values())
    first, last = counts[0], counts[-1]
    reference = counts[1]  # after the first goal: what one execution allocates for good
    growth = last.memory - reference.memory
    p50, p99 = np.percentile(seconds, [50, 99])
    with capsys.disabled():
        print(
            f"\nexecution soak: {EXECUTIONS} executions, outcomes "
            f"{dict(sorted(outcomes.items()))}; time p50 {p50:.1f} s, p99 {p99:.1f} s, max "
            f"{max(seconds):.1f} s (bound {GOAL_BOUND:g} s); driver before the first goal vs "
            f"after the last: bodies {first.bodies} vs {last.bodies}, constraints "
            f"{first.constraints} vs {last.constraints}, threads {first.threads} + "
            f"{first.workers} executor workers vs {last.threads} + {last.workers} (at most "
            f"{EXECUTOR_THREADS}); RSS {first.memory:.1f} MB before, {reference.memory:.1f} MB "
            f"after goal 1, {last.memory:.1f} MB after goal {EXECUTIONS}: growth "
            f"{growth:+.1f} MB"
        )
    assert max(seconds) <= GOAL_BOUND
    held = [(c.bodies, c.constraints, c.threads) for c in counts]
    assert all(h == held[0] for h in held), (held, logs[-4000:])
    assert all(c.workers <= EXECUTOR_THREADS for c in counts), counts
    assert growth <= MEMORY_BOUND, counts
