"""Planning with what the hands hold: an object attached to a hand, moving with it.

`MotionPlanner` models a hand in any finger posture (`WorldState.finger_positions`) and
leaves an object held in the planning arm's hand out of the world, but it does not give
the held object a collision geometry: a carried object could be swung through the table
or the other arm. `HandModels.with_hands` returns a planner over the same scene whose
arms are re-modelled by `HandState`s:

- the fingers locked at the given joint angles q_f (nj,) [rad] (measured in the
  simulator after closing, or an approach pre-shape; `MotionPlanner.geometry`);
- optionally the held object's mesh fixed to the palm frame G at X_GO (the pose of the
  object frame O in G, measured after the grasp). It becomes one more collision geometry
  of the arm (in the "arm" group, named after the object), on the palm's parent joint:
  it is checked against the table, the other arm and the arm's own links up to the
  forearm (links on the wrist's last two joints are adjacent to it and skipped, as for
  the palm), and moves with the hand in every check of a plan (joint planning, straight
  palm moves, the dense check of the timed trajectory). Seen from the other arm it is
  an obstacle at the holder's configuration.

Worlds passed to such a planner leave `finger_positions` empty for the re-modelled arms
(the posture is in the model) and leave the held object out (`object_mesh` None).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
import trimesh

from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.motion.collision import ArmGeometry, mesh_geometry
from handoff_core.motion.pipeline import MotionPlanner
from handoff_core.motion.types import MotionParams


@dataclass(frozen=True)
class HandState:
    """One arm's hand for planning: finger joints q_fingers (nj,) [rad] and a held object.

    held_mesh: the object's mesh in its frame O (None: the hand is empty); X_GO (4, 4):
    the object frame in the palm frame G.
    """

    q_fingers: np.ndarray
    held_mesh: trimesh.Trimesh | None = None
    X_GO: np.ndarray | None = None
    held_name: str = "held_object"


def attach_object(
    geometry: ArmGeometry, mesh: trimesh.Trimesh, X_GO: np.ndarray, name: str
) -> ArmGeometry:
    """A copy of `geometry` with `mesh` fixed at X_GO (4, 4) in its palm frame G.

    The object gets a frame of its own, `name`, on the palm's parent joint, so collision
    reports and the other arm's obstacles name it (e.g. "hander/cube").
    """
    model = pin.Model(geometry.model)
    palm = model.getFrameId(geometry.palm_link)
    joint = model.frames[palm].parentJoint
    X_JO = model.frames[palm].placement.homogeneous @ np.asarray(X_GO, dtype=float)
    placement = pin.SE3(X_JO[:3, :3].copy(), X_JO[:3, 3].copy())
    frame = model.addFrame(pin.Frame(name, joint, palm, placement, pin.FrameType.OP_FRAME))
    gm = pin.GeometryModel()
    for g in geometry.geometry.geometryObjects:
        gm.addGeometryObject(g.copy())
    gm.addGeometryObject(pin.GeometryObject(name, joint, frame, placement, mesh_geometry(mesh)))
    fingers = [
        link
        for link, group in zip(geometry.links, geometry.groups, strict=True)
        if group == "finger"
    ]
    return ArmGeometry(model, gm, geometry.palm_link, fingers, geometry.source)


class HandModels:
    """Arm geometries of a planner's arms in given hand states, and planners using them."""

    def __init__(self, planner: MotionPlanner) -> None:
        self.planner = planner
        self.grippers: dict[str, GripperModel] = {
            name: entry.gripper or load_gripper(planner.scene.arm(name).gripper)
            for name, entry in planner.arms.items()
        }

    def geometry(self, arm: str, hand: HandState) -> ArmGeometry:
        """The arm's collision geometry with its fingers at hand.q_fingers (and the object)."""
        base = self.planner.geometry(arm, hand.q_fingers)
        if hand.held_mesh is None or hand.X_GO is None:
            return base
        return attach_object(base, hand.held_mesh, hand.X_GO, hand.held_name)

    def with_hands(
        self, hands: dict[str, HandState], params: MotionParams | None = None
    ) -> MotionPlanner:
        """A planner of the same scene with the named arms in the given hand states."""
        arms = dict(self.planner.arms)
        for name, hand in hands.items():
            arms[name] = replace(arms[name], geometry=self.geometry(name, hand), gripper=None)
        return MotionPlanner(self.planner.scene, arms, params or self.planner.params)
