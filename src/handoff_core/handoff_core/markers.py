"""Geometry of the plan's visualization markers, without ROS.

A handoff plan is drawn as the object (its mesh triangles) and, for the top ranked
pairs, the hander's and the receiver's grippers at their grasps, each gripper as its
description's primitives (boxes and cylinders of `GripperModel.shapes`) at the closed
finger joints, one colour per role. Everything is expressed in a display frame F
(e.g. the hander arm's base frame B): the object at `X_FO`, a gripper shape S at

    X_FS = X_FO X_OG X_GS(q),

with `X_OG` the grasp pose and `X_GS(q)` the shape pose of `GripperModel.shape_poses`.
Sizes follow the RViz marker conventions: a box's scale is its full side lengths, a
cylinder's scale is (diameter, diameter, length) with its axis along z [m]. The ROS
conversion is `handoff_ros.markers`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from handoff_core.errors import GripperError
from handoff_core.gripper import GripperModel
from handoff_core.objects import GraspObject

if TYPE_CHECKING:
    from handoff_core.execution.placement import Placement

OBJECT_NAMESPACE = "object"
HANDOFF_POSE_NAMESPACE = "handoff_pose"
PLACEMENT_NAMESPACE = "placement_scores"


@dataclass(frozen=True)
class Rgba:
    """A colour: red, green, blue, alpha, each in [0, 1]."""

    r: float
    g: float
    b: float
    a: float = 1.0

    def faded(self, alpha: float) -> Rgba:
        """The same colour with alpha `alpha`."""
        return Rgba(self.r, self.g, self.b, alpha)


ROLE_COLORS: dict[str, Rgba] = {
    "hander": Rgba(0.15, 0.45, 0.90),  # blue
    "receiver": Rgba(0.95, 0.55, 0.10),  # orange
}
"""Default colour of each gripper role."""
OBJECT_COLOR = Rgba(0.6, 0.6, 0.6, 0.9)


@dataclass(frozen=True)
class MeshMarker:
    """A triangle list: `triangles` (T, 3, 3) vertices [m] in the marker frame M at `X_FM`."""

    namespace: str
    marker_id: int
    X_FM: np.ndarray
    triangles: np.ndarray
    color: Rgba


@dataclass(frozen=True)
class ShapeMarker:
    """A box or cylinder at `X_FS`; `scale` (3,) [m] as RViz reads it (see module doc)."""

    namespace: str
    marker_id: int
    kind: str
    X_FS: np.ndarray
    scale: np.ndarray
    color: Rgba


@dataclass(frozen=True)
class PlacedGripper:
    """A gripper at a grasp: `role` ("hander"/"receiver"), the pair's `rank` (1 = best),
    its model, the palm pose `X_OG` (4, 4) and finger joints `q` (nj,) [rad]."""

    role: str
    rank: int
    gripper: GripperModel
    X_OG: np.ndarray
    q: np.ndarray


def object_marker(
    obj: GraspObject, X_FO: np.ndarray, color: Rgba = OBJECT_COLOR, marker_id: int = 0
) -> MeshMarker:
    """The object's mesh triangles (in O) placed at `X_FO`."""
    vertices = np.asarray(obj.mesh.vertices, dtype=float)
    faces = np.asarray(obj.mesh.faces, dtype=np.int64)
    return MeshMarker(
        OBJECT_NAMESPACE, marker_id, np.asarray(X_FO, dtype=float), vertices[faces], color
    )


def finger_joints(
    gripper: GripperModel, names: Sequence[str], positions: Sequence[float]
) -> np.ndarray:
    """Finger joint positions (nj,) in the model's joint order from named values.

    Joints not named keep their open position; unknown names raise GripperError.
    """
    if len(names) != len(positions):
        raise GripperError(f"{len(names)} finger joint names but {len(positions)} positions")
    q = np.array(gripper.q_open, dtype=float)
    for name, value in zip(names, positions, strict=True):
        if name not in gripper.joint_names:
            raise GripperError(
                f"gripper {gripper.name!r} has no joint {name!r}; joints: {gripper.joint_names}"
            )
        q[gripper.joint_names.index(name)] = float(value)
    return np.clip(q, gripper.joint_lower, gripper.joint_upper)


