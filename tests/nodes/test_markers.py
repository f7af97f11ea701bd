"""/handoff/markers content: the object and, per top pair, both grippers in two colours."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("visualization_msgs")
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from handoff_core.execution.placement import Candidate, Placement
from handoff_core.gripper import load_gripper
from handoff_core.markers import (
    BAR_PER_SCORE,
    HANDOFF_POSE_NAMESPACE,
    PLACEMENT_NAMESPACE,
    ROLE_COLORS,
    finger_joints,
)
from handoff_core.objects import load_object
from handoff_core.paths import config_path
from handoff_core.results import GraspResult
from handoff_core.transforms import make_pose
from handoff_msgs.msg import GraspPair, ObjectDescription, RankedGrasp, RankedGrasps
from handoff_ros import conversions
from handoff_ros.markers import frame_of, placement_markers, plan_markers

HALF = 0.0365  # half side of the Table 5.1 cube [m]
X_OG_TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, HALF + 0.004])  # palm down on top
X_OG_SIDE = make_pose(  # palm facing +x of O, on the -x face
    np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), [-HALF - 0.004, 0.0, 0.0]
)
X_BO = make_pose(np.eye(3), [0.40, 0.05, 0.0365])


@pytest.fixture(scope="module")
def kg3():
    return load_gripper(config_path("grippers/kg3.yaml"))


def candidate(gripper, X_OG: np.ndarray, closing: float):
    q = np.clip(gripper.q_open + closing, gripper.joint_lower, gripper.joint_upper)
    grasp = GraspResult("kg3", X_OG, np.zeros(len(gripper.eigengrasps)), gripper.joint_names, q)
    return conversions.grasp_to_msg(grasp)


def ranked_plan(gripper, n: int = 4) -> RankedGrasps:
    msg = RankedGrasps(hander_arm="hander", pairs_evaluated=True)
    msg.object = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="cube")
    msg.object.pose.pose = conversions.matrix_to_pose(X_BO)
    for k in range(1, n + 1):
        pair = GraspPair(receiver=candidate(gripper, X_OG_SIDE, 0.2 + 0.1 * k), pair_quality=0.5)
        msg.grasps.append(
            RankedGrasp(rank=k, hander=candidate(gripper, X_OG_TOP, 0.1 * k), receivers=[pair])
        )
    return msg


def pose_matrix(marker: Marker) -> np.ndarray:
    return conversions.pose_to_matrix(marker.pose)


def test_object_and_two_grippers_per_top_pair(kg3):
    array = plan_markers(ranked_plan(kg3), top=3)
    assert array.markers[0].action == Marker.DELETEALL
    added = [m for m in array.markers if m.action == Marker.ADD]
    by_ns: dict[str, list[Marker]] = {}
    for m in added:
        by_ns.setdefault(m.ns, []).append(m)
    pairs = {f"{role}/rank_{k}" for role in ("hander", "receiver") for k in (1, 2, 3)}
    expected = {"object"} | pairs
    assert set(by_ns) == expected
    for ns, markers in by_ns.items():
        if ns != "object":
            assert len(markers) == len(kg3.shapes)
            assert len({m.id for m in markers}) == len(markers)
    assert {m.header.frame_id for m in array.markers} == {"hander_base"}

    (mesh,) = by_ns["object"]
    assert mesh.type == Marker.TRIANGLE_LIST
    cube = load_object("cube")
    assert len(mesh.points) == 3 * len(cube.mesh.faces)
    np.testing.assert_allclose(pose_matrix(mesh), X_BO, atol=1e-9)


def test_two_colours_rank_one_opaque(kg3):
    array = plan_markers(ranked_plan(kg3), top=3)
    rgb: dict[str, set[tuple[float, float, float]]] = {}
    for m in array.markers[2:]:
        rgb.setdefault(m.ns.split("/")[0], set()).add((m.color.r, m.color.g, m.color.b))
    assert len(rgb["hander"]) == 1 and len(rgb["receiver"]) == 1
    assert rgb["hander"] != rgb["receiver"]
    h = ROLE_COLORS["hander"]
    assert next(iter(rgb["hander"])) == pytest.approx((h.r, h.g, h.b))
    alphas = {m.ns: m.color.a for m in array.markers[2:]}
    assert alphas["hander/rank_1"] == 1.0 and alphas["receiver/rank_1"] == 1.0
    assert alphas["hander/rank_2"] < 1.0


def test_gripper_primitives_sit_at_the_grasp(kg3):
    plan = ranked_plan(kg3)
    array = plan_markers(plan, top=1)
    hander = [m for m in array.markers if m.ns == "hander/rank_1"]
    g = plan.grasps[0].hander
    q = finger_joints(kg3, g.finger_joint_names, g.finger_joint_positions)
    X_GS = kg3.shape_poses(q)
    for marker, shape, X in zip(hander, kg3.shapes, X_GS, strict=True):
        np.testing.assert_allclose(pose_matrix(marker), X_BO @ X_OG_TOP @ X, atol=1e-9)
        if shape.kind == "box":
            assert marker.type == Marker.CUBE
            np.testing.assert_allclose([marker.scale.x, marker.scale.y, marker.scale.z], shape.size)
        else:
            assert marker.type == Marker.CYLINDER
            radius, length = shape.size
            assert (marker.scale.x, marker.scale.z) == pytest.approx((2 * radius, length))
    # The palm (cylinder) is above the object's top face: the grasp comes from above.
    palm = hander[0]
    assert palm.pose.position.z > X_BO[2, 3] + HALF


def test_frame_follows_the_request_pose():
    plan = RankedGrasps(hander_arm="hander")
    assert frame_of(plan) == "hander_base"
    plan.object.pose.header.frame_id = "world"
    assert frame_of(plan) == "world"


def test_fewer_pairs_than_top_and_missing_receivers(kg3):
    plan = ranked_plan(kg3, n=2)
    plan.grasps[1].receivers = []
    array = plan_markers(plan, top=5)
    namespaces = {m.ns for m in array.markers[1:]}
    assert namespaces == {"object", "hander/rank_1", "receiver/rank_1", "hander/rank_2"}


def placement(scores: list[float], chosen: int) -> Placement:
    """Candidates 10 cm apart along x of W, scored `scores`; the `chosen`-th is best."""
    candidates = [
        Candidate(make_pose(np.eye(3), [0.5 + 0.1 * i, 0.0, 0.3]), 0.0, score)
        for i, score in enumerate(scores)
    ]
    return Placement(candidates[chosen], candidates[0], candidates, 0.1)


def test_placement_markers_draw_the_chosen_pose_and_delete_stale_bars():
    cube = load_object("cube")
    stamp = Time(sec=3)
    first, drawn = placement_markers(cube, placement([0.5, 2.0, 1.0], 1), stamp)
    assert all(m.action == Marker.ADD for m in first.markers)  # never a DELETEALL: the
    assert {m.header.frame_id for m in first.markers} == {"world"}  # plan's markers stay
    (pose,) = [m for m in first.markers if m.ns == HANDOFF_POSE_NAMESPACE]
    assert np.allclose(pose_matrix(pose)[:3, 3], [0.6, 0.0, 0.3])
    bars = [m for m in first.markers if m.ns == PLACEMENT_NAMESPACE]
    assert len(bars) == 3
    tallest = max(bars, key=lambda m: m.scale.z)
    assert np.isclose(tallest.pose.position.x, 0.6) and tallest.color.a == 1.0
    assert sorted(m.scale.z for m in bars) == pytest.approx(
        sorted(BAR_PER_SCORE * s for s in (0.5, 2.0, 1.0))
    )
    second, _ = placement_markers(cube, placement([1.0, 0.0, 0.0], 0), stamp, drawn)
    deleted = {(m.ns, m.id) for m in second.markers if m.action == Marker.DELETE}
    kept = {(m.ns, m.id) for m in second.markers if m.action == Marker.ADD}
    assert deleted == set(drawn) - kept and len(deleted) == 2  # the two zero-score bars
