"""The two things the handoff executive drives: a world (simulated arms, grippers, object)
and a motion planner. Each is a port with an in-process implementation here and a ROS 2
one in the `handoff_executive` package (the driver's and the motion planner's services),
so the same five phases run from `handoff execute` and from the `/execute_handoff` action.

WorldPort: the executive reads the world (object pose, joints, palm poses, which gripper
links touch the object) and commands multi-step actions (`handoff_core.sim.tasks`: a
trajectory, guarded or not; finger shaping, closing until stall; a release; a wait).
The step monitor (`monitor.StepMonitor`) runs beside the physics, after every step, and
the executive marks its phases (`begin_phase`, `hold`, `set_airborne`) and reads its
statistics (`stats`).

MotionPort: one `MotionRequest` in, one `MotionResult` out: a palm pose (optionally
through a pre-grasp and a straight approach), a straight palm line, or a joint goal, for
one arm, with the other arms as obstacles at the request's `state`, the arms named in
`hands` re-modelled in those hand states (fingers locked, a held object attached:
`attached.HandModels`), scene bodies in `ignore` left out of the straight-line check,
arms in `blind_to` left out of the obstacles, and the velocity, acceleration and
straight-line joint-step limits scaled by the request's factors.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from handoff_core.errors import HandoffError
from handoff_core.execution.attached import HandModels, HandState
from handoff_core.execution.monitor import PhaseStats, StepMonitor
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.trajectory import Trajectory
from handoff_core.motion.types import MotionResult, WorldState
from handoff_core.objects import GraspObject
from handoff_core.results import RejectionCode
from handoff_core.scene import Scene
from handoff_core.sim.tasks import (
    FingerOutcome,
    FingerTask,
    MoveOutcome,
    ReleaseTask,
    SimTask,
    TrajectoryTask,
    WaitTask,
)
from handoff_core.sim.world import SimParams, SimWorld

GOALS = ("pose", "cartesian", "joints")


class WorldPort(Protocol):
    """A world with two arms and the object, stepped by physics (module docstring)."""

    @property
    def time(self) -> float:
        """Simulated time [s]."""

    object_mass: float
    """The object's mass [kg]."""

    def finger_force(self, arm: str) -> float:
        """The per-finger force limit of arm's gripper [N]."""

    def object_pose(self) -> np.ndarray:
        """X_WO (4, 4)."""

    def arm_positions(self, arm: str) -> np.ndarray:
        """The arm joints (n,) [rad]."""

    def finger_positions(self, arm: str) -> np.ndarray:
        """The finger joints (nj,) [rad]."""

    def palm_pose(self, arm: str) -> np.ndarray:
        """X_WG (4, 4) of the arm's palm."""

    def object_contacts(self, arm: str) -> list[str]:
        """Gripper links of `arm` touching the object."""

    def object_on_table(self) -> bool:
        """The object touches the table."""

    def move(self, arm: str, trajectory: Trajectory, guard_support: bool = False) -> MoveOutcome:
        """Run a trajectory; with guard_support it stops when the object touches a support."""

    def fingers(self, arm: str, q: np.ndarray | None = None) -> FingerOutcome:
        """Shape the fingers to q [rad] (None: close until they stall)."""

    def release(self, arm: str, q_open: np.ndarray, free_time: float) -> FingerOutcome:
        """Open towards q_open until the fingers let go (`sim.tasks.ReleaseTask`)."""

    def wait(self, seconds: float) -> None:
        """Let `seconds` [s] of simulated time pass."""

    def begin_phase(self, name: str) -> None:
        """Start a fresh `PhaseStats` record (the hold carries over)."""

    def hold(self, arm: str | None) -> None:
        """`arm` holds the object from now on (None: nobody)."""

    def set_airborne(self, airborne: bool) -> None:
        """Whether touching the table or floor counts as a support contact."""

    def stats(self) -> PhaseStats:
        """The statistics of the current phase so far."""

    def close(self) -> None:
        """Release the world (in-process: disconnect; ROS: nothing)."""


def create_floor(client) -> int:
    """A static plane z = 0 of W (the floor under the table), for the drop check."""
    shape = client.createCollisionShape(client.GEOM_PLANE)
    return client.createMultiBody(0.0, shape, -1, [0.0, 0.0, 0.0])


