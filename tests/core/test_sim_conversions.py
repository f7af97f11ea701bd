"""The simulator driver's messages (handoff_ros.sim_conversions), without DDS: outcomes,
world snapshots and phase statistics read back as the core types they came from (NaN and
inf kept), SHAPE / RELEASE targets are validated naming the problem, and the topics'
messages carry the world frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from handoff_core.errors import HandoffError
from handoff_core.execution.monitor import PhaseStats
from handoff_core.sim.driver import ArmState, ContactChange, WorldSnapshot
from handoff_core.sim.tasks import FingerOutcome, MoveOutcome
from handoff_core.transforms import make_pose, rpy_to_matrix
from handoff_msgs.srv import ExecuteTrajectory, GripperCommand, SimMonitor
from handoff_ros import sim_conversions as sc

NAMES = [f"kg3_{f}_{j}_joint" for f in ("thumb", "index", "pinkie") for j in ("proximal", "distal")]
LOWER, UPPER = np.zeros(6), np.full(6, 1.51)


def _snapshot() -> WorldSnapshot:
    X_WO = make_pose(rpy_to_matrix(np.array([0.1, -0.2, 0.3])), [0.5, 0.1, 0.74])
    arms = {
        arm: ArmState(
            np.linspace(0.1, 0.6, 6) + k,
            np.linspace(0.0, 0.5, 6),
            make_pose(rpy_to_matrix(np.array([k, 0.2, -0.1])), [k, 0.2, 1.1]),
            ["kg3_thumb_distal"] if k == 0 else [],
            13.3 + k,
        )
        for k, arm in enumerate(("hander", "receiver"))
    }
    stats = PhaseStats(
        steps=480,
        robot_contact_steps=2,
        robot_contact_points=5,
        robot_contact_links=["hander/kg3_palm vs receiver/kg3_palm"],
        first_robot_contact_time=3.25,
        support_contacts=["table"],
        support_contact_steps=1,
        min_robot_distance=math.inf,
        max_object_displacement=0.004,
        max_object_rotation=0.02,
        holder="hander",
    )
    return WorldSnapshot(12.5, X_WO, False, 0.19, arms, "carry", True, stats)


def test_a_snapshot_reads_back_as_itself():
    snap = _snapshot()
    back = sc.snapshot_from_response(sc.snapshot_to_response(snap, SimMonitor.Response()))
    assert back.sim_time == snap.sim_time and back.phase == "carry" and back.airborne
    assert back.object_mass == snap.object_mass and not back.object_on_table
    np.testing.assert_allclose(back.X_WO, snap.X_WO, atol=1e-12)
    assert list(back.arms) == ["hander", "receiver"]
    for arm, state in snap.arms.items():
        got = back.arms[arm]
        np.testing.assert_array_equal(got.positions, state.positions)
        np.testing.assert_array_equal(got.finger_positions, state.finger_positions)
        np.testing.assert_allclose(got.X_WG, state.X_WG, atol=1e-12)
        assert got.object_contacts == state.object_contacts
        assert got.finger_force == state.finger_force
    assert back.stats == snap.stats  # inf and NaN (first_support_contact_time) survive
    empty = sc.snapshot_from_response(
        sc.snapshot_to_response(
            WorldSnapshot(0.0, None, False, 0.0, {}, "", False, None), SimMonitor.Response()
        )
    )
    assert empty.X_WO is None and empty.stats == PhaseStats()
    assert math.isnan(empty.stats.first_robot_contact_time)


def test_move_and_finger_outcomes_read_back_and_a_cancel_answers_stopped():
    done = MoveOutcome(True, False, False, True, "tracked", 2.5, 1e-5)
    back = sc.move_outcome_from_response(
        sc.move_outcome_to_response(done, ExecuteTrajectory.Response())
    )
    assert back.completed and back.success and not back.stopped and math.isnan(back.stopped_at)
    assert back.duration == 2.5 and back.final_error == 1e-5 and back.message == "tracked"
    guard = MoveOutcome(False, True, False, True, "cancelled", 1.0, 0.02, 7.5)
    response = sc.move_outcome_to_response(guard, ExecuteTrajectory.Response(), "preempted")
    assert response.stopped and not response.success and response.message == "preempted"
    assert response.stopped_at == 7.5
    fingers = FingerOutcome(np.linspace(0, 1, 6), ["kg3_index_distal"], 0.3, True)
    response = sc.finger_outcome_to_response(
        fingers, GripperCommand.Response(), NAMES, False, "timed out"
    )
    assert response.joint_names == NAMES and response.contact_count == 1
    got = sc.finger_outcome_from_response(response)
    np.testing.assert_array_equal(got.positions, fingers.positions)
    assert got.contacts == fingers.contacts and got.opening == 0.3 and got.timed_out


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ([0.1] * 5, "5 values for the 6 finger joints"),
        ([], "0 values"),
        ([0.1] * 5 + [math.nan], "NaN or infinite"),
        ([0.1] * 5 + [math.inf], "NaN or infinite"),
        ([0.1] * 5 + [1.6], "kg3_pinkie_distal_joint = 1.6 not in [0, 1.51]"),
        ([-0.05] + [0.1] * 5, "kg3_thumb_proximal_joint = -0.05"),
    ],
)
def test_bad_finger_targets_are_refused_naming_the_problem(values, reason):
    with pytest.raises(HandoffError) as err:
        sc.finger_targets(values, NAMES, LOWER, UPPER)
    assert reason in str(err.value)


def test_finger_targets_within_the_slack_are_clipped_and_free_time_defaults():
    q = sc.finger_targets([-0.01, 0.5, 1.52, 0.0, 1.51, 0.2], NAMES, LOWER, UPPER)
    np.testing.assert_allclose(q, [0.0, 0.5, 1.51, 0.0, 1.51, 0.2])
    assert sc.free_time(0.0) == sc.DEFAULT_FREE_TIME and sc.free_time(0.2) == 0.2
    for bad in (math.nan, math.inf, 11.0):
        with pytest.raises(HandoffError, match="free_time"):
            sc.free_time(bad)


def test_monitor_requests_and_topic_messages():
    kwargs = sc.monitor_request(SimMonitor.Request(begin_phase="carry", wait=0.5))
    assert kwargs == {
        "begin_phase": "carry",
        "holder": None,
        "set_holder": False,
        "airborne": None,
        "wait": 0.5,
    }
    kwargs = sc.monitor_request(
        SimMonitor.Request(set_holder=True, holder="receiver", set_airborne=True)
    )
    assert kwargs["holder"] == "receiver" and kwargs["set_holder"] and kwargs["airborne"] is False
    pose = sc.object_pose_msg(_snapshot().X_WO, Time(sec=3))
    assert pose.header.frame_id == "world" and pose.header.stamp.sec == 3
    assert pose.pose.position.z == pytest.approx(0.74)
    event = sc.contact_event_msg(
        ContactChange(True, 4.5, "receiver_grasp", ["hander/a vs receiver/b"]), Time()
    )
    assert event.begin and event.sim_time == 4.5 and event.phase == "receiver_grasp"
    assert event.pairs == ["hander/a vs receiver/b"] and event.header.frame_id == "world"


def test_a_serialized_stream_reads_back_as_the_message_of_the_same_values():
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from handoff_core.sim.robot import JointStateSnapshot
    from handoff_ros import conversions

    rng = np.random.default_rng(3)
    for names in (NAMES, NAMES[:4], ["a"]):
        states = conversions.joint_state_stream(names)
        poses = sc.object_pose_stream()
        fresh = deserialize_message(states.fill(0, None), JointState)  # zeros before a fill
        assert list(fresh.name) == names and not any(fresh.position) and not any(fresh.effort)
        for _ in range(5):  # refilled: each fill stands alone
            snap = JointStateSnapshot(names, *rng.normal(size=(3, len(names))))
            stamp_ns = int(rng.integers(0, 2**31 * 10**9))
            stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
            data = states.fill(stamp_ns, (snap.positions, snap.velocities, snap.efforts))
            # the same message (bytes differ only in the serializer's unwritten padding)
            msg = deserialize_message(data, JointState)
            assert msg == conversions.joint_state_msg(snap, stamp)
            assert len(data) == len(serialize_message(msg))
            assert list(msg.name) == names and list(msg.effort) == snap.efforts.tolist()
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (stamp.sec, stamp.nanosec)
            X_WO = make_pose(rpy_to_matrix(rng.uniform(-3, 3, 3)), rng.normal(size=3))
            pose = deserialize_message(poses.fill(stamp_ns, (sc.pose_block(X_WO),)), PoseStamped)
            assert pose == sc.object_pose_msg(X_WO, stamp) and pose.header.frame_id == "world"
            assert [pose.pose.position.x, pose.pose.position.y] == X_WO[:2, 3].tolist()
        # no blocks: the last values, restamped
        msg = deserialize_message(states.fill(7 * 10**9 + 5, None), JointState)
        assert msg == conversions.joint_state_msg(snap, Time(sec=7, nanosec=5))


def test_a_serialized_stream_refuses_what_it_cannot_place():
    from handoff_ros.serialized import SerializedStream

    def ignores_its_block(sec, nanosec, blocks):  # the block is not in the bytes
        return sc._pose_stamped(Time(sec=sec, nanosec=nanosec), np.zeros(7))

    with pytest.raises(ValueError, match="float64 block 0 is not stored once"):
        SerializedStream(ignores_its_block, [7])

    def no_stamp(sec, nanosec, blocks):
        return sc._pose_stamped(Time(), blocks[0])

    with pytest.raises(ValueError, match="the stamp is not stored once"):
        SerializedStream(no_stamp, [7])
    stream = sc.object_pose_stream()
    with pytest.raises(ValueError):  # a block of another length
        stream.fill(0, (np.zeros(6),))
    with pytest.raises(ValueError):  # a block missing
        stream.fill(0, ())
