"""Step 3 of the executed handoff: the receiver's approach and grasp (item 3 of the
`executive` module docstring), the part of `executive.HandoffExecutive` that chooses a
receiving grasp for the object as it is held, plans the receiver to it, re-aims it at the
creeping object and closes its fingers.

`ReceiverPhase` is a mixin of `HandoffExecutive`: it uses the executive's world, motion
and bookkeeping methods and attributes (`world`, `checks`, `_plan`, `_begin`, ...).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from handoff_core.execution.attached import HandState
from handoff_core.execution.codes import HANDER, RECEIVER, HandoffFailure, Phase, PhaseFailedError
from handoff_core.execution.contact_margin import rim_margin
from handoff_core.execution.receiver_port import (
    ReceiverRequest,
    displacement_in_palm,
    warm_seeds,
)
from handoff_core.motion.pipeline import TRANSIT
from handoff_core.motion.types import MotionResult, WorldState
from handoff_core.params import ReceiverParams
from handoff_core.results import GraspResult, ReceiverPair, RejectionCode
from handoff_core.transforms import angle_between, invert_pose

COLLISION_REASONS = frozenset(
    {
        RejectionCode.GOAL_COLLISION,
        RejectionCode.APPROACH_COLLISION,
        RejectionCode.TRAJECTORY_COLLISION,
    }
)
"""Motion failures that mean "there is an IK solution, but it collides"."""

REAIM_LEVER = 0.05
"""m: the lever that turns the receiver's palm target turn [rad] into a length for
`ExecutionParams.reaim_tolerance` (a pad 5 cm from the palm axis)."""
REAIM_ROUNDS = 3
"""At most this many new motions re-aim the receiver at the creeping object."""

_NO_IK = MotionResult(False, RejectionCode.NO_IK, "no receiver IK solution for the palm pose")


class ReceiverPhase:
    """Step 3 of `HandoffExecutive` (a mixin of it)."""

    def _receiver_grasp(self) -> None:
        p, r = self.params, self._begin(Phase.RECEIVER_GRASP)
        t = time.perf_counter()
        # The object's pose is read from the simulator, in place of perception.
        X_BO = self._X_B(RECEIVER, self.world.object_pose())
        state = self._state(with_object=True)
        hander = self._hand(HANDER, held=False)
        rounds = p.receiver_rounds if p.replan_receivers else 1
        chosen, attempts, later = None, [], []
        n_candidates = n_placeable = 0
        for round_ in range(rounds):
            pairs = self._receiver_pairs(round_)
            order, placeable, unreachable = self.checks.receiver_order(pairs, X_BO)
            n_candidates += len(pairs)
            n_placeable += placeable
            attempts += [((round_, k), HandoffFailure.NONE, _NO_IK) for k in unreachable]
            later += [(round_, k, pairs[k]) for k in order[placeable:]]
            for k in order[:placeable]:
                self._check_cancel()
                chosen = self._try_receiver(pairs[k], (round_, k), X_BO, state, hander, attempts)
                if chosen is not None:
                    break
            if chosen is not None:
                break
        for round_, k, pair in later if chosen is None else ():
            chosen = self._try_receiver(pair, (round_, k), X_BO, state, hander, attempts)
            if chosen is not None:
                break
        r.numbers.update(
            planning_time=time.perf_counter() - t,
            receiver_candidates=n_candidates,
            placeable_candidates=n_placeable,
            attempts=len(attempts),
        )
        if chosen is None:
            raise self._no_receiver(attempts)
        pair, q_pre, res = chosen
        (round_, i), _, _ = attempts[-1]
        self.result.receiver_index = r.numbers["receiver_index"] = i
        self.result.receiver_round = r.numbers["receiver_round"] = round_
        r.numbers["receiver_q_r"] = pair.pair_quality
        r.numbers["receiver_rim_margin"] = self._rim_margin(pair)
        self.pre_shape[RECEIVER] = q_pre
        self._gripper(RECEIVER, q_pre)
        self._approach_receiver(self._palm_target(pair), q_pre, res.trajectory, X_BO)
        self._check_robots(HandoffFailure.RECEIVER_APPROACH_COLLISION, "receiver's approach")
        self._gripper(RECEIVER)
        self._wait(p.hold_time)
        self._check_robots(HandoffFailure.RECEIVER_APPROACH_COLLISION, "receiver's closing")
        self._check_support(HandoffFailure.OBJECT_DROPPED, "receiver's grasp")
        if not self._contacts(RECEIVER):
            raise PhaseFailedError(
                HandoffFailure.RECEIVER_GRASP_FAILED,
                "the receiver's fingers stalled without touching the object",
            )
        self._finish(
            f"receiver grasp {i} (q_r {pair.pair_quality:.3f}) closed on "
            f"{len(self._contacts(RECEIVER))} links",
        )

    def _approach_receiver(
        self, X_OG: np.ndarray, q_pre: np.ndarray, trajectory, X_BO: np.ndarray
    ) -> None:
        """Move the receiver to its grasp X_OG (in O) along `trajectory`, planned for the
        object at X_BO (its base frame), re-aimed at the object where it is each time the
        receiver reaches a pre-grasp.

        The object creeps in the hander's under-actuated fingers while the receiver
        moves (traced on the large cylinder: 16 mm and 3 deg during one transit; the
        receiver's thumb, arriving where its pad was planned to rest, pushed the object
        5 cm along the hander's fingers and the receiver closed on nothing). When the
        grasp's palm target has moved by more than `reaim_tolerance` [m] (or turned by
        more than reaim_tolerance / REAIM_LEVER rad) since the motion was planned, the
        receiver moves to the pre-grasp and approach of X_BO_now X_OG instead (a new
        motion from where it is, both hands as they are), up to REAIM_ROUNDS times; the
        last planned approach runs when the object has stopped moving, when a new motion
        fails, or when the trajectory has no approach segment.
        """
        p, numbers = self.params, self.record.numbers
        if not math.isfinite(p.reaim_tolerance) or trajectory.segment_time("approach") is None:
            self._execute(RECEIVER, trajectory, "approach")
            return
        numbers["reaimed"] = 0.0
        for round_ in range(REAIM_ROUNDS + 1):
            self._execute(RECEIVER, trajectory.segment(TRANSIT), "transit")
            X_BO_now = self._X_B(RECEIVER, self.world.object_pose())
            shift, turn = displacement_in_palm(X_BO @ X_OG, X_BO_now @ X_OG)
            numbers.update(reaim_shift=shift, reaim_turn=turn)
            if round_ == REAIM_ROUNDS or max(shift, turn * REAIM_LEVER) <= p.reaim_tolerance:
                break
            hands = {RECEIVER: HandState(q_pre), HANDER: self._hand(HANDER, held=False)}
            move = self._plan(
                RECEIVER,
                "pose",
                X_BO_now @ X_OG,
                self._state(with_object=True),
                hands=hands,
                approach_distance=p.approach_distance,
            )
            if not move.success or move.trajectory.segment_time("approach") is None:
                break
            trajectory, X_BO = move.trajectory, X_BO_now
            numbers["reaimed"] = float(round_ + 1)
        self._execute(RECEIVER, trajectory.segment("approach"), "approach")

    def _try_receiver(
        self,
        pair: ReceiverPair,
        label: tuple[int, int],
        X_BO: np.ndarray,
        state: WorldState,
        hander: HandState,
        attempts: list,
    ) -> tuple[ReceiverPair, np.ndarray, MotionResult] | None:
        """Plan the receiver to one grasp and check the pair's sweeps (module docstring).

        Appends (label, failure code, result) to `attempts`; returns (pair, pre-shape,
        result) when the grasp is usable, None otherwise.
        """
        self._check_cancel()
        p = self.params
        g = pair.receiver
        gripper = self.hands.grippers[RECEIVER]
        # the approach posture: the grasp's pre-shape, or fully open for a hand whose
        # description says so (`GripperDescription.approach_open`, a parallel jaw)
        q_pre = (
            gripper.q_open.copy()
            if gripper.approach_open
            else gripper.joint_positions(g.amplitudes)
        )
        X_BG = X_BO @ self._palm_target(pair)
        if p.receiver_avoids_hander:
            hands, blind = {RECEIVER: HandState(q_pre), HANDER: hander}, ()
        else:  # blind: the hander arm is no obstacle, the physics judges the approach
            hands, blind = {RECEIVER: HandState(q_pre)}, (HANDER,)
        res = self._plan(
            RECEIVER,
            "pose",
            X_BG,
            state,
            hands=hands,
            blind_to=blind,
            approach_distance=p.approach_distance,
        )
        code = HandoffFailure.NONE
        if res.success and p.receiver_avoids_hander:
            positions = {HANDER: state.arm_positions[HANDER], RECEIVER: res.q_goal}
            q_release = self.hands.grippers[HANDER].more_open(
                hander.q_fingers, self.pre_shape[HANDER]
            )
            closed = HandState(g.q_fingers)
            closing = self.checks.sweep_conflict(
                RECEIVER, q_pre, g.q_fingers, {HANDER: hander}, positions
            )
            opening = self.checks.sweep_conflict(
                HANDER, hander.q_fingers, q_release, {RECEIVER: closed}, positions
            )
            retreat = self.checks.retreat_conflict(q_release, closed, positions, state.X_WO)
            curl = (
                ""
                if closing or opening or retreat
                else self.checks.curl_conflict(g.q_fingers, q_release, positions)
            )
            if closing:
                code = HandoffFailure.RECEIVER_APPROACH_COLLISION
                res = MotionResult(
                    False, RejectionCode.COLLISION_WITH_HANDER, f"closing collides: {closing}"
                )
            elif opening or retreat or curl:
                code = HandoffFailure.HANDER_RETREAT_COLLISION
                what = (
                    f"the hander's opening collides: {opening}"
                    if opening
                    else f"the hander's retreat: {retreat}"
                    if retreat
                    else f"the receiver's fingers closing on at the release collide: {curl}"
                )
                res = MotionResult(False, RejectionCode.COLLISION_WITH_HANDER, what)
        elif res.code in COLLISION_REASONS and p.receiver_avoids_hander:
            # the hander in the way? the same request with the hander out of the scene
            blind = self._plan(
                RECEIVER,
                "pose",
                X_BG,
                state,
                hands={RECEIVER: HandState(q_pre)},
                blind_to=(HANDER,),
                approach_distance=p.approach_distance,
            )
            if blind.success:
                code = HandoffFailure.RECEIVER_APPROACH_COLLISION
        attempts.append((label, code, res))
        return (pair, q_pre, res) if res.success else None

    def _palm_target(self, pair: ReceiverPair) -> np.ndarray:
        """Where the receiver's palm goes to close (X_OG, in O): its planned grasp, moved
        back `receiver_standoff` [m] along the palm's approach axis z_G."""
        X_OG = np.array(pair.receiver.X_OG, dtype=float)
        X_OG[:3, 3] -= self.params.receiver_standoff * X_OG[:3, 2]
        return X_OG

    def _rim_margin(self, pair: ReceiverPair) -> float:
        """How far the receiver grasp's touching pad contacts are from an edge of the
        object's surface [m] (`contact_margin.rim_margin`)."""
        g = pair.receiver
        return rim_margin(self.obj.mesh, self.hands.grippers[RECEIVER], g.X_OG, g.q_fingers)

    def _held_grasp(self, hand: HandState) -> GraspResult:
        """The hander grasp as held (palm pose X_OG and finger joints measured), recording
        how far the object moved in the palm from the planned grasp."""
        planned = self.grasp.hander
        shift, turn = displacement_in_palm(invert_pose(planned.X_OG), hand.X_GO)
        self.result.object_shift_in_hand, self.result.object_turn_in_hand = shift, turn
        return replace(planned, X_OG=invert_pose(hand.X_GO), q_fingers=hand.q_fingers)

    def _receiver_pairs(self, round_: int = 0) -> list[ReceiverPair]:
        """The receiver grasps to try, best first: Algorithm 1 steps 4-5 re-run for the
        hander grasp as it is held (palm pose X_OG and finger joints measured in the
        simulator, K_r = `k_replan`, seed `seed + round_`) through the receiver port, or
        the plan's receivers (`replan_receivers` off). With `replan_warm` the first
        search starts from the plan's receivers moved by the object's displacement in the
        palm (`replan_fraction` of n_receiver iterations), later ones search cold; with
        `replan_ik` the receiver arm's IK at the object's pose is checked in the search."""
        p = self.params
        hand = self._hand(HANDER, held=True)
        held = self._held_grasp(hand)
        if not p.replan_receivers:
            self.result.receiver_sources.append("planned")
            return list(self.grasp.receivers)
        warm = ()
        if p.replan_warm and round_ == 0 and self.grasp.receivers:
            warm = warm_seeds(self.grasp.receivers, self.grasp.hander.X_OG, held.X_OG)
        n = p.n_receiver
        if warm:
            n = max(int(p.replan_fraction * n), ReceiverParams().n_chains)
        X_WO = self.world.object_pose()
        X_WO_handoff = self.result.X_WO_handoff  # G of eq 3.8 where the hander presents it
        p_WO = (self.scene.X_WO_handoff if X_WO_handoff is None else X_WO_handoff)[:3, 3]
        reply = self.receivers.evaluate(
            ReceiverRequest(
                self.obj,
                held,
                ReceiverParams(
                    n_iterations=n,
                    k=p.k_replan,
                    pool=2 * p.k_replan,
                    seed=p.seed + round_,
                    target_angle=angle_between(
                        p_WO - self.scene.arm(HANDER).X_WB[:3, 3],
                        p_WO - self.scene.arm(RECEIVER).X_WB[:3, 3],
                    ),
                    **{"object_density": p.sim.density, **p.receiver_overrides},
                ),
                warm,
                X_WO if p.replan_ik else None,
            )
        )
        self.result.receiver_sources.append("warm" if warm else "cold")
        self.record.numbers[f"replan_{round_}_time"] = reply.seconds
        self.record.numbers[f"replan_{round_}_iterations"] = n
        if not reply.pairs and reply.reason:
            self.progress(self.record.phase.value, f"receiver search {round_}: {reply.reason}")
        return reply.pairs

    @staticmethod
    def _no_receiver(attempts: list[tuple[int, HandoffFailure, MotionResult]]) -> PhaseFailedError:
        """The failure when no receiver grasp is usable: the code of the best-ranked grasp
        that has a motion but collides, else NO_RECEIVER_MOTION."""
        collided = [code for _, code, _ in attempts if code is not HandoffFailure.NONE]
        first = sorted(attempts, key=lambda a: a[1] is HandoffFailure.NONE)  # collisions first
        text = "; ".join(f"grasp {k} of search {n}: {res.message}" for (n, k), _, res in first[:3])
        if collided:
            return PhaseFailedError(
                collided[0],
                f"no usable receiver grasp: {len(collided)} of the {len(attempts)} tried have a "
                f"motion but collide with the hander's arm or hand: {text}",
                attempts=len(attempts),
            )
        return PhaseFailedError(
            HandoffFailure.NO_RECEIVER_MOTION,
            f"no receiver motion to any of the {len(attempts)} receiver grasps: {text}",
            attempts=len(attempts),
        )
