"""Soak: many successive /plan_handoff requests against one hander node over real DDS.

Mixed objects at a small n, every seventh request bad (unknown id, NaN pose, a mesh path
outside the node's mesh roots, a zero quaternion): zero crashes, every request answered
within its deadline (plus the granularity of one closing stage and the message), every
bad one refused with a reason, and the node's resident memory bounded. HANDOFF_SOAK_REQUESTS
sets the count: 100 in `make test`, 1,000 in `make soak` (then the memory after the last
request must be within 50 MB of that after request 100). Prints requests, failures, p50 /
p99 latency and memory growth.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from nodes.test_hander_grasp_planner import planner_process, scene_request

from conftest import call, wait_for_service
from handoff_msgs.msg import ObjectDescription
from handoff_msgs.srv import PlanHandoff

REQUESTS = int(os.environ.get("HANDOFF_SOAK_REQUESTS", "100"))
OBJECTS = ("cube", "sphere", "small_box", "small_cylinder")
DEADLINE = 20.0
"""Deadline of each request [s]."""
GRACE = 2.0
"""What may follow the deadline [s]: the closing stage in progress and the message."""
MEMORY_BOUND = 50.0
"""Allowed growth of the node's resident memory [MB] between request REFERENCE and the last."""
REFERENCE = 100


def rss_mb(pid: int) -> float:
    """Resident set size of process `pid` [MB] (/proc/<pid>/status VmRSS)."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for {pid}")


def bad_request(i: int) -> PlanHandoff.Request:
    request = scene_request("cube", n=1500, k=1, seed=i)
    kind = (i // 7) % 4
    if kind == 0:
        request.object.id = "teapot"
    elif kind == 1:
        request.object.pose.pose.position.x = math.nan
    elif kind == 2:
        request.object.source = ObjectDescription.SOURCE_MESH_FILE
        request.object.mesh_path = "../../../etc/passwd.stl"
    else:
        o = request.object.pose.pose.orientation
        o.x = o.y = o.z = o.w = 0.0
    return request


@pytest.fixture(scope="module")
def hander(tmp_path_factory, ros_node):
    node = planner_process("hander_grasp_planner", tmp_path_factory.mktemp("soak"))
    client = ros_node.create_client(PlanHandoff, "/plan_handoff")
    wait_for_service(ros_node, client, 60.0, node)
    yield node, client
    node.stop()


def test_successive_requests(hander, ros_node, capsys):
    node, client = hander
    latencies, memory = [], {}
    served = refused = bad_refused = 0
    for i in range(REQUESTS):
        bad = i % 7 == 6
        if bad:
            request = bad_request(i)
        else:
            request = scene_request(OBJECTS[i % len(OBJECTS)], n=1500, k=1, seed=i)
        request.deadline = DEADLINE
        start = time.monotonic()
        response = call(ros_node, client, request, DEADLINE + 30.0)
        latencies.append(time.monotonic() - start)
        assert node.alive(), f"crashed at request {i + 1}:\n{node.log()[-3000:]}"
        assert latencies[-1] <= DEADLINE + GRACE, f"request {i + 1}: {latencies[-1]:.2f} s"
        if response.success:
            served += 1
        else:
            assert response.message.strip()
            refused += 1
        if bad:
            assert not response.success, f"bad request {i + 1} was served"
            bad_refused += 1
        if i + 1 in (min(20, REQUESTS), min(REFERENCE, REQUESTS), REQUESTS):
            memory[i + 1] = rss_mb(node.proc.pid)
    first = min(REFERENCE, REQUESTS) if REQUESTS > REFERENCE else min(20, REQUESTS)
    growth = memory[REQUESTS] - memory[first]
    p50, p99 = np.percentile(latencies, [50, 99])
    with capsys.disabled():
        print(
            f"\nsoak: {REQUESTS} requests, {served} served, {refused} refused with a reason "
            f"({bad_refused} of them bad on purpose), 0 crashes; latency p50 {p50:.2f} s, "
            f"p99 {p99:.2f} s, max {max(latencies):.2f} s (deadline {DEADLINE:g} s); "
            f"RSS {memory[first]:.1f} MB after request {first}, {memory[REQUESTS]:.1f} MB after "
            f"request {REQUESTS}: growth {growth:+.1f} MB"
        )
    assert growth <= MEMORY_BOUND
    assert served >= (REQUESTS - bad_refused) // 2  # small n: most good requests find a grasp
