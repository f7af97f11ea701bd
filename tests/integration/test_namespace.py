"""The bring-up CLI under a namespace: names, recording and the stop signal, end to end.

`bringup --namespace /lab2` starts the recorder and jaco_sim_driver under /lab2; a
client in /lab2 resets the scene through the relative name; SIGTERM stops every process
in order (the same StopSignal in the CLI, the recorder and the node), each with exit
status 0, and the bag holds the graph's topics under /lab2 only.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("handoff_msgs")

from handoff_bringup.client import GraphClient
from handoff_bringup.demo import object_description, resting_pose
from handoff_bringup.readiness import GraphProbe
from handoff_bringup.supervisor import wait_until
from handoff_core.bag.reader import read_bag
from handoff_core.objects import load_object
from handoff_core.scene import WORLD_FRAME, load_scene
from handoff_msgs.srv import ResetScene
from handoff_ros import graph

NAMESPACE = "/lab2"
WAIT = 120.0  # s


def test_bringup_under_a_namespace_and_sigterm(tmp_path: Path):
    command = [
        sys.executable,
        "-m",
        "handoff_bringup.bringup",
        "--namespace",
        NAMESPACE,
        "--nodes",
        graph.SIM,
        "--bag-dir",
        str(tmp_path),
        "--bag-name",
        "lab2",
        "--quiet",
    ]
    proc = subprocess.Popen(
        command, stderr=subprocess.PIPE, text=True, env=os.environ.copy(), cwd=tmp_path
    )
    lines: list[str] = []
    up = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            if "graph is up" in line:
                up.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    client = GraphClient(name="namespace_test_client", namespace=NAMESPACE)
    try:
        assert up.wait(WAIT), "".join(lines)
        client.client(ResetScene, graph.RESET_SCENE)
        probe = GraphProbe(client.node, recorder_namespace=NAMESPACE)
        event_topic = graph.resolve(graph.service_event(graph.RESET_SCENE), NAMESPACE)
        assert wait_until(lambda: probe.recorded(event_topic), 30.0), "".join(lines)
        X_WO = resting_pose(load_scene(), load_object("cube"))
        request = ResetScene.Request(object=object_description("cube", X_WO, WORLD_FRAME))
        response = client.call(ResetScene, graph.RESET_SCENE, request, 60.0)
        assert response.success, response.message
        assert wait_until(lambda: bool(client.states.last()), 30.0)  # /lab2/hander/joint_states
    finally:
        client.close()
        proc.send_signal(signal.SIGTERM)
        returncode = proc.wait(WAIT)
        reader.join(10.0)
    text = "".join(lines)
    assert returncode == 0, text
    assert f"{graph.SIM} stopped (exit status 0)" in text
    assert f"{graph.RECORDER} stopped (exit status 0)" in text
    topics = {m.topic for m in read_bag(tmp_path / "lab2")}
    assert {
        f"{NAMESPACE}/hander/joint_states",
        f"{NAMESPACE}/receiver/joint_states",
        event_topic,
    } <= topics
    assert all(t.startswith(f"{NAMESPACE}/") for t in topics), topics
