"""A client of the running graph: service calls that notice dead servers, topic capture.

`GraphClient` owns an rclpy node in a context of its own, spun by a background
thread. It keeps every message received on the arm's topics (joint trajectories, joint
states, execution results) with its arrival order, and calls services with a timeout;
while a call is pending it polls the bring-up's supervisor, so a server that dies ends
the call at once with the supervisor's report instead of a silent wait. Its service
clients publish introspection events (``<service>/_service_event``, request and
response contents), which the recorder writes to the bag. The node runs in the graph's
namespace, so the relative names of handoff_ros.graph resolve as the nodes' do.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from handoff_bringup.lifecycle import Graph
from handoff_msgs.msg import ExecutionResult
from handoff_ros import graph as names
from handoff_ros.runtime import introspect


class CallError(RuntimeError):
    """A service call got no answer: the server is absent, died, or was too slow."""


@dataclass(frozen=True)
class Received:
    """A message and its arrival number (order across all captured topics)."""

    seq: int
    stamp: float
    msg: Any


class Inbox:
    """Messages of one topic in arrival order (thread-safe)."""

    def __init__(self, counter: Iterator[int], lock: threading.Lock) -> None:
        self._counter = counter
        self._lock = lock
        self.items: list[Received] = []

    def add(self, msg: Any) -> None:
        with self._lock:
            self.items.append(Received(next(self._counter), time.monotonic(), msg))

    def after(self, seq: int) -> list[Received]:
        """The messages that arrived after arrival number `seq`."""
        with self._lock:
            return [r for r in self.items if r.seq > seq]

    def last(self) -> Received | None:
        with self._lock:
            return self.items[-1] if self.items else None


class GraphClient:
    """Service clients and topic inboxes of one arm, on a node spun in the background.

    `namespace`: the graph's namespace ('' for none); relative service and topic names
    resolve in it.
    """

    def __init__(
        self, arm: str = "hander", name: str = "handoff_demo", namespace: str = ""
    ) -> None:
        self.arm = arm
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(
            name, namespace=names.join_namespace(namespace) or None, context=self.context
        )
        self._lock = threading.Lock()
        self._counter = itertools.count(1)
        command, state = names.COMMAND_QOS, names.JOINT_STATE_SUBSCRIPTION_QOS
        self.trajectories = self._inbox(JointTrajectory, names.joint_trajectory(arm), command)
        self.results = self._inbox(ExecutionResult, names.execution_result(arm), command)
        self.states = self._inbox(JointState, names.joint_states(arm), state, keep=50)
        self.trajectory_publisher = self.node.create_publisher(
            JointTrajectory, names.joint_trajectory(arm), command
        )
        self._clients: dict[str, Any] = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="graph-client", daemon=True)
        self._thread.start()

    def _inbox(self, msg_type: type, topic: str, qos: QoSProfile, keep: int = 0) -> Inbox:
        inbox = Inbox(self._counter, self._lock)

        def on_message(msg: Any) -> None:
            inbox.add(msg)
            if keep:
                with self._lock:
                    del inbox.items[:-keep]

        self.node.create_subscription(msg_type, topic, on_message, qos)
        return inbox

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:
                if not self.context.ok():
                    return
                raise

    def mark(self) -> int:
        """The arrival number of the last message so far (messages after it are new)."""
        with self._lock:
            last = [
                inbox.items[-1].seq
                for inbox in (self.trajectories, self.results, self.states)
                if inbox.items
            ]
        return max(last, default=0)

    def client(self, srv_type: type, name: str) -> Any:
        """A client of service `name` (one per name), with introspection of its contents.

        A relative `name` resolves in the client's namespace.
        """
        if name not in self._clients:
            client = self.node.create_client(srv_type, name)
            introspect(self.node, client)
            self._clients[name] = client
        return self._clients[name]

    def call(
        self,
        srv_type: type,
        name: str,
        request: Any,
        timeout: float,
        graph: Graph | None = None,
        server: str = "",
    ) -> Any:
        """Call a service and wait at most `timeout` s; CallError otherwise.

        With a graph, a pending call fails at once when the node labelled `server` dies;
        other nodes that die meanwhile are reported in the error too.
        """
        client = self.client(srv_type, name)
        name = self.node.resolve_service_name(name)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() >= deadline:
                raise CallError(f"service {name} is not available" + _deaths(graph))
            if graph is not None and any(d.label == server for d in graph.dead()):
                raise CallError(f"service {name} is not available" + _deaths(graph))
            client.wait_for_service(timeout_sec=0.2)
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        while not done.wait(0.2):
            if graph is not None and any(d.label == server for d in graph.dead()):
                client.remove_pending_request(future)
                raise CallError(f"{name}: {server} died during the request" + _deaths(graph))
            if time.monotonic() >= deadline:
                client.remove_pending_request(future)
                raise CallError(f"{name}: no answer within {timeout:.0f} s" + _deaths(graph))
        if future.exception() is not None:
            raise CallError(f"{name} failed: {future.exception()}")
        return future.result()

    def wait_for(
        self,
        find: Callable[[], Any],
        timeout: float,
        what: str,
        graph: Graph | None = None,
        needs: tuple[str, ...] = (),
    ) -> Any:
        """Poll `find()` until it returns something not None; CallError after `timeout` s.

        Fails at once when a node labelled in `needs` dies.
        """
        deadline = time.monotonic() + timeout
        while True:
            found = find()
            if found is not None:
                return found
            if graph is not None and any(d.label in needs for d in graph.dead()):
                raise CallError(f"gave up waiting for {what}" + _deaths(graph))
            if time.monotonic() >= deadline:
                raise CallError(f"no {what} within {timeout:.0f} s" + _deaths(graph))
            time.sleep(0.05)

    def close(self) -> None:
        """Stop spinning and shut the context down."""
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


def _deaths(graph: Graph | None) -> str:
    if graph is None:
        return ""
    dead = graph.dead()
    return "".join(f"\n  {d.describe()}" for d in dead)
