"""A grasp tried in physics before it is offered: a floating hand closes on the object.

The planners' closing (`closing.FingerCloser`) and their force model (`gws`,
`weight_load`) let every contact push as hard as it must; the simulated hand does not.
Each under-actuated finger pushes with its motor's force wherever it stopped, so a
finger that stopped on the top of a box presses it down against the fingers that squeeze
its sides, and the box stays on the table while the hand rises (evaluation: "the object
was not lifted: it rose 0.0 cm", HANDER_GRASP_FAILED). `GraspTrial` asks the simulator
of the executive (`sim.world`: the same time step, solver, friction, density, finger
force and `GripperController`) instead, with the hand alone:

1. the hand's URDF (written from its description, `robot_description`) is held in
   space by a fixed constraint at X_WG = X_WO X_OG, the fingers at the pre-grasp;
2. the object is at X_WO, either resting on a table top under it (`support="table"`,
   the hander at the pick) or pinned where it is (`support="pinned"`, the receiver
   taking it from the hander, whose hand is not simulated);
3. the fingers close with the per-finger force until they stall (as the executive's);
4. "table": the hand rises `lift_height` [m] in `lift_time` [s] (the executive's lift,
   shortened), the table staying; "pinned": the pin is removed;
5. the object hangs in the hand for `hold_time` [s]; the grasp holds if the object still
   touches the hand, rose with it by at least `min_lift_fraction` of the lift
   (`ExecutionParams.min_lift_fraction`) and moved less than `max_slip` [m] in the palm
   frame G from the end of the closing (`ExecutionParams.drop_distance`).

Every trial runs in a simulator of its own, so its outcome does not depend on the trials
before it. Frames: W world (z up), O object, G palm. Lengths in metres,
angles in radians.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from handoff_core.errors import SceneError
from handoff_core.grasp_search import Rejection
from handoff_core.gripper import GripperModel
from handoff_core.objects import GraspObject
from handoff_core.results import GraspResult, RejectionCode
from handoff_core.robot_description import gripper_urdf_text
from handoff_core.sim.bodies import ObjectBody, create_table
from handoff_core.sim.gripper import HOLDING, GripperController
from handoff_core.sim.quiet import silenced_fds
from handoff_core.sim.world import GRAVITY, SimParams
from handoff_core.transforms import invert_pose, make_pose, matrix_to_quat, quat_to_matrix

with silenced_fds():  # the banner PyBullet prints on import
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

SUPPORTS = ("table", "pinned")
"""What holds the object while the fingers close (module docstring, step 2)."""
TABLE_THICKNESS = 0.05
"""m: the trial's table slab under the object."""


