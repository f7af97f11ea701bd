"""The two functions the workers run: plan one group, execute one trial.

`plan_group(spec)`: the object settles on the scene's table in PyBullet exactly as the
executive lets it settle, then Algorithm 1 plans for that pose with the method's
parameters (one process: the trials are what runs in parallel). `run_trial(spec, plan)`
executes the handoff of the spec's rank on that plan (`ExecutionParams.exact_rank`, the
method's receiver parameters for the re-planned receivers) and returns the trial's
record: what `store.ResultStore.append` writes. Both are plain picklable functions of
picklable arguments, so a process pool and a Dask cluster run the same code.
"""

from __future__ import annotations

import math
import os
import socket
import time
from dataclasses import dataclass

import numpy as np

from handoff_core.algorithm1 import plan_handoff
from handoff_core.evaluation.methods import method
from handoff_core.evaluation.spec import TrialSpec
from handoff_core.execution import ExecutionParams, Phase, run_handoff
from handoff_core.execution.cli import stdout_to_stderr
from handoff_core.execution.params import replan_fields
from handoff_core.execution.records import _json_ready
from handoff_core.hander_planner import HanderPlanner
from handoff_core.objects import load_object
from handoff_core.receiver_planner import ReceiverPlanner
from handoff_core.results import HandoffPlan, pose_to_dict
from handoff_core.scene import load_scene
from handoff_core.sim.world import SimWorld
from handoff_core.transforms import invert_pose

HANDER, RECEIVER = "hander", "receiver"


@dataclass
class PlannedGroup:
    """A group's plan, the settled pose X_WO it was made for, and the planning wall time [s]."""

    plan: HandoffPlan
    X_WO_rest: np.ndarray
    plan_time: float


def execution_params(spec: TrialSpec) -> ExecutionParams:
    """The executive's parameters of a trial: its budget and rank (exactly), one process,
    its re-plan mode and placement, the method's receiver parameters for the searches on
    the held object."""
    return ExecutionParams(
        seed=spec.seed,
        n_hander=spec.n_hander,
        k_hander=spec.k_hander,
        n_receiver=spec.n_receiver,
        k_receiver=spec.k_receiver,
        workers=1,
        rank=spec.rank,
        exact_rank=True,
        scene=spec.scene,
        receiver_overrides=dict(method(spec.method).receiver),
        placement=spec.placement,
        **replan_fields(spec.replan),
    )


def rest_pose(spec: TrialSpec, params: ExecutionParams) -> np.ndarray:
    """X_WO of the object after it settled on the table for `settle_time` (as the executive)."""
    scene, obj = load_scene(spec.scene), load_object(spec.object)
    with stdout_to_stderr():
        world = SimWorld(scene, [HANDER, RECEIVER], params.sim)
    try:
        world.set_object(obj)
        world.step(math.ceil(params.settle_time / params.sim.time_step - 1e-9))
        return world.object.pose()
    finally:
        world.close()


def plan_group(spec: TrialSpec) -> PlannedGroup:
    """Algorithm 1 for the group of `spec` (its method, seed and budget)."""
    params = execution_params(spec)
    params.validate()
    m = method(spec.method)
    scene, obj = load_scene(spec.scene), load_object(spec.object)
    X_WO = rest_pose(spec, params)
    start = time.perf_counter()
    plan = plan_handoff(
        HanderPlanner.from_scene(scene, HANDER),
        ReceiverPlanner.from_scene(scene, RECEIVER),
        obj,
        invert_pose(scene.arm(HANDER).X_WB) @ X_WO,
        m.hander_params(
            n_iterations=spec.n_hander,
            k=spec.k_hander,
            seed=spec.seed,
            handoff_retreat=params.retreat_distance,  # the executive's retreat after release
        ),
        m.receiver_params(
            n_iterations=spec.n_receiver,
            k=spec.k_receiver,
            seed=spec.seed,
            target_angle=scene.target_angle(),
        ),
        None,
        1,
    )
    return PlannedGroup(plan, X_WO, time.perf_counter() - start)


def plan_document(spec: TrialSpec, planned: PlannedGroup) -> dict:
    """The plan file of a group: what was planned for which object pose, and the plan."""
    return _json_ready(
        {
            "object_spec": spec.object,
            "method": spec.method,
            "seed": spec.seed,
            "scene": spec.scene,
            "X_WO_rest": pose_to_dict(planned.X_WO_rest),
            "plan_time": planned.plan_time,
            "plan": planned.plan.to_dict(),
        }
    )


def run_trial(spec: TrialSpec, planned: PlannedGroup) -> dict:
    """Execute the trial; its record (JSON-ready). Never raises for a failed handoff:
    an unexpected error is recorded with failure "ERROR" and its text."""
    start = time.perf_counter()
    grasp = next((g for g in planned.plan.grasps if g.rank == spec.rank), None)
    record = {
        **spec.to_dict(),
        "planned_grasps": len(planned.plan.grasps),
        "Q_p": None if grasp is None else grasp.Q_p,
        "q_h": None if grasp is None else grasp.q_h,
        "Q_r": None if grasp is None else grasp.Q_r,
        "plan_time": planned.plan_time,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    try:
        with stdout_to_stderr():
            result = run_handoff(spec.object, execution_params(spec), planned.plan)
        out = result.to_dict()
        hander = result.phase(Phase.HANDER_GRASP)
        record.update(
            success=out["success"],
            failure=out["failure"],
            failure_code=out["failure_code"],
            failed_phase=out["failed_phase"],
            message=out["message"],
            hander_rank=out["hander_rank"],
            receiver_index=out["receiver_index"],
            receiver_round=out["receiver_round"],
            hander_success=bool(hander is not None and hander.success),
            final_position_error=out["final_position_error"],
            final_rotation_error=out["final_rotation_error"],
            phases=out["phases"],
            timing={**out["timing"], "plan": planned.plan_time},
        )
    except Exception as exc:  # a harness bug is recorded, the run goes on
        record.update(
            success=False,
            failure="ERROR",
            failure_code=-1,
            failed_phase=None,
            message=f"{type(exc).__name__}: {exc}",
            hander_rank=0,
            receiver_index=-1,
            receiver_round=0,
            hander_success=False,
            final_position_error=None,
            final_rotation_error=None,
            phases=[],
            timing={"plan": planned.plan_time},
        )
    record["wall_time"] = time.perf_counter() - start
    record["finished_at"] = time.time()
    return _json_ready(record)
