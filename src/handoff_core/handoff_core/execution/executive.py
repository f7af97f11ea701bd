"""The whole handoff, executed: the five steps of thesis §1 run by physics in PyBullet.

Every arm motion is planned by the motion stack (`MotionPlanner`: IK, OMPL, Cartesian
path, TOPP-RA, dense collision check) and executed by the arm's position motors; the
grippers close until their fingers stall. Nothing welds the object to a hand: it is held
by contact forces and friction only, and it is never teleported after the start.

0. Setup: both arms at home, the object settles on the table; Algorithm 1 plans the
   ranked hander grasps and their receivers for that settled pose (`plan_for_pose`),
   unless a plan is given (e.g. the one `/plan_handoff` returned).
1. Hander grasp: the first motion-feasible grasp from `params.rank` down the Q_p ranking
   (`plan_ranked_grasps`, among the grasps that can also present the object and retreat,
   `choice.GraspChecks.presentable`; with `lookahead` first those whose planned receivers
   include one that can take and place it, `receivable`), fingers in the approach
   posture, transit and straight approach, pre-shape, close until stall, lift
   `lift_height` straight up (or, when that has no motion, as high as one of
   `lift_heights` allows: the arm's reach or a wrist singularity can end just below
   it). Lifted when the object rose at least `min_lift_fraction` of `lift_height`, is
   off the table and touches the hand.
2. Carry: the palm goes to X_WG = X_WO_handoff X_OG, X_OG being the object's pose in the
   palm measured in the simulator after the lift (so the object, not the palm, arrives
   at the scene's handoff pose), planned with the object attached to the hand and the
   fingers at their measured closed posture (`attached.HandModels`). With `placement`
   "optimize" the handoff pose is chosen first (`placement.PlacementChooser`, thesis
   §6.3): the pose of a grid around the scene's, times wrist rotations, at which most of
   the plan's receivers (moved with the palm by the object's displacement in it),
   weighted by q_r, are reachable with clearance from the hander arm.
3. Receiver approach and grasp: the object's pose X_WO is read from the simulator (in
   place of perception). The receiver grasps (X_OG_r in the object frame) are planned
   on the object where it is held: Algorithm 1 steps 4-5 re-run for the hander grasp as
   measured (palm pose and finger joints) through the receiver port
   (`receiver_port.ReceiverPort`: in process, or the receiver node over DDS), up to
   `receiver_rounds` searches, or the plan's receivers with `replan_receivers` off;
   with `replan_warm` the first search starts from the plan's receivers moved by the
   object's displacement in the palm, with `replan_ik` it keeps only receivers the
   receiver arm reaches (§6.3). They give the palm goals
   X_BrG = X_WBr^-1 X_WO X_OG_r; those with a receiver IK solution there are tried in
   q_r order, those that can also set the object down first
   (`choice.GraspChecks.receiver_order`), each through `plan_to_pose` (OMPL to the
   pre-grasp with the hander arm, its closed gripper and the held object as obstacles,
   straight approach along the palm axis in the pre-shape posture); a grasp whose
   closing sweep would touch the hander's hand, whose hand the hander's opening or
   retreat would touch, or whose fingers closing on by `release_curl` once the hander
   lets go would touch the hander's opened hand, is skipped (§3.3.2). The receiver
   pre-shapes, approaches and closes until its fingers stall. The phase records how far
   the chosen grasp's pad contacts lie from an edge of the object's surface
   (`receiver_rim_margin` [m], `contact_margin.rim_margin`): a pad within millimetres
   of an edge slides off it as the object moves in the hander's hand while the
   receiver closes.
4. Release and retreat: the hander opens towards its pre-shape until it lets go,
   retreats `retreat_distance` along its palm's -z axis (checked against the receiver
   arm and the object), then returns home with the receiver, its hand and the object it
   holds as obstacles. When the hander has no straight retreat (its palm at the edge of
   its workspace or near a singularity) it moves to the retreated pose by any free
   path, and failing that the receiver withdraws the object along its own palm axis;
   then the hander goes home.
5. Place: the receiver carries the object (attached, as in 2) to `place_height` above
   the final pose (or a pose equivalent to it under the object's symmetries), descends
   straight to the lowest release height its opening hand allows
   (`choice.GraspChecks.release_height`; the descent stops early if the object touches
   the table), opens to its pre-shape, withdraws along its palm axis, and the object
   settles.

Success: the object ends within `position_tolerance` and `rotation_tolerance` of the
final pose (the angle measured modulo the object's symmetries, `final_pose`), the arms
never touched (no PyBullet contact between any of their links during the whole run) and
the object touched neither the table nor the floor between the lift-off and the place's
descent (`monitor.StepMonitor`). Otherwise the handoff ends at the first failure with
one `HandoffFailure` code, the phase, a text and the numbers.

Steps 0-2 and the run are here; step 3 is `receiver_phase.ReceiverPhase`, steps 4 and 5
`release_phase.ReleasePhase`, both mixins of `HandoffExecutive`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from handoff_core.algorithm1 import plan_handoff
from handoff_core.errors import ExecutionCancelledError, HandoffError
from handoff_core.execution.attached import HandModels, HandState
from handoff_core.execution.choice import GraspChecks
from handoff_core.execution.codes import HANDER, RECEIVER, HandoffFailure, Phase, PhaseFailedError
from handoff_core.execution.final_pose import final_pose_on_table, pose_error
from handoff_core.execution.params import ExecutionParams
from handoff_core.execution.placement import Placement, PlacementChooser
from handoff_core.execution.ports import (
    LocalMotion,
    MotionPort,
    MotionRequest,
    SimWorldPort,
    WorldPort,
)
from handoff_core.execution.receiver_phase import ReceiverPhase
from handoff_core.execution.receiver_port import LocalReceivers, ReceiverPort
from handoff_core.execution.records import HandoffResult, PhaseRecord
from handoff_core.execution.release_phase import ReleasePhase
from handoff_core.hander_planner import HanderPlanner
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.types import MotionResult, WorldState
from handoff_core.objects import GraspObject, load_object
from handoff_core.params import HanderParams, ReceiverParams
from handoff_core.receiver_planner import ReceiverPlanner, moved_receivers
from handoff_core.results import HandoffPlan, RankedGrasp, RejectionCode
from handoff_core.scene import Scene, load_scene
from handoff_core.sim.trial import approach_posture, blend_posture, plan_from_closer
from handoff_core.transforms import invert_pose

ProgressFn = Callable[[str, str], None]
"""(phase, text): a line of progress."""

LIFT_STEP = 0.01
"""How much lower [m] each further lift is tried when the full `lift_height` has no motion."""


def lift_heights(lift_height: float, min_fraction: float, step: float = LIFT_STEP) -> list[float]:
    """The lift heights [m] the hander tries in turn: `lift_height`, then `step` lower
    each time, the lowest still `step` above `min_fraction` of `lift_height` (a lift any
    lower could not pass the lifted check, the object rising a little less than the palm).
    """
    lowest = min_fraction * lift_height + step
    n = max(int(np.floor((lift_height - lowest) / step + 1e-9)), 0)
    return [round(lift_height - k * step, 9) for k in range(n + 1)]


def plan_for_pose(
    scene: Scene, obj: GraspObject, X_WO: np.ndarray, params: ExecutionParams
) -> HandoffPlan:
    """Algorithm 1 (hander grasps ranked by Q_p with their receivers) for obj at X_WO.

    The hander's IK at the handoff pose is checked with the palm backed off by the
    executive's own retreat (`handoff_retreat` = `retreat_distance`); the receivers are
    planned with `receiver_overrides`, as the searches on the held object are; both weigh
    the object at the simulator's density (`SimParams.density`)."""
    hander = HanderPlanner.from_scene(scene, HANDER)
    receiver = ReceiverPlanner.from_scene(scene, RECEIVER)
    return plan_handoff(
        hander,
        receiver,
        obj,
        invert_pose(scene.arm(HANDER).X_WB) @ X_WO,
        HanderParams(
            n_iterations=params.n_hander,
            k=params.k_hander,
            seed=params.seed,
            handoff_retreat=params.retreat_distance,
            object_density=params.sim.density,
        ),
        ReceiverParams(
            n_iterations=params.n_receiver,
            k=params.k_receiver,
            seed=params.seed,
            target_angle=scene.target_angle(),
            **{"object_density": params.sim.density, **params.receiver_overrides},
        ),
        None,
        params.workers,
    )