def gripper_markers(
    placed: PlacedGripper, X_FO: np.ndarray, color: Rgba, first_id: int = 0
) -> list[ShapeMarker]:
    """One marker per primitive of the gripper at `X_FO X_OG`, namespace `<role>/rank_<k>`."""
    gripper = placed.gripper
    X_FG = np.asarray(X_FO, dtype=float) @ np.asarray(placed.X_OG, dtype=float)
    X_GS = gripper.shape_poses(np.asarray(placed.q, dtype=float))
    namespace = f"{placed.role}/rank_{placed.rank}"
    out = []
    for i, (shape, X) in enumerate(zip(gripper.shapes, X_GS, strict=True)):
        kind = shape.kind
        if kind in ("box", "mesh"):  # a mesh link as its bounding box (shape_poses: centred)
            kind, scale = "box", np.asarray(shape.size, dtype=float)
        else:
            radius, length = (float(v) for v in shape.size)
            scale = np.array([2.0 * radius, 2.0 * radius, length])
        out.append(ShapeMarker(namespace, first_id + i, kind, X_FG @ X, scale, color))
    return out


def plan_markers(
    obj: GraspObject,
    X_FO: np.ndarray,
    placed: Sequence[PlacedGripper],
    colors: Mapping[str, Rgba] | None = None,
    fade: float = 0.4,
) -> tuple[MeshMarker, list[ShapeMarker]]:
    """The object and every placed gripper; rank 1 opaque, lower ranks with alpha `fade`.

    Returns (object marker, gripper shape markers); ids are unique within a namespace.
    """
    table = dict(ROLE_COLORS if colors is None else colors)
    shapes: list[ShapeMarker] = []
    for p in placed:
        if p.role not in table:
            raise GripperError(f"no colour for gripper role {p.role!r}; roles: {sorted(table)}")
        color = table[p.role] if p.rank <= 1 else table[p.role].faded(fade)
        shapes += gripper_markers(p, X_FO, color)
    return object_marker(obj, X_FO), shapes


PLACEMENT_COLOR = Rgba(0.2, 0.8, 0.3)
"""Colour of the chosen handoff pose and of the candidates' score bars (green)."""
BAR_RADIUS = 0.01
"""Radius [m] of a candidate's score bar."""
BAR_PER_SCORE = 0.1
"""Height [m] of a score bar per unit of placement score."""


def placement_markers(
    obj: GraspObject,
    placement: Placement,
    X_FW: np.ndarray | None = None,
    color: Rgba = PLACEMENT_COLOR,
    fade: float = 0.4,
) -> tuple[MeshMarker, list[ShapeMarker]]:
    """The chosen handoff pose and the scores of the candidates (`execution.placement`).

    The object's mesh at the chosen pose X_FO = X_FW X_WO (namespace "handoff_pose"), and
    per candidate position with a positive score, the best over its wrist rotations, a
    vertical cylinder standing on it `BAR_PER_SCORE` [m] tall per unit of score
    (namespace "placement_scores"; the chosen pose's opaque, the others with alpha
    `fade`). `X_FW` (4, 4): the display frame in W (default: W itself).
    """
    X_FW = np.eye(4) if X_FW is None else np.asarray(X_FW, dtype=float)
    best: dict[bytes, object] = {}
    for c in placement.candidates:
        key = np.round(c.X_WO[:3, 3], 6).tobytes()
        if c.score > 0 and (key not in best or c.score > best[key].score):
            best[key] = c
    chosen = np.round(placement.best.X_WO[:3, 3], 6).tobytes()
    bars = []
    for i, (key, c) in enumerate(best.items()):
        height = BAR_PER_SCORE * c.score
        X_WS = np.eye(4)
        X_WS[:3, 3] = c.X_WO[:3, 3] + [0.0, 0.0, 0.5 * height]
        bars.append(
            ShapeMarker(
                PLACEMENT_NAMESPACE,
                i,
                "cylinder",
                X_FW @ X_WS,
                np.array([2.0 * BAR_RADIUS, 2.0 * BAR_RADIUS, height]),
                color if key == chosen else color.faded(fade),
            )
        )
    mesh = object_marker(obj, X_FW @ placement.best.X_WO, color.faded(0.8))
    mesh = MeshMarker(HANDOFF_POSE_NAMESPACE, 0, mesh.X_FM, mesh.triangles, mesh.color)
    return mesh, bars