class SimWorldPort:
    """WorldPort on a `SimWorld` in this process: steps the physics itself, as fast as the
    machine goes, with a `StepMonitor` after every step."""

    def __init__(
        self, scene: Scene, arms: tuple[str, str], params: SimParams, obj: GraspObject
    ) -> None:
        self.world = SimWorld(scene, list(arms), params)
        try:
            floor = create_floor(self.world.client)
            body = self.world.set_object(obj)
            self.object_mass = body.mass
            self.monitor = StepMonitor(self.world, arms, floor)
        except BaseException:
            self.world.close()
            raise

    @property
    def time(self) -> float:
        return self.world.time

    def finger_force(self, arm: str) -> float:
        return self.world.unit(arm).gripper.finger_force

    def object_pose(self) -> np.ndarray:
        return self.world.object.pose()

    def arm_positions(self, arm: str) -> np.ndarray:
        return self.world.unit(arm).arm.arm_positions()

    def finger_positions(self, arm: str) -> np.ndarray:
        return self.world.unit(arm).gripper.positions()

    def palm_pose(self, arm: str) -> np.ndarray:
        return self.world.unit(arm).arm.palm_pose()

    def object_contacts(self, arm: str) -> list[str]:
        return self.world.object_contacts(arm)

    def object_on_table(self) -> bool:
        return self.world.object_on_table()

    def run(self, task: SimTask) -> object:
        """Start `task` and step the world until it is over; its outcome."""
        task.start(self.world)
        while True:
            finished = self.world.step()
            self.monitor.after_step()
            outcome = task.poll(self.world, finished)
            if outcome is not None:
                return outcome

    def move(self, arm: str, trajectory: Trajectory, guard_support: bool = False) -> MoveOutcome:
        guard = (lambda _world: bool(self.monitor.support_contacts())) if guard_support else None
        return self.run(TrajectoryTask(arm, trajectory, guard))

    def fingers(self, arm: str, q: np.ndarray | None = None) -> FingerOutcome:
        return self.run(FingerTask(arm, q))

    def release(self, arm: str, q_open: np.ndarray, free_time: float) -> FingerOutcome:
        return self.run(ReleaseTask(arm, q_open, free_time))

    def wait(self, seconds: float) -> None:
        task = WaitTask(seconds)
        task.start(self.world)
        if task.steps:
            self.run(task)

    def begin_phase(self, name: str) -> None:
        self.monitor.begin(name)

    def hold(self, arm: str | None) -> None:
        self.monitor.hold(arm)

    def set_airborne(self, airborne: bool) -> None:
        self.monitor.airborne = bool(airborne)

    def stats(self) -> PhaseStats:
        return self.monitor.current

    def close(self) -> None:
        self.world.close()


@dataclass(frozen=True)
class MotionRequest:
    """One motion to plan (module docstring). target: X_BG (4, 4) in the arm's base frame
    for goal "pose" and "cartesian", joint angles (n,) [rad] for "joints"."""

    arm: str
    goal: str
    target: np.ndarray
    state: WorldState
    hands: dict[str, HandState] = field(default_factory=dict)
    approach_distance: float = 0.0
    seeds: tuple[np.ndarray, ...] = ()
    segment: str = "cartesian"
    ignore: tuple[str, ...] = ()
    blind_to: tuple[str, ...] = ()
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    joint_step_scale: float = 1.0

    def validate(self) -> None:
        """HandoffError naming what is malformed."""
        if self.goal not in GOALS:
            raise HandoffError(f"motion goal must be one of {GOALS}, got {self.goal!r}")
        for name in ("velocity_scale", "acceleration_scale", "joint_step_scale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 < v <= 10):
                raise HandoffError(f"{name} must be in (0, 10], got {v}")


class MotionPort(Protocol):
    """Plans one `MotionRequest` (module docstring)."""

    def plan(self, request: MotionRequest) -> MotionResult:
        """The planned motion or why there is none (never raises for a bad goal)."""


class LocalMotion:
    """MotionPort on `MotionPlanner`s in this process (those of `hands`)."""

    def __init__(self, hands: HandModels) -> None:
        self.hands = hands

    def planner(self, request: MotionRequest) -> MotionPlanner:
        """The planner of the request's hands, scales and blind arms."""
        m = self.hands.planner.params
        params = replace(
            m,
            velocity_scale=min(1.0, m.velocity_scale * request.velocity_scale),
            acceleration_scale=min(1.0, m.acceleration_scale * request.acceleration_scale),
            approach_max_joint_step=m.approach_max_joint_step * request.joint_step_scale,
        )
        planner = self.hands.with_hands(request.hands, params)
        if request.blind_to:
            arms = {n: e for n, e in planner.arms.items() if n not in request.blind_to}
            planner = MotionPlanner(planner.scene, arms, planner.params)
        return planner

    def plan(self, request: MotionRequest) -> MotionResult:
        try:
            request.validate()
            planner = self.planner(request)
            if request.goal == "joints":
                return planner.plan_to_joints(request.arm, request.target, request.state)
            if request.goal == "cartesian":
                return planner.plan_cartesian(
                    request.arm,
                    request.target,
                    request.state,
                    segment=request.segment,
                    ignore=request.ignore,
                )
            seeds = []
            for q in request.seeds:
                with contextlib.suppress(HandoffError):  # a stale hint is a lost shortcut
                    seeds.append(planner.check_joints(request.arm, q, "IK hint"))
            return planner.plan_to_pose(
                request.arm, request.target, request.state, request.approach_distance, seeds
            )
        except HandoffError as exc:
            return MotionResult(False, RejectionCode.INVALID_GOAL, str(exc))
