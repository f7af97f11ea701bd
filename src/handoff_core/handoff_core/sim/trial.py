"""The grasp trial: plan hander grasps, then approach, close, lift, shake and check in PyBullet.

Frames: W world, B the arm's base, O the object, G the palm at the grasp, P the palm at
the pre-grasp (X_BP = X_BG Tz(-d), d = `pre_grasp_distance`), U the palm raised by the
lift. Stages (simulated time; every arm motion is planned by the motion stack,
`handoff_core.motion.MotionPlanner`, and run by the arm's position motors along the very
curve the planner checked; nothing is teleported after the start):

1. settle: the object rests on the table for `settle_time`; its settled pose X_WO is what
   the hander planner (Algorithm 1 steps 1-2, `HanderPlanner`) plans for;
2. the grasp of the requested rank gives the palm pose X_BG = X_BO X_OG, the pre-grasp
   finger posture (its eigengrasp amplitudes) and the IK solution q_grasp;
3. transfer: fingers in the approach posture (`approach_posture`: as open as the table
   and the object allow), `MotionPlanner.plan_ranked_grasps` for that one grasp with the
   hand modelled in that posture (IK of X_BP seeded with q_grasp, OMPL around the table,
   the object at its settled pose and the other arm, TOPP-RA, dense check) and the arm
   runs the plan's transit segment;
   when the pre-grasp or the approach from it collides or has no IK (CLOSER_PRE_GRASP
   codes), from half, then a quarter of that distance;
4. approach: the plan's straight approach segment from X_BP to X_BG, at a mean palm
   speed of at most `motion.approach_speed`;
5. close: the fingers take the planned pre-grasp posture, then every finger closes
   until it stalls (`GripperController`, motor force limits only);
6. lift: `MotionPlanner.plan_cartesian` straight up by `lift_height` to X_BU at a mean
   palm speed of at most `lift_speed`, with the object in the hand (no obstacle of the
   arm) and the hand modelled with its measured, closed fingers; OMPL to X_BU when the
   straight line has no continuous IK (e.g. near a wrist singularity);
7. hold `hold_time` while shaking: joints 1, 4 and 6 swing by q_j(t) = q_j + A (1 - cos
   2 pi f t) / 2 (A = `shake_amplitude`, f = `shake_frequency`), within the arm's speed
   and acceleration limits at the defaults (0.5 rad/s, 3.2 rad/s^2); a test excitation,
   not a planned motion;
8. check: success when the object is still in the hand, i.e. it touches a gripper link,
   not the table, and is at least `min_lift_fraction` of the lift above its rest height.

No motion plan, or a transfer or approach that ends more than `blocked_tolerance` [rad]
from its goal (the arm is blocked, e.g. by the table), ends the trial. The object is held
by contact forces and friction alone; no constraint joins it to the hand.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from handoff_core.errors import PlanningError, TrajectoryError
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.motion import MotionParams, MotionPlanner, MotionResult, Trajectory
from handoff_core.motion.approach import pre_grasp_pose
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode, pose_to_dict
from handoff_core.scene import DEFAULT_SCENE, load_scene
from handoff_core.sim.executor import ExecutionReport
from handoff_core.sim.world import ArmUnit, SimParams, SimWorld
from handoff_core.transforms import angle_between, invert_pose


@dataclass(frozen=True)
class TrialParams:
    """Tunables of the trial (m, s, rad; `validate()` checks the ranges)."""

    rank: int = 1
    """Rank of the hander grasp to try (1 = best)."""
    seed: int = 0
    """Seed of the hander planner and of the motion planner."""
    n_hander: int = HanderParams().n_iterations
    """Annealing iterations n_h of the hander planner."""
    scene: str = DEFAULT_SCENE
    """Scene file (config-relative)."""
    arm: str = "hander"
    """Scene arm that grasps."""
    settle_time: float = 0.5
    """Time the object rests on the table before planning, and after the shake [s]."""
    pre_grasp_distance: float = 0.08
    """Distance d of the pre-grasp back along the palm's approach axis [m]."""
    lift_height: float = 0.10
    """Height of the lift [m]."""
    lift_speed: float = 0.05
    """Cap on the lift's mean palm speed [m/s]."""
    hold_time: float = 2.0
    """Duration of the shake [s]."""
    shake_amplitude: float = 0.16
    """Swing A of joints 1, 4 and 6 during the shake [rad]."""
    shake_frequency: float = 1.0
    """Frequency f of the shake [Hz]."""
    min_lift_fraction: float = 0.5
    """Fraction of the lift the object must keep for a success [-]."""
    blocked_tolerance: float = 0.05
    """Final tracking error of a transfer or approach that counts as blocked [rad]."""
    sim: SimParams = field(default_factory=SimParams)
    """Physics settings."""
    motion: MotionParams = field(default_factory=lambda: MotionParams(approach_speed=0.04))
    """Motion planner settings (its seed is replaced by `seed`); approach_speed caps the
    approach's mean palm speed [m/s]."""

    def validate(self) -> None:
        """PlanningError naming the first parameter out of range."""
        if self.rank < 1:
            raise PlanningError(f"rank must be >= 1, got {self.rank}")
        for name in ("pre_grasp_distance", "lift_height", "lift_speed"):
            if not getattr(self, name) > 0:
                raise PlanningError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("settle_time", "hold_time", "shake_amplitude", "shake_frequency"):
            if not getattr(self, name) >= 0:
                raise PlanningError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.min_lift_fraction <= 1:
            raise PlanningError(
                f"min_lift_fraction must be in (0, 1], got {self.min_lift_fraction}"
            )
        self.sim.validate()
        self.motion.validate()


