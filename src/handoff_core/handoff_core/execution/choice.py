"""Which planned grasps can carry out the whole handoff: checks made before moving.

Algorithm 1 ranks grasp pairs by quality alone: the hander grasp's IK is checked only
on the table, the receiver's not at all (thesis §3.2.2), and the pair only in its final
grasping state (the hull test of §3.3.2). Before an arm moves, the executive asks here
whether a candidate can also do what comes after it:

- `presentable`: the hander, holding the object with that grasp, has a collision-free
  IK solution at the handoff pose, and one `retreat_distance` back along its palm axis;
- `receivable`: at least one of the grasp's planned receivers has a receiver IK solution
  at the handoff pose (palm and pre-grasp) and can set the object down (a look-ahead: the
  receivers actually tried are searched again for the grasp as it is held);
- `receiver_order`: the receiver grasps with a receiver IK solution where the object is
  held, in q_r order, those that can set it down first;
- `release_height`: how low above its final pose (or a pose equivalent to it under the
  object's symmetries: a cube may be set down on any face; a ball resting on any point,
  `round_targets`) the receiver can let the object go without its opening hand touching
  the table (None: the fingers are under the object, it cannot be set down);
- `sweep_conflict`: a hand's fingers sweeping from one posture to another (the
  receiver's closing, the hander's opening) against the other arm and hand,
  `curl_conflict`: the receiver's fingers closing on once the hander lets go, and
  `retreat_conflict`: the hander's straight retreat against the receiver holding the
  object; together with the planner's approach check they are §3.3.2's condition: "no
  collision between them occur either in the grasping state, the approaching of the
  receiving manipulator, or on the retracting of the hander manipulator".

All checks are geometric (coal, the planners' collision models), not physical. The
sweeps keep a margin of `ExecutionParams.sweep_padding` from the other arm: the closed
postures they start or end at are the planned ones, which the fingers reach only
approximately.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from handoff_core.execution.attached import HandModels, HandState
from handoff_core.execution.final_pose import equivalent_poses, symmetries
from handoff_core.execution.params import ExecutionParams
from handoff_core.finger_sweep import sweep_postures
from handoff_core.motion.collision import CheckMode
from handoff_core.motion.types import WorldState
from handoff_core.object_symmetry import is_round, rotation_taking, round_directions
from handoff_core.objects import GraspObject
from handoff_core.results import RankedGrasp, ReceiverPair, RejectionCode
from handoff_core.transforms import invert_pose, make_pose, rpy_to_matrix

RELEASE_STEP = 0.005
"""Height step [m] of the release-height search."""
ROUND_TILTS = 6
"""A round object's resting directions tried per release (`GraspChecks.round_targets`)."""
ROUND_YAWS = (0.0, 2.0 * np.pi / 3.0, -2.0 * np.pi / 3.0)
"""Turns [rad] about world z tried for each resting direction of a round object."""


@dataclass(frozen=True)
class Release:
    """Where the receiver lets the object go: `height` [m] of the object above its final
    pose X_WO_final (one of the poses equivalent to the scene's), the receiver's joints q
    there [rad]."""

    height: float
    q: np.ndarray
    X_WO_final: np.ndarray