class HandoffExecutive(ReceiverPhase, ReleasePhase):
    """One executed handoff of one object; build, then `run()` once."""

    def __init__(
        self,
        object_spec: str | GraspObject,
        params: ExecutionParams | None = None,
        progress: ProgressFn | None = None,
        motion: MotionPort | None = None,
        receivers: ReceiverPort | None = None,
        cancelled: Callable[[], bool] | None = None,
        on_placement: Callable[[Placement], None] | None = None,
    ) -> None:
        """`on_placement` is called with the handoff pose chosen (placement "optimize"),
        as soon as it is chosen (the executive node draws it on /handoff/markers)."""
        self.cancelled = cancelled or (lambda: False)
        self.on_placement = on_placement or (lambda _placement: None)
        self.params = params or ExecutionParams()
        self.params.validate()
        self.scene: Scene = load_scene(self.params.scene)
        if self.scene.X_WO_final is None:
            raise HandoffError(f"scene {self.scene.path} has no final.X_WO (where to place)")
        self.obj = object_spec if isinstance(object_spec, GraspObject) else load_object(object_spec)
        self.progress = progress or (lambda _phase, _text: None)
        self.result = HandoffResult(object=self.obj.name, seed=self.params.seed)
        self.X_WO_target = final_pose_on_table(self.scene, self.scene.X_WO_final, self.obj.vertices)
        self.result.X_WO_target = self.X_WO_target
        self.motion = MotionPlanner.from_scene(
            self.scene, replace(self.params.motion, seed=self.params.seed)
        )
        self.hands = HandModels(self.motion)
        self.planner: MotionPort = motion or LocalMotion(self.hands)
        self.receivers: ReceiverPort = receivers or LocalReceivers(
            ReceiverPlanner.from_scene(self.scene, RECEIVER),
            self.hands.grippers[HANDER],
            self.motion.arm(RECEIVER).kinematics,
            self.scene.arm(RECEIVER).X_WB,
        )
        self.placement: Placement | None = None
        self.checks = GraspChecks(self.hands, self.obj, self.params, self.X_WO_target)
        self.world: WorldPort | None = None
        self.record: PhaseRecord | None = None
        self.X_WO_rest: np.ndarray | None = None
        self.grasp: RankedGrasp | None = None
        self.plan: HandoffPlan | None = None
        self.pre_shape: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ the world
    def _wait(self, seconds: float) -> None:
        self.world.wait(seconds)

    def _gripper(self, arm: str, q: np.ndarray | None = None) -> None:
        """Shape the fingers to q (None: close until they stall); returns when done."""
        self.world.fingers(arm, q)

    def _execute(self, arm: str, trajectory, what: str, guard_support: bool = False) -> bool:
        """Run a planned trajectory on `arm` to its end; PhaseFailedError when blocked.

        guard_support: the arm stops where it is (a guarded move) as soon as the object
        touches the table or the floor, and False is returned. True when the trajectory
        ran to its end.
        """
        outcome = self.world.move(arm, trajectory, guard_support)
        if outcome.refused:  # the arm is away from the start: blocked
            raise PhaseFailedError(
                self._blocked_code(), f"{arm} cannot start the {what}: {outcome.message}"
            )
        if outcome.stopped:
            self.record.numbers[f"{what}_stopped_at"] = outcome.stopped_at
            return False
        self.record.numbers[f"{what}_duration"] = outcome.duration
        self.record.numbers[f"{what}_tracking_error"] = outcome.final_error
        if outcome.final_error > self.params.blocked_tolerance:
            self._check_robots(self._blocked_code(), f"{arm}'s {what}")
            raise PhaseFailedError(
                self._blocked_code(), f"{arm} did not complete the {what}: {outcome.message}"
            )
        return True

    def _blocked_code(self) -> HandoffFailure:
        """A motion blocked by a collision: the code of the phase it happened in."""
        return {
            Phase.HANDER_GRASP: HandoffFailure.HANDER_GRASP_FAILED,
            Phase.CARRY: HandoffFailure.HANDER_GRASP_FAILED,
            Phase.RECEIVER_GRASP: HandoffFailure.RECEIVER_APPROACH_COLLISION,
            Phase.RELEASE_RETREAT: HandoffFailure.HANDER_RETREAT_COLLISION,
            Phase.PLACE: HandoffFailure.PLACE_FAILED,
        }[self.record.phase]

    def _open_until_free(self, arm: str, q_open: np.ndarray) -> float:
        """Open `arm`'s fingers towards q_open only until they have let go of the object
        (`sim.tasks.ReleaseTask`); the largest joint opening [rad]."""
        return self.world.release(arm, q_open, self.params.free_time).opening

    def _contacts(self, arm: str) -> list[str]:
        return self.world.object_contacts(arm)

    def _hand(self, arm: str, held: bool) -> HandState:
        """The arm's hand as it is now: measured fingers, and the object if `held`."""
        q = self.world.finger_positions(arm)
        if not held:
            return HandState(q)
        X_GO = invert_pose(self.world.palm_pose(arm)) @ self.world.object_pose()
        return HandState(q, self.obj.mesh, X_GO, self.obj.name)

    def _positions(self) -> dict[str, np.ndarray]:
        return {n: self.world.arm_positions(n) for n in (HANDER, RECEIVER)}

    def _state(self, with_object: bool) -> WorldState:
        """Both arms at their measured joints, and the object (the target) if asked."""
        if not with_object:
            return WorldState(self._positions())
        return WorldState(self._positions(), self.obj.mesh, self.world.object_pose(), self.obj.name)

    def _plan(self, arm: str, goal: str, target: np.ndarray, state: WorldState, **kw):
        """One motion from the motion port (`ports.MotionRequest` fields as keywords)."""
        return self.planner.plan(MotionRequest(arm, goal, target, state, **kw))

    def _carry_scales(self) -> dict[str, float]:
        """The request scales of a motion with an object in a hand (the carry scales)."""
        return {
            "velocity_scale": self.params.carry_velocity_scale,
            "acceleration_scale": self.params.carry_acceleration_scale,
        }

    def _X_B(self, arm: str, X_W: np.ndarray) -> np.ndarray:
        return invert_pose(self.scene.arm(arm).X_WB) @ X_W

    def _palm_back(self, arm: str, distance: float) -> np.ndarray:
        """X_BG of `arm`'s palm moved `distance` [m] back along its -z axis."""
        X_WG = self.world.palm_pose(arm)
        X_WG[:3, 3] -= distance * X_WG[:3, 2]
        return self._X_B(arm, X_WG)

    # ------------------------------------------------------------------ bookkeeping
    def stopped(self, message: str) -> tuple[str, list[PhaseRecord]]:
        """(phase, records) of a run that an error outside physics ended (a port whose
        server died, a cancel): the phase that was running, "setup" before the first
        one, and the phase records so far, the running one ended as failed with
        `message` (its wall time up to now; the world may no longer answer).
        """
        record = self.record
        if record is None:
            return "setup", []
        if not record.message:
            record.success = False
            record.message = message
            record.wall_time = time.perf_counter() - self._t_wall
        return record.phase.value, list(self.result.phases)

    def _check_cancel(self) -> None:
        """ExecutionCancelledError once `cancelled()` holds (between two steps of work)."""
        if self.cancelled():
            raise ExecutionCancelledError("the handoff was cancelled")

    def _begin(self, phase: Phase) -> PhaseRecord:
        self._check_cancel()
        self.record = PhaseRecord(phase)
        self.result.phases.append(self.record)
        self._t_wall = time.perf_counter()
        self.world.begin_phase(phase.value)
        self._t_sim = self.world.time
        self.progress(phase.value, "started")
        return self.record

    def _end(self, success: bool, message: str) -> None:
        r, s = self.record, self.world.stats()
        r.success = success
        r.message = message
        r.wall_time = time.perf_counter() - self._t_wall
        r.sim_time = self.world.time - self._t_sim
        r.min_robot_distance = s.min_robot_distance
        r.object_displacement = s.max_object_displacement
        r.object_rotation = s.max_object_rotation
        r.robot_contact_steps = s.robot_contact_steps
        r.robot_contacts = list(s.robot_contact_links)
        r.support_contact_steps = s.support_contact_steps
        r.hand_contacts = {n: self._contacts(n) for n in (HANDER, RECEIVER)}
        self.progress(r.phase.value, f"{'done' if success else 'FAILED'}: {message}")

    def _finish(self, message: str) -> None:
        """End the phase as a success, unless the arms touched at any step of it."""
        self._check_robots(self._blocked_code(), self.record.phase.value.replace("_", " "))
        self._end(True, message)

    def _check_robots(self, code: HandoffFailure, what: str) -> None:
        s = self.world.stats()
        if s.robots_touched:
            raise PhaseFailedError(
                code,
                f"the arms touched during the {what} ({', '.join(s.robot_contact_links[:3])}) "
                f"at t = {s.first_robot_contact_time:.2f} s",
                robot_contact_steps=s.robot_contact_steps,
            )

    def _check_support(self, code: HandoffFailure, what: str) -> None:
        s = self.world.stats()
        if s.support_touched:
            raise PhaseFailedError(
                code,
                f"the object touched the {' and the '.join(s.support_contacts)} during the "
                f"{what} at t = {s.first_support_contact_time:.2f} s",
                support_contact_steps=s.support_contact_steps,
            )

    def _check_held(self, arm: str, code: HandoffFailure, what: str) -> None:
        """PhaseFailedError(code) unless `arm` touches the object, which has not slid far."""
        s = self.world.stats()
        if not self._contacts(arm):
            raise PhaseFailedError(code, f"the object left the {arm}'s hand during the {what}")
        if s.max_object_displacement > self.params.drop_distance:
            raise PhaseFailedError(
                code,
                f"the object slid {100 * s.max_object_displacement:.1f} cm in the {arm}'s "
                f"hand during the {what}",
                object_displacement=s.max_object_displacement,
            )

    # ------------------------------------------------------------------ the run
    def run(
        self,
        plan: HandoffPlan | Callable[[np.ndarray], HandoffPlan] | None = None,
        world: WorldPort | None = None,
    ) -> HandoffResult:
        """Execute the handoff (planning it first unless `plan` is given).

        `plan` must have been made for the object resting on the scene's table (grasps
        in the object frame, ranked, with receivers), or be a callable that makes it for
        the settled pose X_WO (4, 4) (e.g. a `/plan_handoff` client). `world`: the world
        to drive, with the object on the table and both arms at home (default: a fresh
        in-process simulation, closed at the end). A failed handoff is a result
        (`success` False, `failure`); HandoffError is raised only for bad input.
        """
        p, r = self.params, self.result
        t0 = time.perf_counter()
        own_world = world is None
        self.world = world or SimWorldPort(self.scene, (HANDER, RECEIVER), p.sim, self.obj)
        try:
            r.object_mass = self.world.object_mass
            r.finger_force = self.world.finger_force(HANDER)
            self.world.begin_phase("setup")
            self.world.hold(None)
            self.world.set_airborne(False)
            self._wait(p.settle_time)
            self.X_WO_rest = self.world.object_pose()
            if callable(plan):
                self.progress("plan", f"planning the handoff of {self.obj.name}")
                t_plan = time.perf_counter()
                plan = plan(self.X_WO_rest)
                r.timing["plan"] = time.perf_counter() - t_plan
            elif plan is None:
                self.progress("plan", f"Algorithm 1 for {self.obj.name}, n_h = {p.n_hander}")
                t_plan = time.perf_counter()
                plan = plan_for_pose(self.scene, self.obj, self.X_WO_rest, p)
                r.timing["plan"] = time.perf_counter() - t_plan
            self.plan = plan
            try:
                for phase in (
                    lambda: self._hander_grasp(plan),
                    self._carry,
                    self._receiver_grasp,
                    self._release_retreat,
                    self._place,
                ):
                    phase()
            except PhaseFailedError as exc:
                r.failure = exc.code
                r.failed_phase = self.record.phase
                r.message = exc.message
                self.record.numbers.update(exc.numbers)
                self._end(False, exc.message)
            r.X_WO_final = self.world.object_pose()
            r.final_position_error, r.final_rotation_error = pose_error(
                r.X_WO_final, self.X_WO_target, self.checks.rotations, self.checks.round
            )
            r.success = r.failure is HandoffFailure.NONE
            r.sim_time = self.world.time
        finally:
            if own_world:
                self.world.close()
        for rec in r.phases:
            r.timing[rec.phase.value] = rec.wall_time
        r.timing["total"] = time.perf_counter() - t0
        return r

    # ------------------------------------------------------------------ 1. hander grasp
    def _hander_grasp(self, plan: HandoffPlan) -> None:
        p, r = self.params, self._begin(Phase.HANDER_GRASP)
        if not plan.grasps:
            why = plan.shortfall or "the planner returned none"
            raise PhaseFailedError(
                HandoffFailure.NO_HANDER_MOTION,
                f"the plan has no hander grasp of the {self.obj.name}: {why}",
            )
        # exact_rank: the rank-th grasp alone (an evaluation of that rank); else down the ranking
        ranked_grasps = plan.grasps[p.rank - 1 : p.rank if p.exact_rank else None]
        t = time.perf_counter()
        presentable = []
        for g in ranked_grasps:
            self._check_cancel()
            if self.checks.presentable(g):
                presentable.append(g)
        r.numbers["unpresentable_grasps"] = len(ranked_grasps) - len(presentable)
        if not presentable:
            raise PhaseFailedError(
                HandoffFailure.NO_HANDER_MOTION,
                f"none of the {len(ranked_grasps)} hander grasps from rank {p.rank} can present "
                "the object at the handoff pose and retreat from it (no IK solution there)",
            )
        candidates = presentable
        if p.lookahead:  # those the plan's receivers can take and place first
            takes = [self.checks.receivable(g) for g in presentable]
            candidates = [g for g, ok in zip(presentable, takes, strict=True) if ok]
            candidates += [g for g, ok in zip(presentable, takes, strict=True) if not ok]
            r.numbers["receivable_grasps"] = sum(takes)
        chosen, attempts = None, []
        for grasp in candidates:
            self._check_cancel()
            chosen = self._plan_pick(grasp, attempts)
            if chosen is not None:
                break
        r.numbers["planning_time"] = time.perf_counter() - t
        r.numbers["attempts"] = len(attempts)
        if chosen is None:
            reasons = "; ".join(f"rank {rank}: {res.message}" for rank, res in attempts[:3])
            raise PhaseFailedError(
                HandoffFailure.NO_HANDER_MOTION,
                f"no motion to any of the {len(candidates)} hander grasps: {reasons}",
            )
        grasp, q_approach, motion = chosen
        self.grasp = grasp
        self.result.hander_rank = r.numbers["rank"] = grasp.rank
        q_shape = self.pre_shape[HANDER]
        self._gripper(HANDER, q_approach)
        self._execute(HANDER, motion.trajectory, "approach")
        self._gripper(HANDER, q_shape)
        self._gripper(HANDER)
        if not self._contacts(HANDER):
            raise PhaseFailedError(
                HandoffFailure.HANDER_GRASP_FAILED,
                "the hander's fingers stalled without touching the object",
            )
        self.world.hold(HANDER)
        heights, refused = lift_heights(p.lift_height, p.min_lift_fraction), []
        X_WG_held = self.world.palm_pose(HANDER)
        hands = {HANDER: self._hand(HANDER, held=True)}
        state = self._state(with_object=False)
        for height in heights:
            move = self._lift_motion(X_WG_held, height, hands, state)
            if move.success:
                break
            refused.append(move.message)
        if not move.success:
            lower = f" (nor any lower, down to {100 * heights[-1]:.0f} cm)" if heights[1:] else ""
            raise PhaseFailedError(HandoffFailure.NO_HANDER_MOTION, f"no lift: {refused[0]}{lower}")
        r.numbers["lift_height"] = height
        self._execute(HANDER, move.trajectory, "lift")
        self._wait(p.hold_time)
        lifted = float(self.world.object_pose()[2, 3] - self.X_WO_rest[2, 3])
        r.numbers["lift"] = lifted
        if lifted < p.min_lift_fraction * p.lift_height or self.world.object_on_table():
            raise PhaseFailedError(
                HandoffFailure.HANDER_GRASP_FAILED,
                f"the object was not lifted: it rose {100 * lifted:.1f} cm of "
                f"{100 * p.lift_height:.0f} cm",
            )
        self._check_held(HANDER, HandoffFailure.HANDER_GRASP_FAILED, "lift")
        self.world.set_airborne(True)
        self._finish(f"rank {grasp.rank} grasped and lifted {100 * lifted:.1f} cm")

    def _lift_motion(
        self, X_WG_held: np.ndarray, height: float, hands: dict, state: WorldState
    ) -> MotionResult:
        """The hander's palm `height` [m] straight up from X_WG_held, where it holds the
        object (`hands`: the object attached; `state`: the world without it, the table it
        leaves no obstacle); OMPL to that pose when the straight path has no IK (e.g. near
        a wrist singularity)."""
        X_WG_up = X_WG_held.copy()
        X_WG_up[2, 3] += height
        X_BU = self._X_B(HANDER, X_WG_up)
        move = self._plan(
            HANDER,
            "cartesian",
            X_BU,
            state,
            hands=hands,
            segment="lift",
            ignore=("table",),
            **self._carry_scales(),
        )
        if move.code is RejectionCode.CARTESIAN_IK:
            move = self._plan(HANDER, "pose", X_BU, state, hands=hands, **self._carry_scales())
        return move

    def _plan_pick(
        self, grasp: RankedGrasp, attempts: list
    ) -> tuple[RankedGrasp, np.ndarray, MotionResult] | None:
        """The hander's motion to one grasp on the table, fingers in the approach posture.

        The approach posture is as open as the table and the object allow
        (`sim.trial.approach_posture`) and the hand is planned in it; a pre-grasp or an
        approach that collides (a low grasp near the table) or has no IK (a grasp near the
        edge of the arm's reach) is tried again from half, then a quarter of
        `approach_distance` (`sim.trial.plan_from_closer`). Appends (rank, result) to
        `attempts`; returns (grasp, approach posture, result) or None.
        """
        p = self.params
        gripper = self.hands.grippers[HANDER]
        q_shape = gripper.joint_positions(grasp.hander.amplitudes)
        X_OG = grasp.hander.X_OG
        X_OP = X_OG.copy()
        X_OP[:3, 3] -= p.approach_distance * X_OG[:3, 2]
        alphas = approach_posture(
            gripper, self.obj, [X_OP, X_OG], q_shape, self.X_WO_rest, self.scene.table.top_height
        )
        q_approach = blend_posture(gripper, alphas, q_shape)
        state = self._state(with_object=True)
        state.finger_positions[HANDER] = q_approach
        X_BO = self._X_B(HANDER, self.X_WO_rest)
        result, _ = plan_from_closer(
            lambda d: self._plan(
                HANDER, "pose", X_BO @ X_OG, state, approach_distance=d,
                seeds=(grasp.hander.q_arm,),
            ),
            p.approach_distance,
        )  # fmt: skip
        attempts.append((grasp.rank, result))
        if not result.success:
            return None
        self.pre_shape[HANDER] = q_shape
        return grasp, q_approach, result

    # ------------------------------------------------------------------ 2. carry
    def _carry(self) -> None:
        p, r = self.params, self._begin(Phase.CARRY)
        hand = self._hand(HANDER, held=True)
        X_WO_handoff = self.scene.X_WO_handoff
        if p.placement == "optimize" and self.grasp.receivers:  # where most receivers can
            held = self._held_grasp(hand)
            planned = self.grasp.receivers
            moved = moved_receivers(
                [pr.receiver for pr in planned], self.grasp.hander.X_OG, held.X_OG
            )
            pairs = [replace(pr, receiver=g) for pr, g in zip(planned, moved, strict=True)]
            chooser = PlacementChooser(
                self.hands, p.approach_distance, retreat_distance=p.retreat_distance
            )
            self.placement = chooser.choose(hand.q_fingers, hand.X_GO, pairs, self.obj.mesh, p.seed)
            X_WO_handoff = self.placement.X_WO
            self.result.handoff_pose_score = self.placement.best.score
            self.on_placement(self.placement)
            r.numbers.update(
                placement_time=self.placement.seconds,
                placement_candidates=len(self.placement.candidates),
                placement_score=self.placement.best.score,
                fixed_pose_score=self.placement.fixed.score,
                placement_angle=self.placement.best.angle,
            )
        self.result.X_WO_handoff = X_WO_handoff
        X_WG_goal = X_WO_handoff @ invert_pose(hand.X_GO)
        t = time.perf_counter()
        result = self._plan(
            HANDER,
            "pose",
            self._X_B(HANDER, X_WG_goal),
            self._state(with_object=False),
            hands={HANDER: hand},
            **self._carry_scales(),
        )
        r.numbers["planning_time"] = time.perf_counter() - t
        if not result.success:
            raise PhaseFailedError(
                HandoffFailure.NO_HANDER_MOTION, f"no carry to the handoff pose: {result.message}"
            )
        self._execute(HANDER, result.trajectory, "carry")
        self._wait(p.hold_time)
        self._check_support(HandoffFailure.HANDER_GRASP_FAILED, "carry")
        self._check_held(HANDER, HandoffFailure.HANDER_GRASP_FAILED, "carry")
        self._check_robots(HandoffFailure.HANDER_GRASP_FAILED, "carry")
        e_p, e_r = pose_error(self.world.object_pose(), X_WO_handoff)
        r.numbers["handoff_position_error"] = e_p
        r.numbers["handoff_rotation_error"] = e_r
        self._finish(f"object at the handoff pose within {100 * e_p:.1f} cm")


def run_handoff(
    object_spec: str | GraspObject,
    params: ExecutionParams | None = None,
    plan: HandoffPlan | None = None,
    progress: ProgressFn | None = None,
) -> HandoffResult:
    """Execute one handoff (see the module docstring); HandoffError only for bad input."""
    return HandoffExecutive(object_spec, params, progress).run(plan)
