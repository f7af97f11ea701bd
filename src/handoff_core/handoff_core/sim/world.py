"""The PyBullet world of a handoff scene: table, one or both arms, and the object.

Physics: gravity 9.81 m/s^2 along -z of W, a fixed step of `time_step` and PyBullet's
sequential-impulse solver with `solver_iterations` iterations. Defaults 1/480 s and 300:
with 1/240 s and 100 iterations the light finger links (10 g, URDF) let a squeezed
object push the finger joints up to 0.2 rad past their limits; with the defaults they
stay within 0.01 rad, at about 0.15 ms per step and arm. Each world has its own physics
client (`BulletClient`), headless (DIRECT) unless `gui` is set.

Friction: Bullet combines the coefficients of two touching bodies by multiplication, so
the per-body coefficients are chosen to give the wanted pair coefficients:
finger pads and arm links 1.0, the object `mu_object` (= the gripper's friction, the
pad-object pair), the table `mu_table / mu_object` (the table-object pair is `mu_table`).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from handoff_core.arm import load_arm
from handoff_core.errors import SceneError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.objects import GraspObject
from handoff_core.scene import Scene
from handoff_core.sim.bodies import DEFAULT_DENSITY, ObjectBody, create_table
from handoff_core.sim.executor import DEFAULT_TOLERANCE, TrajectoryExecutor
from handoff_core.sim.gripper import GripperController, GripperParams
from handoff_core.sim.quiet import silenced_fds
from handoff_core.sim.robot import SimArm

with silenced_fds():  # the banner PyBullet prints on import
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

GRAVITY = 9.81


@dataclass(frozen=True)
class SimParams:
    """Physics and contact settings of a simulated world (SI units)."""

    time_step: float = 1.0 / 480.0
    solver_iterations: int = 300
    gui: bool = False
    density: float = DEFAULT_DENSITY
    mu_object: float | None = None  # pad-object friction; None: the gripper yaml's `friction`
    mu_table: float = 0.5  # table-object friction (ESTIMATE: cardboard/wood on wood)
    finger_force: float | None = None  # per-finger force limit [N]; None: rated / n_fingers
    tracking_tolerance: float = DEFAULT_TOLERANCE
    gripper: GripperParams = field(default_factory=GripperParams)

    def validate(self) -> None:
        """SceneError when a setting is out of its physical range."""
        if not 1e-4 <= self.time_step <= 1.0 / 240.0 + 1e-12:
            raise SceneError(f"time_step must be in [1e-4, 1/240] s, got {self.time_step}")
        if self.solver_iterations < 1:
            raise SceneError(f"solver_iterations must be >= 1, got {self.solver_iterations}")
        for name in ("density", "mu_table", "tracking_tolerance"):
            if not getattr(self, name) > 0:
                raise SceneError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.mu_object is not None and not self.mu_object > 0:
            raise SceneError(f"mu_object must be > 0, got {self.mu_object}")
        if self.finger_force is not None and not self.finger_force > 0:
            raise SceneError(f"finger_force must be > 0 N, got {self.finger_force}")


def acceleration_limits(robot_yaml: Path, joint_names: list[str]) -> np.ndarray | None:
    """Joint acceleration limits [rad/s^2] from the robot description, if it gives them."""
    try:
        doc = yaml.safe_load(Path(robot_yaml).read_text())
        by_name = {j["name"]: float(j["acceleration"]) for j in doc["joints"]}
        return np.array([by_name[n] for n in joint_names])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None


@dataclass
class ArmUnit:
    """One simulated arm with its trajectory executor and gripper controller."""

    arm: SimArm
    executor: TrajectoryExecutor
    gripper: GripperController
    model: GripperModel
    home: np.ndarray


class SimWorld:
    """Table, arms and object of `scene` in one PyBullet client."""

    def __init__(
        self, scene: Scene, arms: list[str] | None = None, params: SimParams | None = None
    ):
        self.scene = scene
        self.params = params or SimParams()
        self.params.validate()
        names = list(scene.arms) if arms is None else list(arms)
        for n in names:
            scene.arm(n)
        with silenced_fds():
            self.client = BulletClient(
                connection_mode=pybullet.GUI if self.params.gui else pybullet.DIRECT
            )
        c = self.client
        c.setGravity(0.0, 0.0, -GRAVITY)
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.params.time_step, numSolverIterations=self.params.solver_iterations
        )
        self.time = 0.0
        self.units: dict[str, ArmUnit] = {}
        mu_object = None
        for name in names:
            placement = scene.arm(name)
            model = load_gripper(placement.gripper)
            mu_object = model.friction if mu_object is None else mu_object
            kin = load_arm(placement.urdf, model.palm_link)
            arm = SimArm(
                c,
                name,
                str(placement.urdf),
                placement.X_WB,
                model,
                kin.joint_names,
                acceleration_limits(placement.robot, kin.joint_names),
            )
            rated = model.grip_force / len(model.fingers)
            force = self.params.finger_force or rated
            unit = ArmUnit(
                arm,
                TrajectoryExecutor(arm, self.params.tracking_tolerance),
                GripperController(arm, model, force, self.params.gripper),
                model,
                np.asarray(placement.home, dtype=float),
            )
            arm.reset(unit.home, model.q_open)
            self.units[name] = unit
        self.mu_object = self.params.mu_object or (mu_object if mu_object is not None else 0.5)
        self.table = create_table(
            c, scene.table.size, scene.table.X_WT, self.params.mu_table / self.mu_object
        )
        self.object: ObjectBody | None = None
        self._object_shapes: dict = {}

    # ------------------------------------------------------------------ scene
    def unit(self, name: str) -> ArmUnit:
        """The named arm, or SceneError listing the simulated arms."""
        if name not in self.units:
            raise SceneError(f"no simulated arm {name!r}; arms: {sorted(self.units)}")
        return self.units[name]

    def set_object(
        self, obj: GraspObject | None, X_WO: np.ndarray | None = None
    ) -> ObjectBody | None:
        """Replace the object (None: no object); default pose: resting on the table."""
        if self.object is not None:
            self.object.remove()
            self.object = None
        if obj is None:
            return None
        if X_WO is None:
            X_WO = self.scene.object_pose_on_table(obj.vertices)
        self.object = ObjectBody(
            self.client,
            obj,
            X_WO,
            self.params.density,
            self.mu_object,
            shapes=self._object_shapes,
        )
        return self.object

    def reset_arms(self) -> None:
        """Arms at home (at rest), fingers open, trajectories cancelled."""
        for unit in self.units.values():
            unit.executor.cancel()
            unit.arm.reset(unit.home, unit.model.q_open)
            unit.gripper.open()

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> list[tuple[str, object]]:
        """Advance n physics steps; returns (arm, ExecutionReport) of finished trajectories."""
        dt = self.params.time_step
        finished = []
        for _ in range(n):
            for unit in self.units.values():
                unit.gripper.step(dt)
            self.client.stepSimulation()
            self.time += dt
            for name, unit in self.units.items():
                report = unit.executor.step(dt)
                if report is not None:
                    finished.append((name, report))
        return finished

    def run(self, seconds: float) -> list[tuple[str, object]]:
        """Advance `seconds` [s] of simulated time."""
        return self.step(max(1, math.ceil(seconds / self.params.time_step - 1e-9)))

    def object_contacts(self, name: str) -> list[str]:
        """Gripper links of arm `name` touching the object (one entry per link)."""
        if self.object is None:
            return []
        links = {
            link for link, _ in self.unit(name).arm.contacts_with(self.object.id, gripper_only=True)
        }
        return sorted(links)

    def object_on_table(self) -> bool:
        """The object touches the table."""
        return self.object is not None and bool(
            self.client.getContactPoints(self.table, self.object.id)
        )

    def close(self) -> None:
        """Disconnect the physics client."""
        with contextlib.suppress(pybullet.error):
            self.client.disconnect()
