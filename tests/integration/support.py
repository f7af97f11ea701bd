"""Helpers of the bag-recorded integration tests: a running graph, plain message values."""

from __future__ import annotations

import array
import contextlib
import math
from collections.abc import Iterator
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from handoff_bringup.client import GraphClient
from handoff_bringup.lifecycle import Graph
from handoff_bringup.specs import GraphOptions
from handoff_core.arm import ArmModel, load_arm
from handoff_core.gripper import load_gripper
from handoff_core.scene import load_scene

# Small searches keep the suite fast: (n_h, K_h, n_r, K_r, seed) of the test requests.
FAST_PLAN = {"n_hander": 4000, "k_hander": 3, "n_receiver": 3000, "k_receiver": 3, "seed": 2}


@contextlib.contextmanager
def running_graph(options: GraphOptions) -> Iterator[tuple[Graph, GraphClient]]:
    """The graph started and up, with a client; both stopped afterwards.

    On a bring-up failure the error carries the nodes' logs.
    """
    client = GraphClient(name="integration_test_client", namespace=options.namespace)
    graph = Graph(options, node=client.node)
    try:
        graph.start()
        graph.wait_ready()
        yield graph, client
    finally:
        graph.stop()
        client.close()


def node_logs(graph: Graph) -> str:
    """Every node's output, for assertion messages."""
    return "\n".join(f"----- {c.label} -----\n{c.output()}" for c in graph.supervisor.children)


def hander_arm() -> tuple[ArmModel, np.ndarray]:
    """The hander arm's kinematics (palm tip) and its base pose X_WB."""
    placement = load_scene().arm("hander")
    arm = load_arm(placement.urdf, load_gripper(placement.gripper).palm_link)
    return arm, placement.X_WB


def plain(value: Any) -> Any:
    """A message (rclpy or rosbags) as nested dicts, lists and Python numbers.

    Constants (upper-case names) and rosbags' `__msgtype__` are left out.
    """
    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if is_dataclass(value) and not isinstance(value, type):
        names = [f.name for f in fields(value) if f.name[0] != "_" and not f.name.isupper()]
        return {name: plain(getattr(value, name)) for name in names}
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, list | tuple | array.array):
        return [plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def same(a: Any, b: Any, path: str = "") -> list[str]:
    """Paths where two plain values differ (NaN equals NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: fields {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in same(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} != {len(b)} items"]
        return [
            d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in same(x, y, f"{path}[{i}]")
        ]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def joint_vector(names: list[str], positions: Any, order: list[str]) -> np.ndarray:
    """Positions reordered to `order`."""
    index = {n: i for i, n in enumerate(names)}
    return np.array([positions[index[n]] for n in order], dtype=float)


def publish_times(bag: Path) -> dict[tuple[str, int], int]:
    """(topic, log time) -> publish time [ns] of every message of the bag's MCAP files.

    The recorder stores each message's DDS source timestamp as its publish time: the
    sender's clock when it was sent, which orders messages of different processes on one
    machine causally (the log time is the recorder's receive time).
    """
    from mcap.reader import make_reader

    out = {}
    for path in sorted(bag.glob("*.mcap")):
        with path.open("rb") as stream:
            for _schema, channel, message in make_reader(stream).iter_messages():
                out[(channel.topic, message.log_time)] = message.publish_time
    return out


class GoalSender:
    """`handoff_demo.GoalClient` for tests (one action client for every goal, `action`):
    AssertionError, not HandoffError, when the server or an answer does not come."""

    def __init__(self, client: GraphClient) -> None:
        from handoff_bringup.handoff_demo import GoalClient
        from handoff_core.errors import HandoffError

        try:
            self._goals = GoalClient(client)
        except HandoffError as exc:
            raise AssertionError(str(exc)) from exc
        self.action = self._goals.action

    def send(self, goal: Any, timeout: float) -> Any:
        """Send `goal` and wait for its end: a `handoff_demo.Outcome` (not accepted:
        status UNKNOWN, no result)."""
        from handoff_core.errors import HandoffError

        try:
            return self._goals.send(goal, timeout)
        except HandoffError as exc:
            raise AssertionError(str(exc)) from exc


def wait_future(future: Any, timeout: float, what: str) -> Any:
    """The future's result once done; AssertionError after `timeout` [s]."""
    import threading

    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise AssertionError(f"no {what} within {timeout:g} s")
    return future.result()
