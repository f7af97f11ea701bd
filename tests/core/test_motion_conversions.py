"""The motion port's messages (handoff_ros.motion_conversions), without DDS: a MotionRequest
sent as a PlanArmTrajectory request reads back as the same MotionRequest; hands, world
states and results convert both ways; the old fields keep their meaning when the new ones
are empty; malformed fields are refused naming the field."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from handoff_core.errors import HandoffError
from handoff_core.execution.attached import HandState
from handoff_core.execution.ports import MotionRequest
from handoff_core.motion import MotionPlanner
from handoff_core.motion.trajectory import Trajectory
from handoff_core.motion.types import MotionResult, WorldState
from handoff_core.objects import load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose, rpy_to_matrix
from handoff_msgs.msg import ArmSnapshot, ObjectDescription
from handoff_msgs.msg import HandState as HandStateMsg
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros.conversions import matrix_to_pose, object_from_msg
from handoff_ros.motion_conversions import (
    hand_from_msg,
    hand_to_msg,
    motion_request_from_msg,
    motion_request_to_msg,
    result_from_response,
    result_to_response,
    world_from_msgs,
    world_to_msgs,
)

Request = PlanArmTrajectory.Request
TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # palm 25 mm above
CUBE_MSG = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="cube")


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def planner(scene):
    return MotionPlanner.from_scene(scene)


@pytest.fixture(scope="module")
def cube():
    return load_object("cube")


def measured(planner) -> WorldState:
    """What a node knows before any request: home joints, open fingers, no object."""
    return planner.home_world()


def resolve(msg: ObjectDescription):
    return object_from_msg(msg)


def X_GO_held(scene, cube) -> np.ndarray:
    """The cube held 2 cm off centre, turned 0.3 rad about the palm axis."""
    X = invert_pose(TOP)
    return X @ make_pose(rpy_to_matrix([0.0, 0.0, 0.3]), [0.02, 0.0, 0.0])


def requests(scene, planner, cube) -> dict[str, MotionRequest]:
    """One request of each kind the executive sends."""
    X_WO = scene.object_pose_on_table(cube.vertices)
    home = {n: a.home.copy() for n, a in planner.arms.items()}
    q_fingers = planner.arms["hander"].gripper.q_open + 0.4
    held = HandState(q_fingers, cube.mesh, X_GO_held(scene, cube), cube.name)
    X_BG = invert_pose(scene.arm("hander").X_WB) @ X_WO @ TOP
    pick = WorldState(dict(home), cube.mesh, X_WO, cube.name, {"hander": q_fingers * 0.5})
    return {
        "pick with seeds": MotionRequest(
            "hander",
            "pose",
            X_BG,
            pick,
            approach_distance=0.1,
            seeds=(home["hander"] + 0.1, home["hander"] - 0.2),
        ),
        "carry with the cube attached": MotionRequest(
            "hander",
            "pose",
            X_BG @ make_pose(np.eye(3), [0.0, 0.1, -0.2]),
            WorldState(dict(home)),
            hands={"hander": held},
            velocity_scale=0.5,
            acceleration_scale=0.25,
        ),
        "lift ignoring the table": MotionRequest(
            "hander",
            "cartesian",
            X_BG @ make_pose(np.eye(3), [0.0, 0.0, -0.1]),
            WorldState(dict(home)),
            hands={"hander": held},
            segment="lift",
            ignore=("table",),
        ),
        "receiver approach to the held cube": MotionRequest(
            "receiver",
            "pose",
            invert_pose(scene.arm("receiver").X_WB) @ X_WO @ TOP,
            WorldState(dict(home), cube.mesh, X_WO, cube.name),
            hands={"receiver": HandState(q_fingers * 0.25), "hander": held},
            approach_distance=0.05,
        ),
        "joints blind to the hander": MotionRequest(
            "receiver",
            "joints",
            home["receiver"] + 0.3,
            WorldState(dict(home)),
            blind_to=("hander",),
            joint_step_scale=2.0,
        ),
    }


def assert_same(a: MotionRequest, b: MotionRequest) -> None:
    assert (a.arm, a.goal) == (b.arm, b.goal)
    np.testing.assert_allclose(b.target, a.target, atol=1e-12)
    sa, sb = a.state, b.state
    assert sa.arm_positions.keys() == sb.arm_positions.keys()
    for name, q in sa.arm_positions.items():
        np.testing.assert_array_equal(sb.arm_positions[name], q)
    assert sa.finger_positions.keys() == sb.finger_positions.keys()
    for name, q in sa.finger_positions.items():
        np.testing.assert_array_equal(sb.finger_positions[name], q)
    assert (sa.object_mesh is None) == (sb.object_mesh is None)
    if sa.object_mesh is not None:
        np.testing.assert_array_equal(sb.object_mesh.vertices, sa.object_mesh.vertices)
        np.testing.assert_array_equal(sb.object_mesh.faces, sa.object_mesh.faces)
        np.testing.assert_allclose(sb.X_WO, sa.X_WO, atol=1e-12)
        assert sb.object_name == sa.object_name
    assert a.hands.keys() == b.hands.keys()
    for name, ha in a.hands.items():
        hb = b.hands[name]
        np.testing.assert_array_equal(hb.q_fingers, ha.q_fingers)
        assert (ha.held_mesh is None) == (hb.held_mesh is None)
        if ha.held_mesh is not None:
            np.testing.assert_array_equal(hb.held_mesh.vertices, ha.held_mesh.vertices)
            np.testing.assert_allclose(hb.X_GO, ha.X_GO, atol=1e-12)
            assert hb.held_name == ha.held_name
    assert b.approach_distance == a.approach_distance
    assert len(b.seeds) == len(a.seeds)
    for sa_, sb_ in zip(a.seeds, b.seeds, strict=True):
        np.testing.assert_array_equal(sb_, sa_)
    assert (b.segment, b.ignore, b.blind_to) == (a.segment, a.ignore, a.blind_to)
    assert (b.velocity_scale, b.acceleration_scale, b.joint_step_scale) == (
        a.velocity_scale,
        a.acceleration_scale,
        a.joint_step_scale,
    )


@pytest.mark.parametrize(
    "kind",
    [
        "pick with seeds",
        "carry with the cube attached",
        "lift ignoring the table",
        "receiver approach to the held cube",
        "joints blind to the hander",
    ],
)
def test_motion_request_round_trip(scene, planner, cube, kind):
    request = requests(scene, planner, cube)[kind]
    msg = motion_request_to_msg(request, scene, CUBE_MSG)
    if request.goal != "joints":
        assert msg.palm_pose.header.frame_id == "world"
        X_WG = scene.arm(request.arm).X_WB @ request.target
        p = msg.palm_pose.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], X_WG[:3, 3], atol=1e-12)
    if request.state.object_mesh is not None:
        assert msg.object_mode == Request.OBJECT_GIVEN
        assert msg.object.pose.header.frame_id == "world" and msg.object.id == "cube"
    elif request.hands and any(h.held_mesh is not None for h in request.hands.values()):
        assert msg.object_mode == Request.OBJECT_NONE and msg.object.id == "cube"
    else:
        assert msg.object_mode == Request.OBJECT_NONE and not msg.object.id
    back = motion_request_from_msg(msg, planner, measured(planner), resolve)
    assert_same(request, back)
    # and once more through the message: the same request again
    assert_same(
        request,
        motion_request_from_msg(
            motion_request_to_msg(back, scene, CUBE_MSG), planner, measured(planner), resolve
        ),
    )


def test_hand_and_world_round_trip(scene, planner, cube):
    q = np.array([0.1, 0.2, 0.3])
    X_GO = X_GO_held(scene, cube)
    msg = hand_to_msg("hander", HandState(q, cube.mesh, X_GO, cube.name))
    assert msg.holds_object and msg.arm == "hander"
    back = hand_from_msg(msg, 3, cube)
    np.testing.assert_array_equal(back.q_fingers, q)
    np.testing.assert_allclose(back.X_GO, X_GO, atol=1e-12)
    assert back.held_mesh is cube.mesh and back.held_name == "cube"
    empty = hand_from_msg(hand_to_msg("receiver", HandState(q)), 3, cube)
    assert empty.held_mesh is None and empty.X_GO is None
    with pytest.raises(HandoffError, match="holds_object, but the request gives no object"):
        hand_from_msg(msg, 3, None)
    # the start replaces the measured arms it names, fingers and all; others stay measured
    known = measured(planner)
    known.arm_positions["receiver"] = known.arm_positions["receiver"] + 0.05
    known.finger_positions = {"hander": q, "receiver": q * 2}
    state = WorldState({"hander": known.arm_positions["hander"] - 0.1})
    snapshots = world_to_msgs(state)
    assert [s.arm for s in snapshots] == ["hander"] and not snapshots[0].finger_positions
    world = world_from_msgs(snapshots, planner, known)
    np.testing.assert_array_equal(world.arm_positions["hander"], state.arm_positions["hander"])
    np.testing.assert_array_equal(world.arm_positions["receiver"], known.arm_positions["receiver"])
    assert "hander" not in world.finger_positions  # open, as in the given state
    np.testing.assert_array_equal(world.finger_positions["receiver"], q * 2)


def test_old_fields_keep_their_meaning(scene, planner, cube):
    """No new field set: the node's measured state and object, scales 1, no hands."""
    X_WO = scene.object_pose_on_table(cube.vertices)
    known = WorldState(
        {n: a.home.copy() for n, a in planner.arms.items()}, cube.mesh, X_WO, cube.name
    )
    msg = Request(arm="hander", goal_type=Request.GOAL_JOINTS, approach_distance=0.1)
    msg.joint_positions = [0.6, 3.2, 1.9, 0.3, 2.4, -0.5]
    r = motion_request_from_msg(msg, planner, known, resolve)
    assert r.goal == "joints" and r.approach_distance == 0.0  # joints ignore the approach
    assert r.state.object_mesh is cube.mesh and not r.hands and not r.seeds
    assert (r.velocity_scale, r.acceleration_scale, r.joint_step_scale) == (1.0, 1.0, 1.0)
    assert (r.segment, r.ignore, r.blind_to) == ("cartesian", (), ())
    msg.holding_object = True
    assert motion_request_from_msg(msg, planner, known, resolve).state.object_mesh is None
    msg.holding_object = False
    msg.object_mode = Request.OBJECT_NONE
    assert motion_request_from_msg(msg, planner, known, resolve).state.object_mesh is None
    # a palm pose in the default frame "" is in the arm's base frame
    msg = Request(arm="receiver", goal_type=Request.GOAL_PALM_POSE, approach_distance=0.1)
    msg.palm_pose.pose = matrix_to_pose(TOP)
    r = motion_request_from_msg(msg, planner, known, resolve)
    np.testing.assert_allclose(r.target, TOP, atol=1e-12)
    assert r.approach_distance == 0.1