@dataclass(frozen=True)
class GraspTrialParams:
    """Timing [s] and pass marks of a trial (module docstring): the object rests for
    `settle_time` before the fingers close; the hand lifts `lift_height` [m] in
    `lift_time`; the object hangs for `hold_time`; it must rise `min_lift_fraction` of the
    lift and move less than `max_slip` [m] in the hand."""

    settle_time: float = 0.05
    lift_height: float = 0.05
    lift_time: float = 0.5
    hold_time: float = 0.3
    min_lift_fraction: float = 0.5
    max_slip: float = 0.05
    sim: SimParams = field(default_factory=SimParams)

    def validate(self) -> None:
        """SceneError when a setting is out of its range."""
        for name in ("lift_height", "lift_time", "hold_time", "max_slip"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SceneError(f"grasp trial {name} must be > 0, got {value}")
        if not (math.isfinite(self.settle_time) and self.settle_time >= 0):
            raise SceneError(f"grasp trial settle_time must be >= 0, got {self.settle_time}")
        if not 0 < self.min_lift_fraction <= 1:
            raise SceneError(
                f"grasp trial min_lift_fraction must be in (0, 1], got {self.min_lift_fraction}"
            )
        self.sim.validate()


@dataclass(frozen=True)
class GraspTrialOutcome:
    """held: the grasp passed; lift [m]: how far the object rose ("table"; 0 pinned);
    slip [m]: how far it moved in G from the end of the closing; contact_links: the
    hand's links touching it at the end; q_closed: the finger joints [rad] where they
    stalled; message: a sentence for people."""

    held: bool
    lift: float
    slip: float
    contact_links: tuple[str, ...]
    q_closed: np.ndarray
    message: str


class _FloatingHand:
    """The gripper's URDF as a free body held by a fixed constraint (what
    `GripperController` drives): `move` sets where the constraint pulls its palm."""

    HOLD_FORCE = 2000.0
    """N: the constraint's force limit, far above any finger's."""

    def __init__(self, client, gripper: GripperModel, urdf_text: str) -> None:
        """`urdf_text`: the gripper's URDF alone (`robot_description.gripper_urdf_text`)."""
        self.client = client
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{gripper.name}.urdf"
            path.write_text(urdf_text)
            self.id = client.loadURDF(str(path), flags=client.URDF_USE_INERTIA_FROM_FILE)
        self.joint_index: dict[str, int] = {}
        self.link_names = {-1: gripper.palm_link}
        for j in range(client.getNumJoints(self.id)):
            info = client.getJointInfo(self.id, j)
            self.link_names[j] = info[12].decode()
            if info[2] in (client.JOINT_REVOLUTE, client.JOINT_PRISMATIC):
                self.joint_index[info[1].decode()] = j
        missing = [n for n in gripper.joint_names if n not in self.joint_index]
        if missing:
            raise SceneError(f"gripper {gripper.name}: its URDF lacks the joints {missing}")
        self.finger_indices = [self.joint_index[n] for n in gripper.joint_names]
        for j in range(-1, client.getNumJoints(self.id)):
            client.changeDynamics(self.id, j, lateralFriction=1.0)  # as `SimArm`'s links
        # PyBullet places a base by its inertial frame I, not by its link frame G.
        info = client.getDynamicsInfo(self.id, -1)
        self._X_GI = make_pose(quat_to_matrix(np.asarray(info[4])), np.asarray(info[3]))
        self._X_IG = invert_pose(self._X_GI)
        self.constraint = client.createConstraint(
            self.id, -1, -1, -1, client.JOINT_FIXED, [0, 0, 0],
            self._X_IG[:3, 3].tolist(), [0, 0, 0],
            matrix_to_quat(self._X_IG[:3, :3]).tolist(),
        )  # fmt: skip
        client.changeConstraint(self.constraint, maxForce=self.HOLD_FORCE)

    def place(self, X_WG: np.ndarray, q: np.ndarray) -> None:
        """Teleport the palm to X_WG (held there) and the fingers to q [rad], at rest."""
        X_WI = X_WG @ self._X_GI
        self.client.resetBasePositionAndOrientation(
            self.id, X_WI[:3, 3].tolist(), matrix_to_quat(X_WI[:3, :3]).tolist()
        )
        self.client.resetBaseVelocity(self.id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for j, v in zip(self.finger_indices, q, strict=True):
            self.client.resetJointState(self.id, j, float(v))
        self.move(X_WG)

    def move(self, X_WG: np.ndarray) -> None:
        """Pull the palm towards X_WG."""
        self.client.changeConstraint(
            self.constraint,
            jointChildPivot=X_WG[:3, 3].tolist(),
            jointChildFrameOrientation=matrix_to_quat(X_WG[:3, :3]).tolist(),
            maxForce=self.HOLD_FORCE,
        )

    def palm_pose(self) -> np.ndarray:
        """X_WG (4, 4) now."""
        p, q = self.client.getBasePositionAndOrientation(self.id)
        return make_pose(quat_to_matrix(np.asarray(q)), np.asarray(p)) @ self._X_IG


class GraspTrial:
    """Grasp trials of a floating `gripper` on `obj`; `run` tries one grasp.

    Each `run` builds its own PyBullet client (a few milliseconds) and frees it at the
    end, so a trial's outcome depends on its arguments alone: the same grasp gives the
    same outcome whatever was tried before it. A trial costs about a second and a half
    of simulated time (closing, lift, hold).
    """

    def __init__(
        self, gripper: GripperModel, obj: GraspObject, params: GraspTrialParams | None = None
    ) -> None:
        self.params = params or GraspTrialParams()
        self.params.validate()
        self.gripper, self.obj = gripper, obj
        sim = self.params.sim
        self.finger_force = sim.finger_force or gripper.grip_force / len(gripper.fingers)
        self.mu_object = sim.mu_object or gripper.friction
        extent = float(np.ptp(obj.vertices, axis=0).max())
        self._table_size = np.array([4 * extent + 0.5, 4 * extent + 0.5, TABLE_THICKNESS])
        self._urdf_text = gripper_urdf_text(gripper)  # once: every trial loads the same hand
        self.client = None

    def _build(self, X_WO: np.ndarray, table: bool) -> None:
        """A fresh client with the hand, the object at X_WO and (`table`) a table top
        under the object's lowest point."""
        sim = self.params.sim
        with silenced_fds():
            self.client = c = BulletClient(connection_mode=pybullet.DIRECT)
        c.setGravity(0.0, 0.0, -GRAVITY)
        c.setPhysicsEngineParameter(
            fixedTimeStep=sim.time_step, numSolverIterations=sim.solver_iterations
        )
        self.hand = _FloatingHand(c, self.gripper, self._urdf_text)
        self.controller = GripperController(self.hand, self.gripper, self.finger_force, sim.gripper)
        self.body = ObjectBody(c, self.obj, X_WO, sim.density, self.mu_object)
        if table:
            low = float((X_WO[:3, :3] @ self.obj.vertices.T)[2].min() + X_WO[2, 3])
            centre = np.array([X_WO[0, 3], X_WO[1, 3], low - TABLE_THICKNESS / 2])
            X_WT = make_pose(np.eye(3), centre)
            create_table(c, self._table_size, X_WT, sim.mu_table / self.mu_object)

    def _step(self, seconds: float) -> None:
        dt = self.params.sim.time_step
        for _ in range(max(1, math.ceil(seconds / dt - 1e-9))):
            self.controller.step(dt)
            self.client.stepSimulation()

    def contact_links(self) -> tuple[str, ...]:
        """The hand's links touching the object now."""
        points = self.client.getContactPoints(self.hand.id, self.body.id)
        return tuple(sorted({self.hand.link_names[p[3]] for p in points}))

    def run(
        self,
        X_WO: np.ndarray,
        X_OG: np.ndarray,
        q_pre: np.ndarray,
        support: str = "table",
        finger_force: float | None = None,
    ) -> GraspTrialOutcome:
        """Close the hand at X_WG = X_WO X_OG from `q_pre` [rad] on the object at X_WO
        (4, 4) held by `support` (`SUPPORTS`), then lift or unpin it (module docstring).
        `finger_force` [N]: per finger (None: the simulator's)."""
        if support not in SUPPORTS:
            raise SceneError(f"grasp trial support must be one of {SUPPORTS}, got {support!r}")
        X_WO = np.asarray(X_WO, dtype=float)
        X_WG = X_WO @ np.asarray(X_OG, dtype=float)
        self._build(X_WO, table=support == "table")
        try:
            return self._run(X_WG, np.asarray(q_pre, dtype=float), support, finger_force)
        finally:
            self.close()

    def _run(self, X_WG, q_pre, support, finger_force) -> GraspTrialOutcome:
        c, p = self.client, self.params
        self.hand.place(X_WG, q_pre)
        pin = None
        if support == "pinned":
            position, orientation = c.getBasePositionAndOrientation(self.body.id)
            pin = c.createConstraint(
                self.body.id, -1, -1, -1, c.JOINT_FIXED, [0, 0, 0], [0, 0, 0], position,
                childFrameOrientation=orientation,
            )  # fmt: skip
            c.changeConstraint(pin, maxForce=1e4)
        self.controller.shape(q_pre)
        if p.settle_time > 0:
            self._step(p.settle_time)
        self.controller.close(finger_force)
        limit, t = p.sim.gripper.close_timeout + 1.0, 0.0
        while self.controller.state != HOLDING and t < limit:
            self._step(p.sim.gripper.stall_time)
            t += p.sim.gripper.stall_time
        q_closed = self.controller.positions()
        touching = self.contact_links()
        X_WO_start = self.body.pose()
        X_GO_start = invert_pose(self.hand.palm_pose()) @ X_WO_start
        if pin is not None:
            c.removeConstraint(pin)
        else:
            dt = p.sim.time_step
            n = max(1, math.ceil(p.lift_time / dt - 1e-9))
            for i in range(1, n + 1):
                f = i / n
                X_up = X_WG.copy()
                X_up[2, 3] += p.lift_height * (3 * f * f - 2 * f * f * f)  # smooth start, stop
                self.hand.move(X_up)
                self._step(dt)
        self._step(p.hold_time)
        X_WO_end = self.body.pose()
        X_GO_end = invert_pose(self.hand.palm_pose()) @ X_WO_end
        lift = float(X_WO_end[2, 3] - X_WO_start[2, 3]) if pin is None else 0.0
        slip = float(np.linalg.norm(X_GO_end[:3, 3] - X_GO_start[:3, 3]))
        links = self.contact_links()
        if not touching:
            held, why = False, "the fingers closed without touching the object"
        elif not links:
            held, why = False, "the object fell out of the hand"
        elif pin is None and lift < p.min_lift_fraction * p.lift_height:
            held = False
            why = f"the object rose {100 * lift:.1f} cm of the hand's {100 * p.lift_height:.0f} cm"
        elif slip > p.max_slip:
            held, why = False, f"the object slid {100 * slip:.1f} cm in the hand"
        else:
            held, why = True, f"held: the object slid {100 * slip:.1f} cm in the hand"
        return GraspTrialOutcome(held, lift, slip, links, q_closed, why)

    def close(self) -> None:
        """Free the client of an interrupted trial (`run` frees its own)."""
        if self.client is not None:
            self.client.disconnect()
            self.client = None


def trial_check(
    gripper: GripperModel,
    obj: GraspObject,
    density: float,
    X_WO: np.ndarray,
    support: str,
    tally: dict[str, float],
) -> Callable[[GraspResult], Rejection | None]:
    """A `close_and_score` trial (the planners' `physics_trial`): DROPS_IN_SIMULATION when
    a `GraspTrial` of `gripper` on `obj`, filled at `density` [kg/m^3], run at X_WO with
    `support`, lets the object go. `tally` counts the trials ("physics_trials",
    "physics_dropped") and their wall time ("physics_trial" [s])."""
    trial = GraspTrial(gripper, obj, GraspTrialParams(sim=SimParams(density=density)))

    def check(grasp: GraspResult) -> Rejection | None:
        t = time.perf_counter()
        q_pre = trial.gripper.joint_positions(grasp.amplitudes)
        out = trial.run(X_WO, grasp.X_OG, q_pre, support)
        tally["physics_trial"] = tally.get("physics_trial", 0.0) + time.perf_counter() - t
        tally["physics_trials"] = tally.get("physics_trials", 0) + 1
        if out.held:
            return None
        tally["physics_dropped"] = tally.get("physics_dropped", 0) + 1
        return Rejection(RejectionCode.DROPS_IN_SIMULATION, f"in simulation {out.message}")

    return check
