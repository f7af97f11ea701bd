"""One simulated JACO + KG-3 arm in PyBullet: joint bookkeeping, arm position control, state.

The arm is the same URDF the planners use (config/robots/jaco_kg3.urdf), loaded with a
fixed base at X_WB and the URDF inertias. Its six arm joints are position-controlled by
PyBullet's joint motors (an implicit PD constraint per joint) with the URDF effort limits
as the largest motor torques [N m] and the commanded velocity as feed-forward. The six
finger joints belong to the `GripperController`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoff_core.errors import SceneError
from handoff_core.gripper import GripperModel
from handoff_core.motion.limits import JointLimits
from handoff_core.transforms import make_pose, matrix_to_quat, quat_to_matrix

ARM_POSITION_GAIN = 0.3
"""PyBullet motor position gain [-] of the arm joints (fraction of the error corrected per step)."""
ARM_VELOCITY_GAIN = 1.0
"""PyBullet motor velocity gain [-] of the arm joints."""
JOINT_LIMIT_FORCE = 100.0
"""Largest force/torque [N, N m] PyBullet may apply to keep a joint within its limits."""


@dataclass(frozen=True)
class JointStateSnapshot:
    """Positions [rad], velocities [rad/s] and motor torques [N m] of named joints."""

    names: list[str]
    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray


class SimArm:
    """A URDF arm body: joint indices by name, arm motor commands, palm pose and contacts."""

    def __init__(
        self,
        client,
        name: str,
        urdf: str,
        X_WB: np.ndarray,
        gripper: GripperModel,
        arm_joint_names: list[str],
        acceleration_limits: np.ndarray | None = None,
        link_friction: float = 1.0,
    ) -> None:
        self.client = client
        self.name = name
        self.X_WB = np.asarray(X_WB, dtype=float)
        self.gripper = gripper
        self.id = client.loadURDF(
            str(urdf),
            self.X_WB[:3, 3].tolist(),
            matrix_to_quat(self.X_WB[:3, :3]).tolist(),
            useFixedBase=True,
            flags=client.URDF_USE_INERTIA_FROM_FILE,
        )
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        info: dict[str, tuple] = {}
        for j in range(client.getNumJoints(self.id)):
            ji = client.getJointInfo(self.id, j)
            jname, lname = ji[1].decode(), ji[12].decode()
            self.link_index[lname] = j
            if ji[2] in (client.JOINT_REVOLUTE, client.JOINT_PRISMATIC):
                self.joint_index[jname] = j
                info[jname] = ji
        missing = [n for n in [*arm_joint_names, *gripper.joint_names] if n not in self.joint_index]
        if missing:
            raise SceneError(f"{urdf}: arm {name!r} lacks the movable joints {missing}")
        if gripper.palm_link not in self.link_index:
            raise SceneError(f"{urdf}: no palm link {gripper.palm_link!r}")
        self.arm_joint_names = list(arm_joint_names)
        self.finger_joint_names = list(gripper.joint_names)
        self.joint_names = [*self.arm_joint_names, *self.finger_joint_names]
        self.arm_indices = [self.joint_index[n] for n in self.arm_joint_names]
        self.finger_indices = [self.joint_index[n] for n in self.finger_joint_names]
        self.palm_index = self.link_index[gripper.palm_link]
        self.gripper_links = {self.link_index[n] for n in gripper.link_names}
        self.arm_effort = np.array([info[n][10] for n in self.arm_joint_names])
        self.limits = JointLimits(
            self.arm_joint_names,
            np.array([info[n][8] for n in self.arm_joint_names]),
            np.array([info[n][9] for n in self.arm_joint_names]),
            np.array([info[n][11] for n in self.arm_joint_names]),
            None if acceleration_limits is None else np.asarray(acceleration_limits, dtype=float),
        )
        for j in range(-1, client.getNumJoints(self.id)):
            client.changeDynamics(self.id, j, lateralFriction=link_friction)
        for name in self.joint_names:  # stiff joint limits (the default ones give way)
            ji = info[name]
            client.changeDynamics(
                self.id,
                self.joint_index[name],
                jointLowerLimit=ji[8],
                jointUpperLimit=ji[9],
                jointLimitForce=JOINT_LIMIT_FORCE,
            )
        self._q_cmd = np.zeros(len(self.arm_indices))

    def arm_positions(self) -> np.ndarray:
        """Arm joint angles (6,) [rad]."""
        return np.array([s[0] for s in self.client.getJointStates(self.id, self.arm_indices)])

    def arm_velocities(self) -> np.ndarray:
        """Arm joint velocities (6,) [rad/s]."""
        return np.array([s[1] for s in self.client.getJointStates(self.id, self.arm_indices)])

    def state(self) -> JointStateSnapshot:
        """All joints (arm then fingers): positions, velocities, applied motor torques."""
        states = self.client.getJointStates(self.id, self.arm_indices + self.finger_indices)
        return JointStateSnapshot(
            list(self.joint_names),
            np.array([s[0] for s in states]),
            np.array([s[1] for s in states]),
            np.array([s[3] for s in states]),
        )

    def reset(self, q_arm: np.ndarray, q_fingers: np.ndarray) -> None:
        """Teleport the joints (at rest) and hold the arm there."""
        for j, v in zip(self.arm_indices, q_arm, strict=True):
            self.client.resetJointState(self.id, j, float(v))
        for j, v in zip(self.finger_indices, q_fingers, strict=True):
            self.client.resetJointState(self.id, j, float(v))
        self.command_arm(np.asarray(q_arm, dtype=float))

    def command_arm(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Position targets q (6,) [rad] with feed-forward velocities dq (6,) [rad/s]."""
        self._q_cmd = np.asarray(q, dtype=float).copy()
        dq = np.zeros(len(q)) if dq is None else np.asarray(dq, dtype=float)
        self.client.setJointMotorControlArray(
            self.id,
            self.arm_indices,
            self.client.POSITION_CONTROL,
            targetPositions=self._q_cmd.tolist(),
            targetVelocities=dq.tolist(),
            forces=self.arm_effort.tolist(),
            positionGains=[ARM_POSITION_GAIN] * len(q),
            velocityGains=[ARM_VELOCITY_GAIN] * len(q),
        )

    @property
    def commanded(self) -> np.ndarray:
        """The last arm position targets (6,) [rad]."""
        return self._q_cmd.copy()

    def palm_pose(self) -> np.ndarray:
        """X_WG (4, 4): the palm frame G (the palm link frame) in the world."""
        ls = self.client.getLinkState(self.id, self.palm_index, computeForwardKinematics=True)
        return make_pose(quat_to_matrix(np.asarray(ls[5])), np.asarray(ls[4]))

    def contacts_with(self, body: int, gripper_only: bool = False) -> list[tuple[str, float]]:
        """Contacts of this arm with `body`: (link name, normal force [N]) per contact point."""
        names = {v: k for k, v in self.link_index.items()}
        names[-1] = "base"
        out = []
        for cp in self.client.getContactPoints(self.id, body):
            link = cp[3]
            if gripper_only and link not in self.gripper_links:
                continue
            out.append((names.get(link, str(link)), float(cp[9])))
        return out
