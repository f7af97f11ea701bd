"""A recorded plan replayed into the execution half of the graph (issue 4, 5b).

The fixture bag `tests/fixtures/ranked_cube` holds one /handoff/ranked_grasps message of
a real run (see tests/fixtures/README.md). With only arm_motion_planner, jaco_sim_driver
and the recorder running (no grasp planner), the replay tool publishes it; the motion
planner must plan for one of its grasps and the simulated arm must execute that plan.
The new recording holds the replayed message unchanged and what followed it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("handoff_msgs")

from support import hander_arm, joint_vector, node_logs, running_graph

from handoff_bringup.client import Received
from handoff_bringup.demo import object_description, resting_pose
from handoff_bringup.specs import GraphOptions
from handoff_core.bag.reader import decode_bag, read_bag
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose, quat_to_matrix
from handoff_msgs.srv import ResetScene
from handoff_ros.graph import HANDER, MOTION, RECEIVER, RECORDER, SIM

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "ranked_cube"
RANKED = "/handoff/ranked_grasps"
WAIT = 120.0  # s: planning and real-time execution of one trajectory


def pose_of(pose) -> np.ndarray:
    o, p = pose.orientation, pose.position
    return make_pose(quat_to_matrix([o.x, o.y, o.z, o.w]), [p.x, p.y, p.z])


def test_fixture_is_a_small_self_describing_bag():
    (ranked,) = list(decode_bag(FIXTURE))
    assert ranked.topic == RANKED and ranked.message.grasps
    assert sum(f.stat().st_size for f in FIXTURE.iterdir()) < 200_000


def test_replayed_plan_drives_motion_planner_and_simulator(tmp_path: Path, start_node):
    (recorded,) = list(decode_bag(FIXTURE))
    plan = recorded.message
    options = GraphOptions(nodes=(MOTION, SIM), bag_dir=tmp_path, bag_name="replay_drive")
    with running_graph(options) as (graph, client):
        assert graph.supervisor.running() == [RECORDER, MOTION, SIM]
        assert "/plan_handoff" not in graph.probe.services()
        scene = load_scene()
        X_WO = resting_pose(scene, load_object("cube"))  # where the fixture's plan has it
        request = ResetScene.Request(object=object_description("cube", X_WO, "world"))
        reset = client.call(ResetScene, "/reset_scene", request, 60.0, graph, SIM)
        assert reset.success, reset.message
        mark = client.mark()
        replay = start_node(
            "handoff_bringup",
            "replay",
            "--ros-args",
            "-p",
            f"bag:={FIXTURE}",
            "-p",
            f"topics:=[{RANKED}]",
            "-p",
            "wait_for_subscribers:=2",  # arm_motion_planner and the recorder
            "-p",
            "linger:=2.0",
        )

        def first_trajectory() -> Received | None:
            new = client.trajectories.after(mark)
            return new[0] if new else None

        def first_result() -> Received | None:
            new = [r for r in client.results.after(mark) if r.msg.action == "trajectory"]
            return new[0] if new else None

        trajectory = client.wait_for(first_trajectory, WAIT, "trajectory", graph, (MOTION,))
        result = client.wait_for(first_result, WAIT, "execution result", graph, (SIM,))
        start_state = [s for s in client.states.after(0) if s.seq < trajectory.seq]
        logs = node_logs(graph) + "\n----- replay -----\n" + replay.log()
        assert not graph.dead(), logs
    assert HANDER not in options.nodes and RECEIVER not in options.nodes
    assert result.msg.success, f"{result.msg.message}\n{logs}"

    arm, _ = hander_arm()
    traj = trajectory.msg
    q_end = joint_vector(list(traj.joint_names), traj.points[-1].positions, arm.joint_names)
    X_BG = arm.fk(q_end)
    X_BO = pose_of(plan.object.pose.pose)
    np.testing.assert_allclose(X_BO, invert_pose(scene.arm("hander").X_WB) @ X_WO, atol=1e-9)
    errors = [
        np.linalg.norm(X_BO @ pose_of(g.hander.pose) - X_BG)
        for g in plan.grasps  # 4x4 difference: position [m] and rotation entries
    ]
    assert min(errors) < 5e-3, f"the trajectory ends at none of the replayed grasps: {errors}"
    if start_state:
        last = start_state[-1].msg
        q_state = joint_vector(list(last.name), last.position, arm.joint_names)
        q_first = joint_vector(list(traj.joint_names), traj.points[0].positions, arm.joint_names)
        np.testing.assert_allclose(q_first, q_state, atol=2e-3)

    bag = graph.bag_path
    assert bag is not None
    fixture_bytes = [m.data for m in read_bag(FIXTURE)]
    replayed = [m.data for m in read_bag(bag) if m.topic == RANKED]
    assert replayed == fixture_bytes  # recorded again exactly as it was replayed
    topics = {m.topic for m in read_bag(bag)}
    assert {"/hander/joint_trajectory", "/hander/execution_result"} <= topics