def test_a_given_object_is_resolved_in_its_frame(scene, planner, cube):
    msg = Request(arm="hander", goal_type=Request.GOAL_JOINTS, object_mode=Request.OBJECT_GIVEN)
    msg.joint_positions = list(planner.arms["hander"].home)
    msg.object = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="small_box")
    X_BO = make_pose(np.eye(3), [0.1, 0.2, 0.3])
    msg.object.pose.pose = matrix_to_pose(X_BO)  # frame "": the hander's base
    asked = []
    r = motion_request_from_msg(
        msg, planner, measured(planner), lambda m: asked.append(m.id) or resolve(m)
    )
    assert asked == ["small_box"] and r.state.object_name == "small_box"
    np.testing.assert_allclose(r.state.X_WO, scene.arm("hander").X_WB @ X_BO, atol=1e-12)
    msg.object_mode = Request.OBJECT_NONE  # no obstacle, and nothing loaded
    r = motion_request_from_msg(msg, planner, measured(planner), lambda m: asked.append(m.id))
    assert r.state.object_mesh is None and asked == ["small_box"]


def test_stale_seeds_are_left_out_and_a_needed_object_must_be_given(scene, planner, cube):
    request = requests(scene, planner, cube)["pick with seeds"]
    stale = MotionRequest(
        request.arm,
        request.goal,
        request.target,
        request.state,
        seeds=(np.zeros(5), request.seeds[0]),
    )
    msg = motion_request_to_msg(stale, scene, CUBE_MSG)
    assert len(msg.seed_positions) == 6
    with pytest.raises(HandoffError, match="no object message"):
        motion_request_to_msg(request, scene, None)
    with pytest.raises(HandoffError, match="motion goal must be one of"):
        motion_request_to_msg(
            MotionRequest("hander", "dance", request.target, request.state), scene, CUBE_MSG
        )