@dataclass
class TrialResult:
    """What happened in one trial; `reason` says why it failed (empty on success);
    `motions`: per planned motion ("transfer", "lift") the planner's code name and text."""

    object: str
    seed: int
    rank: int
    success: bool = False
    reason: str = ""
    stage: str = "setup"
    object_mass: float = float("nan")
    friction_pad_object: float = float("nan")
    friction_table_object: float = float("nan")
    finger_force: float = float("nan")
    planned: dict = field(default_factory=dict)
    fingers_planned: list[float] = field(default_factory=list)
    fingers_closed: list[float] = field(default_factory=list)
    contacts_closed: list[str] = field(default_factory=list)
    contacts_final: list[str] = field(default_factory=list)
    normal_force_closed: float = float("nan")
    normal_force_final: float = float("nan")
    approach_opening: list[float] = field(default_factory=list)
    motions: dict = field(default_factory=dict)
    lift_straight: bool = True
    approach_displacement: float = float("nan")
    lift_achieved: float = float("nan")
    slip: float = float("nan")
    slip_angle: float = float("nan")
    arm_table_contact: list[str] = field(default_factory=list)
    executions: dict = field(default_factory=dict)
    sim_time: float = 0.0
    timing: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (m, kg, N, rad, s)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
        return out


CLOSER_PRE_GRASP = (
    RejectionCode.GOAL_COLLISION,
    RejectionCode.APPROACH_COLLISION,
    RejectionCode.APPROACH_IK,
    RejectionCode.NO_IK,
)
"""A grasp motion failing for these reasons (the pre-grasp or the approach from it
collides, e.g. with the table under a low grasp; the pre-grasp is out of the arm's reach
or the straight approach from it has no IK, e.g. a grasp near the edge of the workspace)
is planned again from half as far. The grasp pose itself was IK-feasible in the plan
(§3.2.2), so a nearer pre-grasp often is too."""
CLOSER_FRACTIONS = (1.0, 0.5, 0.25)
"""The pre-grasp distances tried, as fractions of the one asked for."""


def plan_from_closer(
    plan: Callable[[float], MotionResult], distance: float
) -> tuple[MotionResult, float]:
    """`plan(d)` at d = `distance` [m], then at each nearer `CLOSER_FRACTIONS` of it
    while it fails for a `CLOSER_PRE_GRASP` reason; the last result and its d."""
    for fraction in CLOSER_FRACTIONS:
        d = fraction * distance
        result = plan(d)
        if result.code not in CLOSER_PRE_GRASP:
            break
    return result, d


class TrialFailedError(Exception):
    """Ends a trial early with a reason."""


def shake_trajectory(
    q0: np.ndarray,
    joint_names: list[str],
    joints: list[int],
    amplitude: float,
    frequency: float,
    duration: float,
) -> Trajectory:
    """q_j(t) = q0_j + A (1 - cos 2 pi f t) / 2 on `joints` (alternating sign), for `duration` s."""
    t = np.linspace(0.0, duration, max(2, math.ceil(duration * 100) + 1))
    w = 2 * math.pi * frequency
    q = np.repeat(q0[None, :], len(t), axis=0)
    v = np.zeros_like(q)
    for k, j in enumerate(joints):
        sign = 1.0 if k % 2 == 0 else -1.0
        q[:, j] += sign * amplitude * (1 - np.cos(w * t)) / 2
        v[:, j] = sign * amplitude * w * np.sin(w * t) / 2
    return Trajectory(list(joint_names), t, q, v)


