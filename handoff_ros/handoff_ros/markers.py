"""visualization_msgs/MarkerArray of a ranked handoff plan, and of the chosen handoff pose,
for /handoff/markers.

The array starts with a DELETEALL marker (so a new plan replaces the old one in RViz
or Foxglove), then the object (namespace "object", a TRIANGLE_LIST of its mesh) and,
for each of the `top` best ranked grasps, the hander's gripper (namespace
"hander/rank_<k>") and the best receiving gripper of that pair ("receiver/rank_<k>"),
one CUBE or CYLINDER per gripper primitive, in two colours (handoff_core.markers).

Frame: the frame of the request's object pose, spelt "world" or "<arm>_base"; an empty
one is the hander arm's base frame "<hander_arm>_base" (e.g. "hander_base"), where the
object sits at X_BO. The grasp poses of RankedGrasps are X_OG (in the object frame O); a marker is
placed at X_FO X_OG X_GS.

The handoff pose chosen by handoff_executive (thesis §6.3, `execution.placement`) is drawn
in "world" in namespaces "handoff_pose" and "placement_scores" (`placement_markers`),
beside the plan's: no DELETEALL, the markers of the previous placement that are not
redrawn are DELETEd by (namespace, id).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from handoff_core.errors import GripperError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.markers import MeshMarker, PlacedGripper, Rgba, ShapeMarker, finger_joints
from handoff_core.markers import placement_markers as core_placement_markers
from handoff_core.markers import plan_markers as core_plan_markers
from handoff_core.objects import GraspObject
from handoff_core.paths import config_path
from handoff_core.scene import canonical_frame
from handoff_msgs.msg import GraspCandidate, RankedGrasps
from handoff_ros.conversions import matrix_to_pose, object_from_msg, pose_to_matrix

if TYPE_CHECKING:
    from handoff_core.execution.placement import Placement

DEFAULT_TOP = 3
"""Ranked pairs drawn by default."""

GripperLoader = Callable[[str], GripperModel]


@lru_cache(maxsize=8)
def gripper_by_name(name: str) -> GripperModel:
    """The gripper description `config/grippers/<name>.yaml` (cached); GripperError if none."""
    if not name:
        raise GripperError("grasp candidate has an empty gripper name")
    path = config_path(Path("grippers") / f"{name}.yaml")
    if not path.is_file():
        raise GripperError(f"unknown gripper {name!r}: no description {path}")
    return load_gripper(path)


def frame_of(result: RankedGrasps) -> str:
    """The markers' frame: the object pose's, spelt 'world' or '<arm>_base' ('' the hander's).

    Frame ids follow handoff_core.scene's convention (canonical_frame).
    """
    default = f"{result.hander_arm or 'hander'}_base"
    return canonical_frame(result.object.pose.header.frame_id, default)


def _color(c: Rgba) -> ColorRGBA:
    return ColorRGBA(r=float(c.r), g=float(c.g), b=float(c.b), a=float(c.a))


def _placed(role: str, rank: int, grasp: GraspCandidate, grippers: GripperLoader) -> PlacedGripper:
    gripper = grippers(grasp.gripper)
    q = finger_joints(gripper, list(grasp.finger_joint_names), list(grasp.finger_joint_positions))
    return PlacedGripper(role, rank, gripper, pose_to_matrix(grasp.pose, f"{role} grasp"), q)


def _base(frame_id: str, stamp: Time, namespace: str, marker_id: int, kind: int) -> Marker:
    marker = Marker(ns=namespace, id=marker_id, type=kind, action=Marker.ADD)
    marker.header.frame_id = frame_id
    marker.header.stamp = stamp
    return marker


def mesh_to_msg(mesh: MeshMarker, frame_id: str, stamp: Time) -> Marker:
    """TRIANGLE_LIST marker of a mesh marker (scale 1: the points are in metres)."""
    marker = _base(frame_id, stamp, mesh.namespace, mesh.marker_id, Marker.TRIANGLE_LIST)
    marker.pose = matrix_to_pose(mesh.X_FM)
    marker.scale.x = marker.scale.y = marker.scale.z = 1.0
    marker.color = _color(mesh.color)
    marker.points = [
        Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in mesh.triangles.reshape(-1, 3)
    ]
    return marker


def shape_to_msg(shape: ShapeMarker, frame_id: str, stamp: Time) -> Marker:
    """CUBE or CYLINDER marker of a gripper primitive."""
    kind = Marker.CUBE if shape.kind == "box" else Marker.CYLINDER
    marker = _base(frame_id, stamp, shape.namespace, shape.marker_id, kind)
    marker.pose = matrix_to_pose(shape.X_FS)
    marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in shape.scale)
    marker.color = _color(shape.color)
    return marker


def plan_markers(
    result: RankedGrasps,
    *,
    top: int = DEFAULT_TOP,
    obj: GraspObject | None = None,
    grippers: GripperLoader = gripper_by_name,
    stamp: Time | None = None,
) -> MarkerArray:
    """The MarkerArray of a plan: DELETEALL, the object, both grippers of the `top` pairs.

    `obj` saves reloading the object of `result.object`; `grippers` maps a gripper
    name to its model. Raises HandoffError (ObjectError, GripperError) for a plan that
    cannot be drawn (unknown object or gripper, invalid pose).
    """
    stamp = stamp if stamp is not None else result.header.stamp
    frame_id = frame_of(result)
    obj = obj if obj is not None else object_from_msg(result.object)
    X_FO = pose_to_matrix(result.object.pose.pose, "object.pose")
    placed: list[PlacedGripper] = []
    for ranked in list(result.grasps)[: max(0, top)]:
        placed.append(_placed("hander", ranked.rank, ranked.hander, grippers))
        if ranked.receivers:
            placed.append(_placed("receiver", ranked.rank, ranked.receivers[0].receiver, grippers))
    mesh, shapes = core_plan_markers(obj, X_FO, placed)
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    markers = [clear, mesh_to_msg(mesh, frame_id, stamp)]
    markers += [shape_to_msg(s, frame_id, stamp) for s in shapes]
    return MarkerArray(markers=markers)


MarkerKey = tuple[str, int]
"""(namespace, id) of a marker."""


def placement_markers(
    obj: GraspObject,
    placement: Placement,
    stamp: Time,
    previous: Sequence[MarkerKey] = (),
    frame_id: str = "world",
) -> tuple[MarkerArray, list[MarkerKey]]:
    """The chosen handoff pose and the candidates' score bars (handoff_core.markers), in
    `frame_id` (the world frame W of the placement's poses), and the keys it drew.

    `previous`: the keys of the last placement drawn; those not drawn again are deleted.
    """
    mesh, bars = core_placement_markers(obj, placement)
    markers = [mesh_to_msg(mesh, frame_id, stamp)]
    markers += [shape_to_msg(bar, frame_id, stamp) for bar in bars]
    drawn = [(m.ns, m.id) for m in markers]
    for ns, marker_id in previous:
        if (ns, marker_id) not in drawn:
            gone = _base(frame_id, stamp, ns, marker_id, Marker.CUBE)
            gone.action = Marker.DELETE
            markers.append(gone)
    return MarkerArray(markers=markers), drawn