class GraspChecks:
    """The checks above for one object in one scene (arms "hander" and "receiver")."""

    def __init__(
        self,
        hands: HandModels,
        obj: GraspObject,
        params: ExecutionParams,
        X_WO_target: np.ndarray,
        hander: str = "hander",
        receiver: str = "receiver",
    ) -> None:
        self.hands = hands
        self.motion = hands.planner
        self.scene = self.motion.scene
        self.obj = obj
        self.params = params
        self.X_WO_target = X_WO_target
        self.rotations = symmetries(obj)
        self.round = is_round(obj)
        self.targets = equivalent_poses(X_WO_target, self.rotations)
        self.hander, self.receiver = hander, receiver

    def _X_B(self, arm: str, X_W: np.ndarray) -> np.ndarray:
        return invert_pose(self.scene.arm(arm).X_WB) @ X_W

    def held(self, q_fingers: np.ndarray, X_OG: np.ndarray) -> HandState:
        """A hand closed at q_fingers holding the object at X_OG (palm in the object frame)."""
        return HandState(q_fingers, self.obj.mesh, invert_pose(X_OG), self.obj.name)

    def presentable(self, grasp: RankedGrasp) -> bool:
        """The hander can present the object with this grasp and retreat from it.

        At the handoff pose X_WO_handoff X_OG it has a collision-free IK solution holding
        the object (planned closed fingers, the receiver at home), and an IK solution with
        the palm `retreat_distance` back along its axis.
        """
        g = grasp.hander
        kin = self.motion.arm(self.hander).kinematics
        X_BG = self._X_B(self.hander, self.scene.X_WO_handoff @ g.X_OG)
        rng = np.random.default_rng(grasp.rank)
        ik = kin.ik(X_BG, restarts=8, rng=rng)
        if not ik.success:
            return False
        X_BP = X_BG.copy()
        X_BP[:3, 3] -= self.params.retreat_distance * X_BG[:3, 2]
        if not kin.ik(X_BP, q_seed=ik.q, restarts=8, rng=rng).success:
            return False
        planner = self.hands.with_hands({self.hander: self.held(g.q_fingers, g.X_OG)})
        checker = planner.checker(self.hander, self.motion.home_world())
        return checker.is_valid(ik.q, CheckMode.EXACT)

    def receivable(self, grasp: RankedGrasp) -> bool:
        """One of the grasp's planned receivers can take the object at the handoff pose
        (receiver IK for its palm and its pre-grasp) and set it down (`release_height`)."""
        kin = self.motion.arm(self.receiver).kinematics
        gripper = self.hands.grippers[self.receiver]
        rng = np.random.default_rng(grasp.rank)
        for i, pair in enumerate(grasp.receivers):
            g = pair.receiver
            X_BG = self._X_B(self.receiver, self.scene.X_WO_handoff @ g.X_OG)
            ik = kin.ik(X_BG, restarts=4, rng=rng)
            if not ik.success:
                continue
            X_BP = X_BG.copy()
            X_BP[:3, 3] -= self.params.approach_distance * X_BG[:3, 2]
            if not kin.ik(X_BP, q_seed=ik.q, restarts=4, rng=rng).success:
                continue
            q_release = gripper.joint_positions(g.amplitudes)
            if self.release_height(self.held(g.q_fingers, g.X_OG), q_release, i) is not None:
                return True
        return False

    def release_height(
        self,
        hand: HandState,
        q_release: np.ndarray,
        seed: int = 0,
        targets: list[np.ndarray] | None = None,
    ) -> Release | None:
        """The lowest release of the receiver's hand above the final pose, or None.

        Heights h run from `release_height` to `max_release_height` in RELEASE_STEP
        steps, and for each every pose equivalent to the final one under the object's
        symmetries (`final_pose`, the literal pose first; a round object's
        `round_targets` for this hand); the first (h, pose) at which the
        receiver has an IK solution q for its palm with the object (held at hand.X_GO)
        at the pose raised by h + `release_clearance`, and its hand is free of the table
        and the hander at home while the fingers open from hand.q_fingers to
        the more open of hand.q_fingers and q_release per joint
        (`GripperModel.more_open`: no joint closes further), is the release. None
        when no height up to the highest allows it (the fingers are under the object).
        targets: the final poses to consider (default: all the equivalent ones).
        """
        p = self.params
        kin = self.motion.arm(self.receiver).kinematics
        q0 = np.asarray(hand.q_fingers, dtype=float)
        q1 = self.hands.grippers[self.receiver].more_open(q0, q_release)
        world = self.motion.home_world()
        postures = sweep_postures(q0, q1, p.sweep_samples)
        checkers: list = [None] * len(postures)  # built when first asked, in sweep order

        def free(q_arm: np.ndarray) -> bool:
            for k, q in enumerate(postures):
                if checkers[k] is None:
                    hands = self.hands.with_hands({self.receiver: replace(hand, q_fingers=q)})
                    checkers[k] = hands.checker(self.receiver, world)
                if not checkers[k].is_valid(q_arm, CheckMode.EXACT):
                    return False
            return True

        X_OG = invert_pose(hand.X_GO)
        if targets is None:
            targets = self.round_targets(X_OG) if self.round else self.targets
        rng = np.random.default_rng(seed)
        for h in np.arange(p.release_height, p.max_release_height + 1e-9, RELEASE_STEP):
            for X_WO_final in targets:
                X_WO = X_WO_final.copy()
                X_WO[2, 3] += h + p.release_clearance
                ik = kin.ik(self._X_B(self.receiver, X_WO @ X_OG), restarts=4, rng=rng)
                if ik.success and free(ik.q):
                    return Release(float(h), ik.q, X_WO_final)
        return None

    def round_targets(self, X_OG: np.ndarray) -> list[np.ndarray]:
        """Final poses of a round object held at X_OG: at the scene's final position,
        resting with world up along -z_G in O (the palm straight above the object, its
        fingers the highest they can be) or along the ROUND_TILTS - 1 `round_directions`
        nearest to it, each turned by the ROUND_YAWS about world z (for the arm's reach);
        the palm-down ones first."""
        down_O = -np.asarray(X_OG, dtype=float)[:3, 2]  # world up in O, palm above
        lattice = round_directions()
        nearest = lattice[np.argsort(-(lattice @ down_O))[: ROUND_TILTS - 1]]
        p_WO = self.X_WO_target[:3, 3]
        out = []
        for up_O in (down_O, *nearest):
            R_WO = rotation_taking(up_O, np.array([0.0, 0.0, 1.0]))
            for yaw in ROUND_YAWS:
                out.append(make_pose(rpy_to_matrix(np.array([0.0, 0.0, yaw])) @ R_WO, p_WO))
        return out

    def receiver_order(
        self, pairs: list[ReceiverPair], X_BO: np.ndarray
    ) -> tuple[list[int], int, list[int]]:
        """The receiver grasps worth planning, for the object at X_BO (receiver's base).

        Returns (order, n_placeable, unreachable): the indices of the grasps whose palm
        pose X_BO X_OG has a receiver IK solution, in q_r order with those that can place
        first (`release_height` with their planned closed posture), how many can place,
        and the indices of the grasps without IK solution.
        """
        gripper = self.hands.grippers[self.receiver]
        kin = self.motion.arm(self.receiver).kinematics
        rng = np.random.default_rng(0)
        placeable, others, unreachable = [], [], []
        for i, pair in enumerate(pairs):
            g = pair.receiver
            if not kin.ik(X_BO @ g.X_OG, restarts=8, rng=rng).success:
                unreachable.append(i)
                continue
            q_release = gripper.joint_positions(g.amplitudes)
            fits = self.release_height(self.held(g.q_fingers, g.X_OG), q_release, i) is not None
            (placeable if fits else others).append(i)
        return placeable + others, len(placeable), unreachable

    def sweep_conflict(
        self,
        arm: str,
        q_from: np.ndarray,
        q_to: np.ndarray,
        others: dict[str, HandState],
        positions: dict[str, np.ndarray],
    ) -> str:
        """Where `arm`'s fingers, sweeping from q_from to q_to (nj,) [rad] with the arms at
        `positions`, first come within `sweep_padding` of another arm or hand (`others`);
        "" when they never do. Only pairs of a finger with the other arm count: the rest
        of the arm does not move (the motion planner checked it), the table is not what
        the sweep is about and the object is what the fingers are meant to touch.
        """
        world = WorldState({n: np.asarray(q, dtype=float) for n, q in positions.items()})
        q_arm = world.arm_positions[arm]
        padded = replace(self.motion.params, padding=self.params.sweep_padding)
        fingers = set(self.hands.grippers[arm].link_names) - {self.hands.grippers[arm].palm_link}
        for q in sweep_postures(q_from, q_to, self.params.sweep_samples):
            planner = self.hands.with_hands({arm: HandState(q), **others}, padded)
            checker = planner.checker(arm, world, ignore=("table", "object"))
            hits = [
                f"{a} vs {b}"
                for a, b in checker.collisions(q_arm, CheckMode.FREE)
                if a in fingers and any(b.startswith(f"{o}/") for o in others)
            ]
            if hits:
                return ", ".join(hits[:4])
        return ""

    def curl_conflict(
        self, q_closed: np.ndarray, q_hander: np.ndarray, positions: dict[str, np.ndarray]
    ) -> str:
        """Where the receiver's fingers, closed at q_closed and closing on by
        `release_curl` once the hander lets go (`GripperModel.curled`), first come within
        `sweep_padding` of the hander's hand opened to q_hander or its arm; "" when they
        never do, or when `release_curl` is 0.

        The object sinks into the receiver's grip as the hander opens, and an
        under-actuated finger whose distal pad it leaves closes further: in the
        evaluation's sphere trials the receiver's index distal joint closed 0.65 rad
        after the hander's release and touched the hander's thumb.
        """
        angle = self.params.release_curl
        if angle <= 0:
            return ""
        q_curled = self.hands.grippers[self.receiver].curled(q_closed, angle)
        return self.sweep_conflict(
            self.receiver, q_closed, q_curled, {self.hander: HandState(q_hander)}, positions
        )

    def retreat_conflict(
        self,
        q_fingers: np.ndarray,
        receiver: HandState,
        positions: dict[str, np.ndarray],
        X_WO: np.ndarray,
    ) -> str | None:
        """Why the hander's straight retreat (`retreat_distance` back along its palm axis,
        fingers at q_fingers) is not free of the receiver's arm and hand at `positions` and
        of the object at X_WO (approach rules: the open fingers may graze it); "" when it
        is free, None when the hander has no straight retreat at all (no continuous IK).
        """
        kin = self.motion.arm(self.hander).kinematics
        X_BG = kin.fk(np.asarray(positions[self.hander], dtype=float))
        X_BP = X_BG.copy()
        X_BP[:3, 3] -= self.params.retreat_distance * X_BG[:3, 2]
        hands = {self.hander: HandState(q_fingers), self.receiver: receiver}
        world = WorldState(dict(positions), self.obj.mesh, X_WO, self.obj.name)
        move = self.hands.with_hands(hands).plan_cartesian(
            self.hander, X_BP, world, segment="retreat", keep_start_contacts=False
        )
        if move.code is RejectionCode.CARTESIAN_IK:
            return None
        return "" if move.success else move.message