def approach_posture(
    gripper,
    obj,
    X_OG_path: list[np.ndarray],
    q_shape: np.ndarray,
    X_WO: np.ndarray,
    table_top: float,
    clearance: float = 0.005,
    samples: int = 9,
) -> np.ndarray:
    """Per-finger blends alpha_f in [0, 1]: approach posture q_open + alpha_f (q_shape - q_open).

    For each finger (its links move with its joints only) the most open blend (smallest of
    0, 0.1, ..., 1) whose surface samples stay `clearance` [m] above the table top (z in
    W [m]) and `clearance` / 5 off the object at `samples` poses on the straight approach
    from X_OG_path[0] to X_OG_path[1] (poses of G in O; the last one excepted, there the
    fingers close). Open fingers reach further out and may hit the table; pre-shaped ones
    may sweep through the object. Falls back to the most open blend that clears the
    table, then to 1 (the planned pre-grasp posture).
    """
    X0, X1 = X_OG_path
    poses = []
    for s in np.linspace(0.0, 1.0, samples):
        X = X1.copy()
        X[:3, 3] = (1 - s) * X0[:3, 3] + s * X1[:3, 3]
        poses.append(X)
    alphas = np.ones(len(gripper.fingers))
    for f, finger in enumerate(gripper.fingers):
        table_only = None
        for alpha in np.linspace(0.0, 1.0, 11):
            q = gripper.q_open + alpha * (q_shape - gripper.q_open)
            p_G = np.concatenate(
                [gripper.link_surface_points(q, link) for link in finger.link_names]
            )
            hits_table = hits_object = False
            for k, X_OG in enumerate(poses):
                p_O = p_G @ X_OG[:3, :3].T + X_OG[:3, 3]
                z_W = (p_O @ X_WO[:3, :3].T + X_WO[:3, 3])[:, 2]
                hits_table |= bool(np.min(z_W) < table_top + clearance)
                if k < len(poses) - 1:
                    d = obj.closest_points(p_O).distances
                    hits_object |= bool(np.min(d) < clearance / 5)
            if not hits_table and not hits_object:
                alphas[f] = alpha
                break
            if not hits_table and table_only is None:
                table_only = alpha
        else:
            alphas[f] = 1.0 if table_only is None else table_only
    return alphas


def blend_posture(gripper, alphas: np.ndarray, q_shape: np.ndarray) -> np.ndarray:
    """Finger joint angles (nj,) [rad]: finger f at q_open + alphas[f] (q_shape - q_open)."""
    q = gripper.q_open.copy()
    for f, finger in enumerate(gripper.fingers):
        j = finger.joint_indices
        q[j] = gripper.q_open[j] + alphas[f] * (q_shape[j] - gripper.q_open[j])
    return q


