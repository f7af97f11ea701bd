"""A gripper's fingers in PyBullet: pre-shape, open, close until stall (any description).

Each finger has one motor; the simulation drives its joints with PyBullet velocity
motors whose torque (or force) limits are the finger's force budget. The KG-3's
under-actuated two-joint fingers:

- tau_p = F * (l_p + r_d) on the proximal joint and tau_d = F * r_d on the distal joint,
  with l_p the proximal phalanx length (joint to joint) and r_d the distance of the
  distal pad centre from the distal joint (both from the gripper description). With these
  limits a stalled, straight finger presses its distal pad centre with the force F [N]:
  F is the per-finger force limit (GripperCommand.max_effort; by default the gripper's
  rated grip force shared by its fingers).
- Closing: the proximal motor turns at `closing_speed` [rad/s]; while the proximal joint
  moves freely the distal joint follows at `free_coupling` times that rate (the spring
  keeps the tip nearly straight, gripper yaml `underactuation`); once the proximal
  phalanx is blocked (by a contact or its limit) the distal joint closes at the full rate
  until it is blocked too. Blocked joints keep pressing with their torque limit: the
  finger stalls on the object, as the real KG-3 does, and holds it by those forces only.
- The gripper has stalled when no finger joint advanced by `stall_speed` * `stall_time`
  over the last `stall_time` window (joints at their closing limit count as stalled),
  or when `close_timeout` passed (`timed_out`).

With the KG-3 description (l_p = 0.044 m, r_d = 0.022 m) and F = 40 N / 3 = 13.3 N (the
gripper yaml's `grip_force` over three fingers) the limits are tau_p = 0.88 N m and
tau_d = 0.29 N m, below the 2 N m joint effort of the URDF.

One-joint fingers (`Underactuation.distal` -1, from a URDF-backed description): a
prismatic joint (a parallel jaw's finger) closes at `linear_speed` [m/s] with the force
limit F itself [N], so a stalled jaw presses each pad with F (the description's
`grip_force` over its fingers: 70 N / 2 for a 70 N jaw); a revolute one with the torque
F r, r the pad contact's distance from the joint axis. Each finger closes in its
direction (`Underactuation.direction`: +1 towards its upper limit, -1 towards its
lower one); speeds of prismatic joints are judged against `stall_speed` scaled by
`linear_speed / closing_speed`, and their limit margin likewise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoff_core.errors import GripperError
from handoff_core.gripper import GripperModel

IDLE, SHAPING, CLOSING, HOLDING = "idle", "shaping", "closing", "holding"


@dataclass(frozen=True)
class GripperParams:
    """Closing behaviour: speeds [rad/s; m/s prismatic], stall detection [rad/s, s],
    timeout [s]."""

    closing_speed: float = 1.0
    linear_speed: float = 0.05  # [m/s], prismatic finger joints
    stall_speed: float = 0.05
    stall_time: float = 0.1
    min_close_time: float = 0.15
    close_timeout: float = 4.0
    shaping_force: float = 2.0


@dataclass(frozen=True)
class FingerGeometry:
    """Per finger: proximal/distal joint names (distal None: a one-joint finger), l_p [m],
    r_d [m] (for a one-joint revolute finger: its pad's lever about the joint), free
    coupling [-], closing direction (+1 / -1) and whether the motor joint is prismatic."""

    proximal: list[str]
    distal: list[str | None]
    proximal_length: np.ndarray
    distal_pad: np.ndarray
    free_coupling: np.ndarray
    direction: np.ndarray | None = None
    prismatic: np.ndarray | None = None

    @classmethod
    def from_model(cls, gripper: GripperModel) -> FingerGeometry:
        """Read the finger levers from the description (joint origins, pad contacts)."""
        ua = gripper.underactuation
        prox = [gripper.joint_names[i] for i in ua.proximal]
        dist = [gripper.joint_names[i] if i >= 0 else None for i in ua.distal]
        l_p, r_d = [], []
        for jp, jd in zip(ua.proximal, ua.distal, strict=True):
            joint = gripper.joints[jd if jd >= 0 else jp]
            l_p.append(float(np.linalg.norm(joint.X_PJ[:3, 3])) if jd >= 0 else 0.0)
            pads = [
                float(np.linalg.norm(gripper.p_LC[c][[0, 1]]))
                for c, link in enumerate(gripper.contact_links)
                if link == joint.child
            ]
            if not pads and joint.kind != "prismatic":
                raise GripperError(
                    f"{gripper.source}: no virtual contact on distal link {joint.child!r}"
                )
            r_d.append(pads[0] if pads else 0.0)
        prismatic = np.array([gripper.joints[j].kind == "prismatic" for j in ua.proximal])
        return cls(
            prox,
            dist,
            np.array(l_p),
            np.array(r_d),
            np.asarray(ua.free_coupling),
            np.asarray(ua.direction, dtype=float),
            prismatic,
        )

    def torque_limits(self, finger_force: float) -> tuple[np.ndarray, np.ndarray]:
        """(tau_p, tau_d) per finger [N m; N for a prismatic motor] for a force F [N]."""
        tau_p = finger_force * (self.proximal_length + self.distal_pad)
        if self.prismatic is not None:
            tau_p = np.where(self.prismatic, finger_force, tau_p)
        return tau_p, finger_force * self.distal_pad


@dataclass(frozen=True)
class GripperReport:
    """Outcome of a gripper command: joint positions [rad], contacts with the object."""

    success: bool
    message: str
    joint_names: list[str]
    positions: np.ndarray
    contact_links: list[str]

    @property
    def contact_count(self) -> int:
        return len(self.contact_links)


class GripperController:
    """Drives the finger joints of one `SimArm`; call `step(dt)` once per physics step.

    Joint speeds are judged over windows of `stall_time` (mean speed = change of angle /
    window): the light finger links chatter in contact, so instantaneous joint velocities
    say little about whether a finger still advances.
    """

    def __init__(
        self, arm, gripper: GripperModel, rated_finger_force: float, params: GripperParams
    ) -> None:
        self.arm, self.client = arm, arm.client
        self.params = params
        self.geometry = FingerGeometry.from_model(gripper)
        self.rated_finger_force = rated_finger_force
        self.finger_force = rated_finger_force
        idx = arm.joint_index
        self._prox = [idx[n] for n in self.geometry.proximal]
        self._dist = [None if n is None else idx[n] for n in self.geometry.distal]
        order = {j: k for k, j in enumerate(arm.finger_indices)}
        self._kp = [order[j] for j in self._prox]
        self._upper = gripper.joint_upper.copy()
        self._lower = gripper.joint_lower.copy()
        # per finger joint: the closing direction and the speed scale (1, or linear/angular)
        self._sign = np.ones(len(arm.finger_indices))
        self._scale = np.ones(len(arm.finger_indices))
        for f, jp in enumerate(self._prox):
            joints = [jp] + ([] if self._dist[f] is None else [self._dist[f]])
            for j in joints:
                self._sign[order[j]] = self.geometry.direction[f]
        for k, jt in enumerate(gripper.joints):
            if jt.kind == "prismatic":
                self._scale[k] = params.linear_speed / params.closing_speed
        self.q_open = gripper.q_open.copy()
        self.state = IDLE
        self.timed_out = False
        self._elapsed = 0.0
        self._window = 0.0
        self._window_q = self.q_open.copy()
        self._blocked = np.zeros(len(self._prox), dtype=bool)
        self._settled = False
        self._target = self.q_open.copy()
        self.shape(self.q_open)

    # ------------------------------------------------------------------ commands
    def shape(self, q: np.ndarray) -> None:
        """Move the fingers to the posture q (nj,) [rad] (pre-grasp or open) and keep it."""
        self._target = np.asarray(q, dtype=float).copy()
        self.state = SHAPING
        self._restart()
        for j, target in zip(self.arm.finger_indices, self._target, strict=True):
            self.client.setJointMotorControl2(
                self.arm.id,
                j,
                self.client.POSITION_CONTROL,
                targetPosition=float(target),
                force=self.params.shaping_force,
                maxVelocity=self.params.closing_speed,
            )

    def open(self) -> None:
        """Open the fingers (to the description's open posture)."""
        self.shape(self.q_open)

    def close(self, finger_force: float | None = None) -> None:
        """Start closing until stall with the per-finger force F [N] (None or <= 0: rated)."""
        f = self.rated_finger_force if finger_force is None or finger_force <= 0 else finger_force
        if not np.isfinite(f):
            raise GripperError(f"finger force must be finite, got {finger_force!r}")
        self.finger_force = float(f)
        self.state = CLOSING
        self._restart()
        self._command()

    def _restart(self) -> None:
        self.timed_out = False
        self._elapsed = 0.0
        self._window = 0.0
        self._window_q = self.positions()
        self._blocked[:] = False
        self._settled = False

    # ------------------------------------------------------------------ simulation
    def _command(self) -> None:
        """Velocity motors: proximal at the closing speed, distal coupled or at full speed."""
        tau_p, tau_d = self.geometry.torque_limits(self.finger_force)
        for f in range(len(self._prox)):
            w = self.geometry.direction[f] * self.params.closing_speed
            if self.geometry.prismatic[f]:
                w = self.geometry.direction[f] * self.params.linear_speed
            rate = w if self._blocked[f] else self.geometry.free_coupling[f] * w
            motors = [(self._prox[f], w, tau_p[f])]
            if self._dist[f] is not None:
                motors.append((self._dist[f], rate, tau_d[f]))
            for joint, speed, torque in motors:
                self.client.setJointMotorControl2(
                    self.arm.id,
                    joint,
                    self.client.VELOCITY_CONTROL,
                    targetVelocity=speed,
                    force=float(torque),
                )

    def step(self, dt: float) -> None:
        """Advance the controller by one physics step of `dt` [s]."""
        if self.state == IDLE:
            return
        p = self.params
        self._elapsed += dt
        self._window += dt
        if self._window < p.stall_time:
            return
        q = self.positions()
        speed = np.abs(q - self._window_q) / self._window / self._scale
        # joints not at their closing limit (the upper one, or the lower one closing down)
        margin = 1e-2 * self._scale
        free = np.where(self._sign > 0, q < self._upper - margin, q > self._lower + margin)
        self._window, self._window_q = 0.0, q
        if self.state == SHAPING:
            self._settled = bool(np.all(speed < p.stall_speed))
            return
        advancing = (speed >= p.stall_speed) & free
        proximal_stopped = ~advancing[self._kp]
        if self.state == CLOSING and np.any(proximal_stopped & ~self._blocked):
            self._blocked |= proximal_stopped
            self._command()
        finished = not advancing.any() or self._elapsed >= p.close_timeout
        if self.state == CLOSING and self._elapsed >= p.min_close_time and finished:
            self.timed_out = bool(advancing.any())
            self.state = HOLDING

    @property
    def done(self) -> bool:
        """The last command has finished: fingers stalled (closing) or posture reached."""
        if self.state == CLOSING:
            return False
        if self.state == SHAPING:
            q = self.positions()
            reached = np.all(np.abs(q - self._target) < 0.02)
            still = self._elapsed >= self.params.min_close_time and np.array_equal(
                q, self._window_q
            )
            return bool(reached or still or self._elapsed >= self.params.close_timeout)
        return True

    def positions(self) -> np.ndarray:
        """Finger joint angles (nj,) [rad] in the description's joint order."""
        states = self.client.getJointStates(self.arm.id, self.arm.finger_indices)
        return np.array([s[0] for s in states])