FINGERS = [0.0] * 6  # the KG-3's finger joints


def _mutations():
    def hand(msg, **kw):
        msg.hands = [HandStateMsg(arm=kw.get("arm", "hander"), finger_positions=kw["q"])]
        msg.hands[0].holds_object = kw.get("holds", False)
        msg.hands[0].object_in_palm.orientation.w = 1.0

    return {
        "seeds": (lambda m: setattr(m, "seed_positions", [0.1] * 7), "not a multiple"),
        "hand arm": (lambda m: hand(m, arm="left", q=FINGERS), "hands[0].arm: unknown arm"),
        "hand fingers": (lambda m: hand(m, q=[0.0] * 2), "hands[0].finger_positions has 2"),
        "holds nothing": (
            lambda m: (hand(m, q=FINGERS, holds=True), setattr(m, "object_mode", 1)),
            "gives no object",
        ),
        "start arm": (
            lambda m: setattr(m, "start", [ArmSnapshot(arm="left", positions=[0.0] * 6)]),
            "start[0].arm: unknown arm 'left'",
        ),
        "start size": (
            lambda m: setattr(m, "start", [ArmSnapshot(arm="receiver", positions=[0.0] * 5)]),
            "start[0].positions has 5",
        ),
        "start fingers": (
            lambda m: setattr(
                m,
                "start",
                [ArmSnapshot(arm="receiver", positions=[3.0] * 6, finger_positions=[0.0] * 4)],
            ),
            "start[0].finger_positions has 4",
        ),
        "start twice": (
            lambda m: setattr(
                m,
                "start",
                [ArmSnapshot(arm="receiver", positions=[3.0] * 6)] * 2,
            ),
            "named twice",
        ),
        "blind arm": (lambda m: setattr(m, "blind_to", ["left"]), "blind_to[0]: unknown arm"),
        "blind self": (lambda m: setattr(m, "blind_to", ["hander"]), "names the planning arm"),
        "ignore": (lambda m: setattr(m, "ignore", ["floor"]), "no obstacle kinds"),
        "object mode": (lambda m: setattr(m, "object_mode", 7), "object_mode 7"),
        "given nothing": (lambda m: setattr(m, "object_mode", 2), "object_mode is OBJECT_GIVEN"),
        "palm in palm": (
            lambda m: (
                hand(m, q=FINGERS, holds=True),
                setattr(m.hands[0].object_in_palm.orientation, "w", math.nan),
                setattr(m, "object", CUBE_MSG),
            ),
            "hands[0].object_in_palm",
        ),
    }


