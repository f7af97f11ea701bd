"""The re-plan on the held object over real DDS (thesis §6.3): receiver_grasp_planner
honours `warm_start` and `receiver_ik`, and the executive's `RosReceiverPort` gets from it
what `LocalReceivers` computes in process; bad requests are refused with the reason while
the node keeps serving, and an absent service is an empty reply, not a hang."""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from test_hander_grasp_planner import planner_process

from conftest import wait_for_service
from handoff_core.arm import load_arm
from handoff_core.execution.receiver_port import LocalReceivers, ReceiverRequest, warm_seeds
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose, rotvec_to_matrix
from handoff_msgs.msg import ObjectDescription

CUBE_MSG = ObjectDescription(source=ObjectDescription.SOURCE_KNOWN_ID, id="cube")
N = 2500
PARAMS = ReceiverParams(n_iterations=N, k=3, seed=4, target_angle=math.pi)
SLID = make_pose(rotvec_to_matrix([0.0, 0.0, math.radians(12.0)]), [0.008, -0.005, 0.0])


@pytest.fixture(scope="module")
def client_node(ros_node):
    """A node spinning on a MultiThreadedExecutor in its own thread, as the executive's."""
    node = rclpy.create_node(f"receiver_port_test_{id(ros_node)}")
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    yield node
    executor.shutdown()
    spinner.join(timeout=10.0)
    node.destroy_node()


@pytest.fixture(scope="module")
def receiver(tmp_path_factory, client_node):
    process = planner_process("receiver_grasp_planner", tmp_path_factory.mktemp("replan"))
    yield process
    process.stop()


@pytest.fixture(scope="module")
def port(receiver, client_node):
    from handoff_executive.receiver_port import RosReceiverPort

    port = RosReceiverPort(client_node, CUBE_MSG, 120.0)
    wait_for_service(client_node, port.client, 60.0, receiver)
    time.sleep(2.0)  # let discovery settle (README, "Concurrency")
    yield port
    port.close()


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def local(scene):
    gripper = load_gripper(scene.arm("receiver").gripper)
    arm = load_arm(scene.arm("receiver").urdf, tip_frame=gripper.palm_link)
    return LocalReceivers(ReceiverPlanner(gripper), gripper, arm, scene.arm("receiver").X_WB)


@pytest.fixture(scope="module")
def request_(local):
    """A re-plan of the cube slid 9 mm and turned 12 deg in the hander's palm, seeded
    with the receivers planned for the grasp, the receiver's IK at the handoff pose."""
    gripper = local.hander_gripper
    obj = load_object("cube")
    plan = HanderPlanner(gripper, None, None, np.eye(4)).plan(
        obj, np.eye(4), HanderParams(n_iterations=5000, k=1, seed=3)
    )
    grasp = plan.grasps[0].hander
    pairs = local.planner.evaluate(obj, grasp, gripper, PARAMS).pairs
    held = dataclasses.replace(grasp, X_OG=invert_pose(invert_pose(grasp.X_OG) @ SLID))
    seeds = warm_seeds(pairs, grasp.X_OG, held.X_OG)
    return ReceiverRequest(obj, held, PARAMS, seeds, load_scene().X_WO_handoff)


def test_the_node_honours_warm_start_and_receiver_ik(port, local, request_, receiver):
    here = local.evaluate(request_)
    there = port.evaluate(request_)
    assert there.pairs, there.reason + receiver.log()[-2000:]
    assert len(there.pairs) == len(here.pairs)
    for a, b in zip(here.pairs, there.pairs, strict=True):
        np.testing.assert_allclose(b.receiver.X_OG, a.receiver.X_OG, atol=1e-6)
        assert b.receiver.ik_feasible and b.receiver.q_arm is not None
        np.testing.assert_allclose(b.receiver.q_arm, a.receiver.q_arm, atol=1e-6)
        assert b.pair_quality == pytest.approx(a.pair_quality, abs=1e-9)
    # without the two fields the node searches cold, without the arm: other receivers
    cold = port.evaluate(dataclasses.replace(request_, warm_start=(), X_WO=None))
    assert cold.pairs
    assert all(p.receiver.q_arm is None for p in cold.pairs)
    assert not np.allclose(cold.pairs[0].receiver.X_OG, there.pairs[0].receiver.X_OG)


def test_bad_replan_requests_are_refused_and_the_node_keeps_serving(port, request_, receiver):
    seed = request_.warm_start[0]
    bad_seed = dataclasses.replace(seed, amplitudes=np.zeros(5))
    reply = port.evaluate(dataclasses.replace(request_, warm_start=(bad_seed,)))
    assert reply.pairs == [] and "refused" in reply.reason and "amplitudes" in reply.reason
    far = request_.X_WO.copy()
    far[:3, 3] = [-1.5, 0.0, 1.0]  # 2.6 m behind the receiver's base: nothing reachable
    reply = port.evaluate(dataclasses.replace(request_, X_WO=far))
    assert reply.pairs == [] and "reach" in reply.reason
    assert receiver.alive()
    again = port.evaluate(dataclasses.replace(request_, warm_start=(), X_WO=None))
    assert again.pairs


def test_an_absent_receiver_service_is_an_empty_reply(client_node, request_):
    from handoff_executive.receiver_port import RosReceiverPort

    port = RosReceiverPort(client_node, CUBE_MSG, 1.0, service="/no_such_receiver")
    t = time.monotonic()
    reply = port.evaluate(request_)
    assert reply.pairs == [] and "not available" in reply.reason
    assert time.monotonic() - t < 5.0
    port.close()