class GraspTrial:
    """One trial of one object; build, then `run()` once."""

    def __init__(self, object_spec: str, params: TrialParams | None = None):
        self.params = params or TrialParams()
        self.params.validate()
        self.object_spec = object_spec
        self.result = TrialResult(
            object=str(object_spec), seed=self.params.seed, rank=self.params.rank
        )

    # ------------------------------------------------------------------ helpers
    def _motion(self, stage: str, result: MotionResult) -> Trajectory:
        """The planned trajectory, its outcome recorded under `stage`; no plan ends the trial."""
        self.result.motions[stage] = {"code": result.code.name, "message": result.message}
        if not result.success:
            raise TrialFailedError(f"no {stage} motion ({result.code.name}): {result.message}")
        return result.trajectory

    def _execute(
        self, world: SimWorld, unit: ArmUnit, traj: Trajectory, stage: str
    ) -> ExecutionReport:
        try:
            plan = unit.executor.prepare(traj)
        except TrajectoryError as exc:  # e.g. the arm is away from the start: blocked?
            raise TrialFailedError(f"the {stage} motion cannot start: {exc}") from None
        unit.executor.start(plan)
        while True:
            for name, report in world.step():
                if name == unit.arm.name:
                    self.result.executions[stage] = {
                        "success": report.success,
                        "final_error": report.final_error,
                        "max_error": report.max_error,
                        "duration": report.duration,
                    }
                    self._check_table(world, unit, stage)
                    blocked = report.final_error > self.params.blocked_tolerance
                    if blocked and stage in ("transfer", "approach"):
                        raise TrialFailedError(
                            f"the arm did not complete the {stage}: {report.message}"
                        )
                    return report
            self._check_table(world, unit, stage)

    def _check_table(self, world: SimWorld, unit: ArmUnit, stage: str) -> None:
        touching = {link for link, _ in unit.arm.contacts_with(world.table)}
        for link in sorted(touching):
            entry = f"{stage}:{link}"
            if entry not in self.result.arm_table_contact:
                self.result.arm_table_contact.append(entry)

    @staticmethod
    def _normal_force(world: SimWorld, unit: ArmUnit) -> float:
        """Sum of the gripper-object contact normal forces [N] (finger squeeze, palm push)."""
        return float(sum(f for _, f in unit.arm.contacts_with(world.object.id, gripper_only=True)))

    def _wait(self, world: SimWorld, seconds: float) -> None:
        world.run(seconds)

    # ------------------------------------------------------------------ the trial
    def run(self) -> TrialResult:
        """Run the trial; never raises for a failed grasp (see `result.reason`)."""
        p, r = self.params, self.result
        t0 = time.perf_counter()
        scene = load_scene(p.scene)
        obj = load_object(self.object_spec)
        r.object = obj.name
        world = SimWorld(scene, [p.arm], p.sim)
        try:
            unit = world.unit(p.arm)
            body = world.set_object(obj)
            r.object_mass = body.mass
            r.friction_pad_object = world.mu_object
            r.friction_table_object = p.sim.mu_table
            r.finger_force = unit.gripper.finger_force
            try:
                self._run(world, unit, scene, obj, t0)
            except TrialFailedError as exc:
                r.reason = str(exc)
            r.sim_time = world.time
        finally:
            world.close()
        r.timing["total"] = time.perf_counter() - t0
        return r

    def _run(self, world: SimWorld, unit: ArmUnit, scene, obj, t0: float) -> None:
        p, r = self.params, self.result
        r.stage = "settle"
        self._wait(world, p.settle_time)
        X_WO_rest = world.object.pose()
        X_WB = unit.arm.X_WB
        r.stage = "plan"
        planner = HanderPlanner.from_scene(scene, p.arm)
        t_plan = time.perf_counter()
        try:
            plan = planner.plan(
                obj,
                invert_pose(X_WB) @ X_WO_rest,
                HanderParams(n_iterations=p.n_hander, seed=p.seed),
            )
        except PlanningError as exc:
            raise TrialFailedError(f"planning failed: {exc}") from None
        r.timing["plan"] = time.perf_counter() - t_plan
        if len(plan.grasps) < p.rank:
            raise TrialFailedError(
                f"the planner returned {len(plan.grasps)} grasps, no rank {p.rank}"
            )
        grasp = plan.grasps[p.rank - 1].hander
        if grasp.q_arm is None:
            raise TrialFailedError("the planned grasp has no IK solution")
        r.planned = {
            "X_OG": pose_to_dict(grasp.X_OG),
            "epsilon": grasp.epsilon,
            "volume": grasp.volume,
            "quality": grasp.quality,
            "contacts": len(grasp.contacts),
        }
        r.fingers_planned = [float(v) for v in grasp.q_fingers]
        X_WG = X_WO_rest @ grasp.X_OG
        hull = planner.gripper.convex_hull_points(grasp.q_fingers) @ X_WG[:3, :3].T + X_WG[:3, 3]
        r.planned["table_clearance"] = float(hull[:, 2].min() - scene.table.top_height)
        X_BW = invert_pose(X_WB)
        X_BO = X_BW @ X_WO_rest
        X_BP = pre_grasp_pose(X_BO @ grasp.X_OG, p.pre_grasp_distance)

        r.stage = "transfer"
        q_shape = planner.gripper.joint_positions(grasp.amplitudes)
        X_OP = invert_pose(X_BO) @ X_BP
        alphas = approach_posture(
            planner.gripper, obj, [X_OP, grasp.X_OG], q_shape, X_WO_rest, scene.table.top_height
        )
        r.approach_opening = [float(a) for a in alphas]
        q_approach = blend_posture(planner.gripper, alphas, q_shape)
        unit.gripper.shape(q_approach)
        t_motion = time.perf_counter()
        motion = MotionPlanner.from_scene(scene, replace(p.motion, seed=p.seed))
        state = motion.home_world(obj.mesh, X_WO_rest)
        state.object_name = obj.name
        state.arm_positions[p.arm] = unit.arm.arm_positions()
        state.finger_positions[p.arm] = q_approach  # the hand as it moves
        result, distance = plan_from_closer(
            lambda d: (
                motion.plan_ranked_grasps(p.arm, X_BO, [grasp.X_OG], state, d, [grasp.q_arm])
                .attempts[0]
                .result
            ),
            p.pre_grasp_distance,
        )
        r.planned["pre_grasp_distance"] = float(distance)
        grasp_motion = self._motion("transfer", result)
        r.timing["motion"] = time.perf_counter() - t_motion
        self._execute(world, unit, grasp_motion.segment("transit"), "transfer")
        r.stage = "approach"
        self._execute(world, unit, grasp_motion.segment("approach"), "approach")
        X_WO_before = world.object.pose()
        r.approach_displacement = float(np.linalg.norm(X_WO_before[:3, 3] - X_WO_rest[:3, 3]))

        r.stage = "close"
        unit.gripper.shape(q_shape)
        while not unit.gripper.done:
            world.step()
        unit.gripper.close()
        while not unit.gripper.done:
            world.step()
        r.fingers_closed = [float(v) for v in unit.gripper.positions()]
        r.contacts_closed = world.object_contacts(p.arm)
        r.normal_force_closed = self._normal_force(world, unit)
        if not r.contacts_closed:
            raise TrialFailedError("the fingers stalled without touching the object")
        X_GO_closed = invert_pose(unit.arm.palm_pose()) @ world.object.pose()

        r.stage = "lift"
        held = motion.home_world()  # the object is in the hand: no obstacle of this arm
        held.arm_positions[p.arm] = unit.arm.arm_positions()
        held.finger_positions[p.arm] = unit.gripper.positions()
        X_BU = X_BW @ unit.arm.palm_pose()
        X_BU[:3, 3] += p.lift_height * (X_BW[:3, :3] @ np.array([0.0, 0.0, 1.0]))
        t_motion = time.perf_counter()
        lift = motion.plan_cartesian(p.arm, X_BU, held, speed=p.lift_speed, segment="lift")
        if lift.code is RejectionCode.CARTESIAN_IK:  # e.g. near a wrist singularity: OMPL
            r.lift_straight = False
            lift = motion.plan_to_pose(p.arm, X_BU, held)
        r.timing["motion"] += time.perf_counter() - t_motion
        self._execute(world, unit, self._motion("lift", lift), "lift")
        lifted = world.object.pose()[2, 3] - X_WO_rest[2, 3]
        if lifted < p.min_lift_fraction * p.lift_height or not world.object_contacts(p.arm):
            r.lift_achieved = float(lifted)
            raise TrialFailedError(
                f"the object slipped out during the lift (raised {lifted * 100:.1f} cm of "
                f"{p.lift_height * 100:.0f} cm)"
            )

        r.stage = "hold"
        if p.hold_time > 0:
            shake = shake_trajectory(
                unit.arm.arm_positions(),
                unit.arm.limits.names,
                [0, 3, 5],
                p.shake_amplitude,
                p.shake_frequency,
                p.hold_time,
            )
            self._execute(world, unit, shake, "hold")
        self._wait(world, p.settle_time)

        r.stage = "check"
        X_WO = world.object.pose()
        r.lift_achieved = float(X_WO[2, 3] - X_WO_rest[2, 3])
        r.contacts_final = world.object_contacts(p.arm)
        r.normal_force_final = self._normal_force(world, unit)
        X_GO = invert_pose(unit.arm.palm_pose()) @ X_WO
        r.slip = float(np.linalg.norm(X_GO[:3, 3] - X_GO_closed[:3, 3]))
        r.slip_angle = float(np.max(angle_between(X_GO[:3, :3].T, X_GO_closed[:3, :3].T)))
        if world.object_on_table():
            raise TrialFailedError("the object fell back onto the table during the hold and shake")
        if not r.contacts_final:
            raise TrialFailedError("the object left the hand during the hold and shake")
        if r.lift_achieved < p.min_lift_fraction * p.lift_height:
            raise TrialFailedError(
                f"the object slid down in the hand: {r.lift_achieved * 100:.1f} cm above its "
                f"rest height after the shake"
            )
        r.success = True
        r.stage = "done"


def run_trial(object_spec: str, params: TrialParams | None = None) -> TrialResult:
    """Run one grasp trial (see the module docstring).

    A failed grasp is a result (`success` False, `reason`); HandoffError is raised only
    for bad input (unknown object, parameters out of range, bad scene).
    """
    return GraspTrial(object_spec, params).run()