@pytest.mark.parametrize("case", list(_mutations()))
def test_malformed_fields_are_refused(scene, planner, cube, case):
    request = requests(scene, planner, cube)["pick with seeds"]
    msg = motion_request_to_msg(request, scene, CUBE_MSG)
    msg.object_mode, msg.object = Request.OBJECT_NONE, ObjectDescription()
    motion_request_from_msg(msg, planner, measured(planner), resolve)  # valid before
    mutate, needle = _mutations()[case]
    mutate(msg)
    with pytest.raises(HandoffError, match=re.escape(needle)):
        motion_request_from_msg(msg, planner, measured(planner), resolve)


def test_results_convert_both_ways(planner):
    names = planner.arms["hander"].joint_names
    q = np.arange(12, dtype=float).reshape(2, 6) / 10
    traj = Trajectory(names, np.array([0.0, 0.5]), q, q * 0, q * 0)
    response = result_to_response(
        MotionResult(True, RejectionCode.NONE, "planned", traj, q[-1]),
        PlanArmTrajectory.Response(),
    )
    back = result_from_response(response)
    assert back.success and back.code is RejectionCode.NONE and back.message == "planned"
    np.testing.assert_array_equal(back.q_goal, q[-1])
    np.testing.assert_array_equal(back.trajectory.positions, q)
    failed = result_to_response(
        MotionResult(False, RejectionCode.GOAL_COLLISION, "goal collides: a/b"),
        PlanArmTrajectory.Response(),
    )
    assert failed.message == "GOAL_COLLISION: goal collides: a/b"
    back = result_from_response(failed)
    assert not back.success and back.code is RejectionCode.GOAL_COLLISION
    assert back.message == "goal collides: a/b" and back.trajectory is None
    odd = PlanArmTrajectory.Response(success=False, rejection_code=200, message="?")
    assert result_from_response(odd).code is RejectionCode.INVALID_GOAL
