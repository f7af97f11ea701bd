"""Arm motion planning for the handoff scene (thesis Ch. 4.2, step 2 of Ch. 4).

`MotionPlanner.plan_to_pose` moves one arm's palm to X_BG (a grasp):

1. IK of the grasp X_BG (none: "no_ik"), then several IK solutions of the pre-grasp
   X_BP = X_BG Tz(-d) (d the approach distance), each shifted to the turn nearest the
   start, each accepted only when collision-free and when the straight approach from it
   to the grasp exists (IK-interpolated Cartesian steps) and is collision-free in the
   approach mode (the target object may be touched by the open fingers, see
   `collision`);
2. OMPL (RRTConnect by default) from the current configuration to any accepted
   pre-grasp configuration, in joint space, with padded collision checks, then path
   simplification;
3. TOPP-RA time parameterization of the transit and of the approach (each rest to rest,
   the approach slowed to `approach_velocity_scale` of the limits);
4. a dense collision check of the timed trajectory, the same cubic curve the simulator
   executes (`trajectory`, eq 1): exact geometry for the transit, approach rules for the
   approach; a spline that cuts a corner into an obstacle is replaced by the exact
   polyline (stopping at its waypoints) before giving up; then the joint limits.

`plan_to_joints` is steps 2-4 to a joint goal. `plan_cartesian` moves the palm along a
straight line from where it is (a lift, a retreat, the straight parts of carry and
release): the Cartesian path of step 1, the timing of step 3 and the check of step 4.
`plan_ranked_grasps` tries grasps in rank order and keeps each attempt's outcome. Bad
input raises PlanningError (or another HandoffError); an infeasible request returns a
MotionResult with success=False, a `RejectionCode` and a text for people.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from handoff_core.arm import ArmModel, load_arm
from handoff_core.errors import HandoffError, PlanningError, TrajectoryError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.motion.approach import cartesian_path, pre_grasp_pose
from handoff_core.motion.collision import (
    ArmGeometry,
    CheckMode,
    CollisionChecker,
    Obstacle,
    box_geometry,
    load_arm_geometry,
    mesh_geometry,
)
from handoff_core.motion.goals import goal_candidates
from handoff_core.motion.joint_planner import plan_joint_path
from handoff_core.motion.limits import JointLimits
from handoff_core.motion.timing import time_parameterize
from handoff_core.motion.trajectory import Trajectory, concatenate, dense_collision_check
from handoff_core.motion.types import (
    GraspAttempt,
    MotionParams,
    MotionResult,
    RankedResult,
    WorldState,
)
from handoff_core.results import RejectionCode
from handoff_core.robot_description import load_arm_description
from handoff_core.scene import Scene
from handoff_core.transforms import invert_pose

MEASURED_LIMIT_SLACK = 1e-3
"""A measured start configuration may lie this far [rad] outside the joint limits (it is
clipped to them); farther is an error."""
TRANSIT = "transit"
"""The segment of free motion from the OMPL path."""


@dataclass(frozen=True)
class _Piece:
    """One rest-to-rest part of a trajectory: joint waypoints (K, n) [rad], its segment
    name, the mode its timed curve is checked in, the fraction of the (scaled) limits it
    may use and its shortest duration [s]."""

    waypoints: np.ndarray
    segment: str
    mode: CheckMode = CheckMode.EXACT
    scale: float = 1.0
    min_duration: float = 0.0


@dataclass
class ArmEntry:
    """One arm of the scene as the planner sees it: `geometry` with the fingers open;
    `gripper` (None: the fingers are always modelled open) for other finger postures."""

    name: str
    X_WB: np.ndarray
    home: np.ndarray
    kinematics: ArmModel
    geometry: ArmGeometry
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    gripper: GripperModel | None = None

    @property
    def joint_names(self) -> list[str]:
        return self.kinematics.joint_names

    @property
    def limits(self) -> JointLimits:
        """Position (URDF), velocity and acceleration (robot description) limits."""
        k = self.kinematics
        return JointLimits(
            k.joint_names, k.lower, k.upper, self.velocity_limit, self.acceleration_limit
        )


class MotionPlanner:
    """Plans trajectories for the arms of a scene (not thread-safe: one request at a time)."""

    def __init__(self, scene: Scene, arms: dict[str, ArmEntry], params: MotionParams) -> None:
        params.validate()
        self.scene = scene
        self.arms = arms
        self.params = params
        self._hand_cache: dict[tuple[str, bytes], ArmGeometry] = {}

    @classmethod
    def from_scene(cls, scene: Scene, params: MotionParams | None = None) -> MotionPlanner:
        """Load every arm of the scene: URDF kinematics and geometry, yaml limits."""
        arms = {}
        for name, placement in scene.arms.items():
            gripper = load_gripper(placement.gripper)
            kin = load_arm(placement.urdf, tip_frame=gripper.palm_link)
            geometry = load_arm_geometry(
                placement.urdf,
                kin.joint_names,
                gripper.palm_link,
                dict(zip(gripper.joint_names, gripper.q_open, strict=True)),
                [link for link in gripper.link_names if link != gripper.palm_link],
            )
            desc = load_arm_description(placement.robot)
            if [j.name for j in desc.joints] != kin.joint_names:
                raise PlanningError(
                    f"arm {name!r}: {placement.robot} and {placement.urdf} name different joints"
                )
            home = np.asarray(placement.home, dtype=float)
            if home.shape != (kin.nq,):
                raise PlanningError(f"arm {name!r}: home has {home.size} values, not {kin.nq}")
            arms[name] = ArmEntry(
                name,
                placement.X_WB,
                home,
                kin,
                geometry,
                desc.velocity_limits,
                desc.acceleration_limits,
                gripper,
            )
        return cls(scene, arms, params or MotionParams())

    # ----------------------------------------------------------------- inputs

    def arm(self, name: str) -> ArmEntry:
        """The named arm, or PlanningError listing the known arms."""
        if name not in self.arms:
            raise PlanningError(f"unknown arm {name!r}; arms: {sorted(self.arms)}")
        return self.arms[name]

    def home_world(
        self, object_mesh: trimesh.Trimesh | None = None, X_WO: np.ndarray | None = None
    ) -> WorldState:
        """Every arm at its home configuration, with the given object (if any)."""
        return WorldState(
            {n: a.home.copy() for n, a in self.arms.items()}, object_mesh, X_WO, "object"
        )

    def check_joints(self, arm: str, q: Sequence[float], what: str = "goal") -> np.ndarray:
        """q as an array of the arm's length, finite and within the limits; else PlanningError."""
        entry = self.arm(arm)
        q = np.asarray(q, dtype=float).reshape(-1)
        n = entry.kinematics.nq
        if q.shape != (n,):
            raise PlanningError(
                f"{what} has {q.size} joint positions; arm {arm!r} has {n} "
                f"({', '.join(entry.joint_names)})"
            )
        if not np.all(np.isfinite(q)):
            raise PlanningError(f"{what} has NaN or infinite joint positions")
        lo, hi = entry.kinematics.lower, entry.kinematics.upper
        bad = np.flatnonzero((q < lo) | (q > hi))
        if bad.size:
            j = int(bad[0])
            raise PlanningError(
                f"{what}: {entry.joint_names[j]} = {q[j]:.4f} rad is outside "
                f"[{lo[j]:.4f}, {hi[j]:.4f}]"
            )
        return q

    def _start(self, arm: str, world: WorldState) -> np.ndarray:
        entry = self.arm(arm)
        q = world.arm_positions.get(arm, entry.home)
        return self._measured(arm, q, "start configuration")

    def _measured(self, arm: str, q: Sequence[float], what: str) -> np.ndarray:
        """A measured configuration of `arm`: within `MEASURED_LIMIT_SLACK` outside the
        limits it is clipped onto them (a joint held against its limit stop), then checked."""
        entry = self.arm(arm)
        q = np.asarray(q, dtype=float)
        lo, hi = entry.kinematics.lower, entry.kinematics.upper
        if q.shape == (entry.kinematics.nq,) and np.all(np.isfinite(q)):
            slack = MEASURED_LIMIT_SLACK
            inside = np.all(q >= lo - slack) and np.all(q <= hi + slack)
            if inside:
                q = np.clip(q, lo, hi)
        return self.check_joints(arm, q, what)

    @staticmethod
    def _check_pose(X_BG: np.ndarray) -> np.ndarray:
        X = np.asarray(X_BG, dtype=float)
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise PlanningError("palm pose X_BG must be a finite 4x4 matrix")
        R = X[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
            raise PlanningError("palm pose X_BG has a rotation part that is not a rotation")
        return X

    # ----------------------------------------------------------------- collision scene

    def geometry(self, arm: str, q_fingers: np.ndarray | None = None) -> ArmGeometry:
        """The arm's collision geometry with its fingers locked at q_fingers (nj,) [rad]
        (clipped to the gripper's limits; None: open). Postures are cached to 0.1 mrad."""
        entry = self.arm(arm)
        gripper = entry.gripper
        if q_fingers is None or gripper is None:
            return entry.geometry
        q = np.asarray(q_fingers, dtype=float).reshape(-1)
        if q.shape != (len(gripper.joint_names),) or not np.all(np.isfinite(q)):
            raise PlanningError(
                f"arm {arm!r}: finger positions need {len(gripper.joint_names)} finite values "
                f"({', '.join(gripper.joint_names)}), got {q.size}"
            )
        q = np.round(np.clip(q, gripper.joint_lower, gripper.joint_upper), 4)
        if np.allclose(q, gripper.q_open, atol=1e-4):
            return entry.geometry
        key = (arm, q.tobytes())
        if key not in self._hand_cache:
            if len(self._hand_cache) >= 16:
                self._hand_cache.pop(next(iter(self._hand_cache)))
            self._hand_cache[key] = load_arm_geometry(
                entry.geometry.source,
                entry.joint_names,
                gripper.palm_link,
                dict(zip(gripper.joint_names, q, strict=True)),
                [link for link in gripper.link_names if link != gripper.palm_link],
            )
        return self._hand_cache[key]

    def obstacles(self, arm: str, world: WorldState) -> list[Obstacle]:
        """Table, object and the other arms at their current joints and finger postures,
        in arm's base frame B."""
        entry = self.arm(arm)
        X_BW = invert_pose(entry.X_WB)
        table = self.scene.table
        out = [Obstacle("table", "table", box_geometry(table.size), X_BW @ table.X_WT)]
        if world.object_mesh is not None and world.X_WO is not None:
            geom = mesh_geometry(world.object_mesh)
            out.append(Obstacle(world.object_name, "object", geom, X_BW @ world.X_WO))
        for other, e in self.arms.items():
            if other == arm:
                continue
            q = world.arm_positions.get(other, e.home)
            q = self._measured(other, q, f"configuration of arm {other!r}")
            hand = self.geometry(other, world.finger_positions.get(other))
            out += hand.as_obstacles(q, X_BW @ e.X_WB, other)
        return out

    def checker(self, arm: str, world: WorldState, ignore: Sequence[str] = ()) -> CollisionChecker:
        """The collision checker of `arm` in `world` (module collision), without the
        obstacles whose kind is in `ignore` ("table", "object", "arm")."""
        p = self.params
        return CollisionChecker(
            self.geometry(arm, world.finger_positions.get(arm)),
            [ob for ob in self.obstacles(arm, world) if ob.kind not in ignore],
            padding=p.padding,
            self_padding=p.self_padding,
            contact_tolerance=p.contact_tolerance,
            finger_tolerance=p.finger_tolerance,
        )

    # ----------------------------------------------------------------- requests

    def plan_to_joints(
        self, arm: str, q_goal: Sequence[float], world: WorldState | None = None
    ) -> MotionResult:
        """Collision-free, time-parameterized trajectory from the current joints to q_goal."""
        world = world or self.home_world()
        q_goal = self.check_joints(arm, q_goal, "goal")
        q_start = self._start(arm, world)
        checker = self.checker(arm, world)
        t0 = time.perf_counter()
        if not checker.is_valid(q_goal, CheckMode.EXACT):
            return MotionResult(
                False,
                RejectionCode.GOAL_COLLISION,
                f"goal configuration collides: {checker.describe(q_goal)}",
                stage_seconds={"ik": 0.0},
            )
        return self._plan(arm, checker, q_start, [q_goal], [None], {"ik": time.perf_counter() - t0})

    def plan_to_pose(
        self,
        arm: str,
        X_BG: np.ndarray,
        world: WorldState | None = None,
        approach_distance: float = 0.0,
        seeds: Sequence[np.ndarray] = (),
    ) -> MotionResult:
        """Trajectory bringing the palm to X_BG (4, 4) in arm's base frame.

        approach_distance [m] > 0: plan to the pre-grasp and finish with the straight
        approach along the palm's +z (the object, if any, being the target); seeds: joint
        configurations to try first for IK (e.g. the grasp planner's IK solution).
        """
        world = world or self.home_world()
        entry = self.arm(arm)
        X_BG = self._check_pose(X_BG)
        d = float(approach_distance)
        if not np.isfinite(d) or d < 0 or d > 1.0:
            raise PlanningError(f"approach distance must be in [0, 1] m, got {d}")
        q_start = self._start(arm, world)
        checker = self.checker(arm, world)
        p = self.params
        rng = np.random.default_rng(p.seed)
        kin = entry.kinematics
        t0 = time.perf_counter()
        seeds = [self.check_joints(arm, s, "IK seed") for s in seeds]
        grasp_ik = kin.ik(
            X_BG, q_seed=seeds[0] if seeds else q_start, restarts=p.ik_restarts, rng=rng
        )
        if not grasp_ik.success:
            return MotionResult(
                False,
                RejectionCode.NO_IK,
                f"no IK solution for the palm pose: {grasp_ik.reason}",
                stage_seconds={"ik": time.perf_counter() - t0},
            )
        if d > 0:
            X_target = pre_grasp_pose(X_BG, d)

            def accept(q: np.ndarray) -> tuple[RejectionCode, str, object]:
                if not checker.is_valid(q, CheckMode.EXACT):
                    text = f"pre-grasp collides: {checker.describe(q)}"
                    return RejectionCode.GOAL_COLLISION, text, None
                approach = self._straight_path(kin, q, X_BG)
                if not approach.success:
                    return RejectionCode.APPROACH_IK, f"approach: {approach.reason}", None
                bad = checker.first_invalid(approach.q, p.dense_resolution, CheckMode.APPROACH)
                if bad is not None:
                    q_bad = approach.q[min(bad + 1, len(approach.q) - 1)]
                    where = checker.describe(q_bad, CheckMode.APPROACH) or "between waypoints"
                    return RejectionCode.APPROACH_COLLISION, f"collision on approach: {where}", None
                return RejectionCode.NONE, "", approach.q

        else:
            X_target = X_BG

            def accept(q: np.ndarray) -> tuple[RejectionCode, str, object]:
                if not checker.is_valid(q, CheckMode.EXACT):
                    text = f"goal collides: {checker.describe(q)}"
                    return RejectionCode.GOAL_COLLISION, text, None
                return RejectionCode.NONE, "", None

        found = goal_candidates(
            kin,
            X_target,
            q_start,
            accept,
            seeds=[grasp_ik.q, *seeds],
            max_accepted=p.max_goal_candidates,
            attempts=p.ik_attempts,
            restarts=p.ik_restarts,
            rng=rng,
        )
        stages = {"ik": time.perf_counter() - t0}
        if not found.accepted:
            if found.ik_solutions == 0:
                what = f"pre-grasp ({d:.3f} m back from the grasp)" if d > 0 else "palm pose"
                return MotionResult(
                    False,
                    RejectionCode.NO_IK,
                    f"no IK solution for the {what}: {found.ik_reason}",
                    stage_seconds=stages,
                )
            codes = {code for _, code, _ in found.rejected}
            # the reason that got furthest decides: the approach collided, it had no
            # continuous IK, or already its start collided
            code = next(
                c
                for c in (
                    RejectionCode.APPROACH_COLLISION,
                    RejectionCode.APPROACH_IK,
                    RejectionCode.GOAL_COLLISION,
                )
                if c in codes
            )
            unique = list(dict.fromkeys(text for _, _, text in found.rejected))
            return MotionResult(
                False,
                code,
                f"{found.ik_solutions} IK solutions, none usable: " + "; ".join(unique[:3]),
                stage_seconds=stages,
            )
        return self._plan(arm, checker, q_start, found.accepted, found.payloads, stages, d)

    def plan_cartesian(
        self,
        arm: str,
        X_BG_goal: np.ndarray,
        world: WorldState | None = None,
        *,
        speed: float = 0.0,
        segment: str = "cartesian",
        mode: CheckMode = CheckMode.APPROACH,
        ignore: Sequence[str] = (),
        keep_start_contacts: bool = True,
    ) -> MotionResult:
        """Straight palm motion from the current palm pose to X_BG_goal (4, 4) in B.

        For a lift, a retreat, the straight parts of carry and release. The palm moves
        along the line (position linear, rotation along the geodesic; IK every
        approach_step, `approach.cartesian_path`), timed by TOPP-RA rest to rest at
        approach_velocity_scale of the limits and a mean palm speed of at most `speed`
        [m/s] (0: the joint limits only), then densely checked in `mode` (APPROACH: the
        object may be touched within the tolerances) against the obstacles of `world`
        whose kind is not in `ignore`. An object the arm holds is left out of `world`.
        The trajectory is one segment named `segment`.

        Such a move starts where the arm is, often in contact (fingertips on the table
        after a grasp): with `keep_start_contacts` the pairs colliding at the start are
        left out of this move's check (named in the message), every other pair is
        checked; without it a start in collision is refused.

        Codes: START_COLLISION, CARTESIAN_IK (no IK-continuous line), TIMING,
        TRAJECTORY_COLLISION (the timed line collides).
        """
        world = world or self.home_world()
        X_BG_goal = self._check_pose(X_BG_goal)
        speed = float(speed)
        if not np.isfinite(speed) or speed < 0:
            raise PlanningError(f"palm speed must be >= 0 m/s, got {speed}")
        if segment == TRANSIT:
            raise PlanningError(f"segment name {TRANSIT!r} is reserved for free motion")
        entry = self.arm(arm)
        q_start = self._start(arm, world)
        checker = self.checker(arm, world, ignore)
        t0 = time.perf_counter()
        unchecked = ""
        if not checker.is_valid(q_start, mode):
            contacts = checker.describe(q_start, mode)
            if not keep_start_contacts:
                return MotionResult(
                    False,
                    RejectionCode.START_COLLISION,
                    f"start configuration collides: {contacts}",
                    stage_seconds={"ik": time.perf_counter() - t0},
                )
            checker.deactivate(checker.colliding_pairs(q_start, mode))
            unchecked = f"; not checked (in contact at the start): {contacts}"
        path = self._straight_path(entry.kinematics, q_start, X_BG_goal)
        stages = {"ik": time.perf_counter() - t0}
        if not path.success:
            return MotionResult(
                False,
                RejectionCode.CARTESIAN_IK,
                f"no straight palm motion: {path.reason}",
                stage_seconds=stages,
            )
        p_0 = entry.kinematics.fk(q_start)[:3, 3]
        distance = float(np.linalg.norm(X_BG_goal[:3, 3] - p_0))
        piece = _Piece(
            path.q,
            segment,
            mode,
            self.params.approach_velocity_scale,
            distance / speed if speed > 0 else 0.0,
        )
        trajectory, code, text = self._timed_and_checked(arm, checker, [piece], stages)
        if trajectory is None:
            return MotionResult(False, code, text, None, path.q[-1], stages)
        message = (
            f"planned {trajectory.duration:.2f} s straight palm motion of "
            f"{100 * distance:.1f} cm ({len(path.q) - 1} steps){unchecked}"
        )
        return MotionResult(True, RejectionCode.NONE, message, trajectory, path.q[-1], stages)

    def plan_ranked_grasps(
        self,
        arm: str,
        X_BO: np.ndarray,
        X_OG: Sequence[np.ndarray],
        world: WorldState,
        approach_distance: float,
        seeds: Sequence[np.ndarray | None] | None = None,
        stop_at_first: bool = True,
    ) -> RankedResult:
        """Try the grasps X_OG (best first) on the object at X_BO (arm's base frame).

        Each grasp becomes X_BG = X_BO X_OG; invalid grasp poses count as failed attempts
        (code INVALID_GOAL, the error's text kept), not as errors. seeds[i]: IK hint of
        grasp i, or None (hints of the wrong size or outside the limits are ignored).
        """
        X_BO = self._check_pose(X_BO)
        attempts: list[GraspAttempt] = []
        chosen = -1
        for i, X in enumerate(X_OG):
            X_BG = X_BO @ np.asarray(X, dtype=float)
            hint = seeds[i] if seeds is not None and i < len(seeds) else None
            if hint is not None:
                try:
                    hint = self.check_joints(arm, hint, "IK hint")
                except HandoffError:
                    hint = None  # a stale or foreign hint is only a lost shortcut
            t0 = time.perf_counter()
            try:
                result = self.plan_to_pose(
                    arm, X_BG, world, approach_distance, [] if hint is None else [hint]
                )
            except HandoffError as exc:
                result = MotionResult(False, RejectionCode.INVALID_GOAL, str(exc))
            attempts.append(GraspAttempt(i + 1, X_BG, result, time.perf_counter() - t0))
            if result.success and chosen < 0:
                chosen = i
                if stop_at_first:
                    break
        return RankedResult(chosen, attempts)

    # ----------------------------------------------------------------- core

    def _straight_path(self, kin: ArmModel, q_start: np.ndarray, X_BG_goal: np.ndarray):
        """The IK-interpolated straight palm line of the approach and of `plan_cartesian`."""
        p = self.params
        return cartesian_path(
            kin,
            q_start,
            X_BG_goal,
            step=p.approach_step,
            rotation_step=p.approach_rotation_step,
            max_joint_step=p.approach_max_joint_step,
        )

    def _timed_and_checked(
        self,
        arm: str,
        checker: CollisionChecker,
        pieces: list[_Piece],
        stages: dict[str, float],
    ) -> tuple[Trajectory | None, RejectionCode, str]:
        """Steps 3-4: time every piece (TOPP-RA, rest to rest), join them, check the
        joined trajectory densely and against the limits.

        A smooth timing that fails the dense check is retried on the exact polylines.
        Returns (trajectory, NONE, "") or (None, code, text).
        """
        entry = self.arm(arm)
        p = self.params
        v = entry.velocity_limit * p.velocity_scale
        a = entry.acceleration_limit * p.acceleration_scale

        # the padding is the planner's margin; the trajectory must only not collide
        modes = {piece.segment: piece.mode for piece in pieces}

        def is_valid(q: np.ndarray, segment: str) -> bool:
            return checker.is_valid(q, modes.get(segment, CheckMode.EXACT))

        failure = ""
        stages.setdefault("timing", 0.0)
        stages.setdefault("check", 0.0)
        for smooth in (True, False):
            t0 = time.perf_counter()
            try:
                candidate = concatenate(
                    [
                        time_parameterize(
                            piece.waypoints,
                            entry.joint_names,
                            v * piece.scale,
                            a * piece.scale,
                            dt=p.trajectory_dt,
                            smooth=smooth,
                            segment=piece.segment,
                            min_duration=piece.min_duration,
                        )
                        for piece in pieces
                    ]
                )
            except PlanningError as exc:
                stages["timing"] += time.perf_counter() - t0
                return None, RejectionCode.TIMING, str(exc)
            t1 = time.perf_counter()
            stages["timing"] += t1 - t0
            hit = dense_collision_check(candidate, is_valid, p.dense_resolution)
            stages["check"] += time.perf_counter() - t1
            if hit is None:
                break
            t_hit, seg = hit
            where = checker.describe(candidate.position_at(t_hit), CheckMode.EXACT) or "margin"
            failure = f"the {seg} segment collides at t = {t_hit:.2f} s: {where}"
        else:
            return None, RejectionCode.TRAJECTORY_COLLISION, failure
        try:
            entry.limits.check(candidate)
        except TrajectoryError as exc:
            return None, RejectionCode.TIMING, f"time parameterization exceeds the limits: {exc}"
        return candidate, RejectionCode.NONE, ""

    def _plan(
        self,
        arm: str,
        checker: CollisionChecker,
        q_start: np.ndarray,
        goals: list[np.ndarray],
        approaches: list[object],
        stages: dict[str, float],
        approach_distance: float = 0.0,
    ) -> MotionResult:
        entry = self.arm(arm)
        p = self.params
        if not checker.is_valid(q_start, CheckMode.EXACT):
            return MotionResult(
                False,
                RejectionCode.START_COLLISION,
                f"start configuration collides: {checker.describe(q_start)}",
                stage_seconds=stages,
            )
        free_ok = [checker.is_valid(q, CheckMode.FREE) for q in goals]
        mode = CheckMode.FREE
        if not checker.is_valid(q_start, CheckMode.FREE) or not any(free_ok):
            mode = CheckMode.EXACT  # start or goals within the padding: plan without it
        else:
            goals = [q for q, ok in zip(goals, free_ok, strict=True) if ok]
            approaches = [a for a, ok in zip(approaches, free_ok, strict=True) if ok]
        path = plan_joint_path(
            lambda q: checker.is_valid(q, mode),
            q_start,
            np.array(goals),
            entry.kinematics.lower,
            entry.kinematics.upper,
            replace(p.planner, seed=p.seed),
        )
        stages["planning"] = path.planning_seconds
        stages["simplify"] = path.simplify_seconds
        if not path.success:
            return MotionResult(
                False,
                RejectionCode.PLANNING_TIMEOUT,
                path.reason,
                stage_seconds=stages,
                planning_seconds=path.planning_seconds,
            )
        approach = approaches[path.goal_index]
        q_goal = approach[-1] if approach is not None else goals[path.goal_index]
        pieces = [_Piece(path.path, TRANSIT)]
        if approach is not None:
            slowest = approach_distance / p.approach_speed if p.approach_speed > 0 else 0.0
            scale = p.approach_velocity_scale
            pieces.append(_Piece(approach, "approach", CheckMode.APPROACH, scale, slowest))
        trajectory, code, text = self._timed_and_checked(arm, checker, pieces, stages)
        if trajectory is None:
            return MotionResult(False, code, text, None, q_goal, stages, path.planning_seconds)
        relaxed = " (without padding)" if mode is CheckMode.EXACT else ""
        message = (
            f"planned {trajectory.duration:.2f} s trajectory{relaxed}: "
            f"{len(path.path)} waypoints"
            + (f" + {len(approach) - 1}-step approach" if approach is not None else "")
            + f", OMPL {1e3 * path.planning_seconds:.0f} ms"
        )
        return MotionResult(
            True, RejectionCode.NONE, message, trajectory, q_goal, stages, path.planning_seconds
        )
