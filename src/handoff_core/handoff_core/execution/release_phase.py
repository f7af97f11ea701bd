"""Steps 4 and 5 of the executed handoff: the hander's release and retreat, then the
receiver's place (items 4 and 5 of the `executive` module docstring), the part of
`executive.HandoffExecutive` after the receiver holds the object.

`ReleasePhase` is a mixin of `HandoffExecutive`: it uses the executive's world, motion
and bookkeeping methods and attributes (`world`, `checks`, `_plan`, `_begin`, ...).
"""

from __future__ import annotations

import math
import time

import numpy as np

from handoff_core.execution.choice import Release
from handoff_core.execution.codes import HANDER, RECEIVER, HandoffFailure, Phase, PhaseFailedError
from handoff_core.execution.final_pose import pose_error
from handoff_core.results import RejectionCode
from handoff_core.transforms import invert_pose, make_pose


class ReleasePhase:
    """Steps 4 and 5 of `HandoffExecutive` (a mixin of it)."""

    def _release_retreat(self) -> None:
        p, r = self.params, self._begin(Phase.RELEASE_RETREAT)
        self.world.hold(RECEIVER)
        # open to the pre-shape the hander approached with: clear of the object and no
        # wider (a joint that stalled more open stays), so the fingers sweep least
        q_release = self.hands.grippers[HANDER].more_open(
            self.world.finger_positions(HANDER), self.pre_shape[HANDER]
        )
        r.numbers["release_opening"] = self._open_until_free(HANDER, q_release)
        self._wait(p.hold_time)
        self._check_robots(HandoffFailure.HANDER_RETREAT_COLLISION, "hander's release")
        if self.world.stats().support_touched or not self._contacts(RECEIVER):
            raise PhaseFailedError(
                HandoffFailure.RECEIVER_GRASP_FAILED,
                "the receiver did not hold the object once the hander let go",
            )
        self._check_held(RECEIVER, HandoffFailure.RECEIVER_GRASP_FAILED, "hander's release")
        hands = {HANDER: self._hand(HANDER, held=False), RECEIVER: self._hand(RECEIVER, held=False)}
        X_BP, state = self._palm_back(HANDER, p.retreat_distance), self._state(with_object=True)
        move = self._plan(HANDER, "cartesian", X_BP, state, hands=hands, segment="retreat")
        if move.code is RejectionCode.CARTESIAN_IK:  # near a singularity: allow faster joints
            move = self._plan(
                HANDER,
                "cartesian",
                X_BP,
                state,
                hands=hands,
                segment="retreat",
                joint_step_scale=2.0,
            )
        if move.code is RejectionCode.CARTESIAN_IK:  # no straight line: any free path there
            free = self._plan(HANDER, "pose", X_BP, state, hands=hands)
            move = free if free.success else move
        if move.success:
            self._execute(HANDER, move.trajectory, "retreat")
            self._check_robots(HandoffFailure.HANDER_RETREAT_COLLISION, "hander's retreat")
        elif move.code is RejectionCode.CARTESIAN_IK:
            self._receiver_withdraws(move.message)
        else:
            raise PhaseFailedError(
                HandoffFailure.HANDER_RETREAT_COLLISION, f"no straight retreat: {move.message}"
            )
        r.numbers["receiver_withdrew"] = float(not move.success)
        hands = {HANDER: self._hand(HANDER, held=False), RECEIVER: self._hand(RECEIVER, held=True)}
        t = time.perf_counter()
        home = self._plan(
            HANDER,
            "joints",
            np.asarray(self.motion.arm(HANDER).home, dtype=float),
            self._state(with_object=False),
            hands=hands,
        )
        r.numbers["planning_time"] = time.perf_counter() - t
        if not home.success:
            raise PhaseFailedError(
                HandoffFailure.NO_HANDER_MOTION, f"no path home for the hander: {home.message}"
            )
        self._execute(HANDER, home.trajectory, "home")
        self._check_robots(HandoffFailure.HANDER_RETREAT_COLLISION, "hander's way home")
        self._check_support(HandoffFailure.OBJECT_DROPPED, "hander's retreat")
        self._check_held(RECEIVER, HandoffFailure.RECEIVER_GRASP_FAILED, "hander's retreat")
        self._finish("hander released the object and went home")

    def _receiver_withdraws(self, why: str) -> None:
        """The hander has no straight retreat: the receiver takes the object away along its
        own palm axis (the object attached, the open hander as obstacle)."""
        hands = {HANDER: self._hand(HANDER, held=False), RECEIVER: self._hand(RECEIVER, held=True)}
        move = self._plan(
            RECEIVER,
            "cartesian",
            self._palm_back(RECEIVER, self.params.retreat_distance),
            self._state(with_object=False),
            hands=hands,
            segment="withdraw",
            **self._carry_scales(),
        )
        if not move.success:
            code = (
                HandoffFailure.NO_HANDER_MOTION
                if move.code is RejectionCode.CARTESIAN_IK
                else HandoffFailure.HANDER_RETREAT_COLLISION
            )
            raise PhaseFailedError(
                code,
                f"no straight retreat for the hander ({why}), and the receiver cannot "
                f"withdraw the object: {move.message}",
            )
        self._execute(RECEIVER, move.trajectory, "withdraw")
        self._check_robots(HandoffFailure.HANDER_RETREAT_COLLISION, "receiver's withdrawal")

    # 5. place
    def _release(self, X_WO_final: np.ndarray | None = None) -> Release:
        """Where the receiver lets go, for its hand as it holds the object now (at the
        final pose X_WO_final, default: any pose equivalent to the scene's; a round
        object at X_WO_final's place as it is held now, the hand kept as it is)."""
        if X_WO_final is not None and self.checks.round:
            X_WO_final = make_pose(self.world.object_pose()[:3, :3], X_WO_final[:3, 3])
        release = self.checks.release_height(
            self._hand(RECEIVER, held=True),
            self.pre_shape[RECEIVER],
            targets=None if X_WO_final is None else [X_WO_final],
        )
        if release is None:
            raise PhaseFailedError(
                HandoffFailure.PLACE_FAILED,
                f"the receiver's hand cannot release the object within "
                f"{100 * self.params.max_release_height:.0f} cm of the final pose without "
                "touching the table (its fingers are under the object)",
            )
        return release

    def _place(self) -> None:
        p, r = self.params, self._begin(Phase.PLACE)
        release = self._release()
        X_WO_above = release.X_WO_final.copy()
        X_WO_above[2, 3] += release.height + p.release_clearance + p.place_height
        hand = self._hand(RECEIVER, held=True)
        t = time.perf_counter()
        result = self._plan(
            RECEIVER,
            "pose",
            self._X_B(RECEIVER, X_WO_above @ invert_pose(hand.X_GO)),
            self._state(with_object=False),
            hands={RECEIVER: hand},
            seeds=(release.q,),
            **self._carry_scales(),
        )
        r.numbers["planning_time"] = time.perf_counter() - t
        if not result.success:
            raise PhaseFailedError(
                HandoffFailure.NO_RECEIVER_MOTION,
                f"no receiver motion above the final pose: {result.message}",
            )
        self._execute(RECEIVER, result.trajectory, "carry")
        self._check_support(HandoffFailure.OBJECT_DROPPED, "receiver's carry")
        self._check_held(RECEIVER, HandoffFailure.OBJECT_DROPPED, "receiver's carry")
        self._check_robots(HandoffFailure.PLACE_FAILED, "receiver's carry")
        # the object may have moved in the hand during the carry: release as it is held now
        release = self._release(release.X_WO_final)
        r.numbers["release_height"] = release.height
        self.result.X_WO_target = release.X_WO_final
        hand = self._hand(RECEIVER, held=True)
        X_WO_release = release.X_WO_final.copy()
        X_WO_release[2, 3] += release.height + p.release_clearance
        X_BG_release = self._X_B(RECEIVER, X_WO_release @ invert_pose(hand.X_GO))
        state, held = self._state(with_object=False), {RECEIVER: hand}
        move = self._plan(
            RECEIVER,
            "cartesian",
            X_BG_release,
            state,
            hands=held,
            segment="descent",
            **self._carry_scales(),
        )
        r.numbers["descent_straight"] = float(move.success)
        if not move.success:  # no straight line down (IK branch, singularity): any free path
            move = self._plan(
                RECEIVER,
                "pose",
                X_BG_release,
                state,
                hands=held,
                seeds=(release.q,),
                **self._carry_scales(),
            )
        if not move.success:
            raise PhaseFailedError(
                HandoffFailure.NO_RECEIVER_MOTION, f"no descent to the release: {move.message}"
            )
        # the descent is the placing: from here the object may touch the table, and the
        # descent stops where it does (a guarded move)
        self.world.set_airborne(False)
        self._execute(RECEIVER, move.trajectory, "descent", guard_support=True)
        self._check_robots(HandoffFailure.PLACE_FAILED, "receiver's descent")
        self.world.hold(None)
        q_open = self.hands.grippers[RECEIVER].more_open(
            self.world.finger_positions(RECEIVER), self.pre_shape[RECEIVER]
        )
        self._gripper(RECEIVER, q_open)
        self._wait(p.hold_time)
        move = self._plan(
            RECEIVER,
            "cartesian",
            self._palm_back(RECEIVER, p.retreat_distance),
            self._state(with_object=True),
            hands={RECEIVER: self._hand(RECEIVER, held=False)},
            segment="withdraw",
        )
        if move.success:  # a hand that cannot withdraw stays open where it is
            self._execute(RECEIVER, move.trajectory, "withdraw")
        r.numbers["withdrawn"] = float(move.success)
        self._wait(p.place_settle_time)
        self._check_robots(HandoffFailure.PLACE_FAILED, "place")
        e_p, e_r = pose_error(
            self.world.object_pose(), self.X_WO_target, self.checks.rotations, self.checks.round
        )
        r.numbers["position_error"] = e_p
        r.numbers["rotation_error"] = e_r
        if e_p > p.position_tolerance or e_r > p.rotation_tolerance:
            raise PhaseFailedError(
                HandoffFailure.PLACE_FAILED,
                f"the object ended {100 * e_p:.1f} cm and {math.degrees(e_r):.1f} deg from the "
                f"final pose (tolerances {100 * p.position_tolerance:.0f} cm, "
                f"{math.degrees(p.rotation_tolerance):.0f} deg)",
            )
        self._finish(f"placed within {100 * e_p:.1f} cm and {math.degrees(e_r):.1f} deg")
