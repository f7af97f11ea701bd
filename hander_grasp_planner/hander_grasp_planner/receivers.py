"""Clients of one or more /evaluate_receiver_grasps services, several requests in flight.

Requests are spread round-robin over the configured services, so several
receiver_grasp_planner processes (or machines) share the K_h evaluations of one
plan. Waiting never exceeds the timeout: an absent or slow service is reported.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from handoff_msgs.srv import EvaluateReceiverGrasps
from handoff_ros.graph import SERVICE_QOS


class ReceiverUnavailableError(RuntimeError):
    """A receiver service is absent or did not answer in time.

    `timed_out`: some requests got no answer within the timeout; `answers`: the
    answers that did arrive (`ReceiverAnswer`), in request order.
    """

    def __init__(self, message: str, timed_out: bool = False, answers: list | None = None) -> None:
        super().__init__(message)
        self.timed_out = timed_out
        self.answers = answers or []


@dataclass
class ReceiverAnswer:
    """The answer to request `index` and the service that gave it."""

    index: int
    service: str
    response: EvaluateReceiverGrasps.Response


class ReceiverClients:
    """Round-robin clients of the receiver services named in `services`."""

    def __init__(self, node: Node, services: list[str]) -> None:
        if not services:
            raise ValueError("at least one receiver service is needed")
        group = ReentrantCallbackGroup()
        self._clients = [
            node.create_client(
                EvaluateReceiverGrasps, name, qos_profile=SERVICE_QOS, callback_group=group
            )
            for name in services
        ]
        # Absolute names for messages (a client's srv_name is the name as given, maybe relative).
        self._names = {
            client: node.resolve_service_name(name)
            for client, name in zip(self._clients, services, strict=True)
        }

    @property
    def services(self) -> list[str]:
        return [self._names[c] for c in self._clients]

    def evaluate_all(
        self, requests: list[EvaluateReceiverGrasps.Request], timeout: float
    ) -> list[ReceiverAnswer]:
        """Send every request at once and wait for all answers, at most `timeout` s in all.

        Raises ReceiverUnavailableError naming the services that are absent or too slow.
        """
        deadline = time.monotonic() + timeout
        ready = [c for c in self._clients if c.service_is_ready()]
        if not ready:
            wait = min(2.0, timeout)
            ready = [c for c in self._clients if c.wait_for_service(timeout_sec=wait)]
        if not ready:
            raise ReceiverUnavailableError(
                f"no receiver service available ({', '.join(self.services)}): "
                "is receiver_grasp_planner running?"
            )
        done = threading.Event()
        lock = threading.Lock()
        remaining = [len(requests)]

        def finished(_future) -> None:
            with lock:
                remaining[0] -= 1
                if remaining[0] == 0:
                    done.set()

        pending = []
        for i, request in enumerate(requests):
            client = ready[i % len(ready)]
            future = client.call_async(request)
            future.add_done_callback(finished)
            pending.append((i, client, future))
        if not requests:
            done.set()
        done.wait(max(0.0, deadline - time.monotonic()))
        late = [(i, c) for i, c, f in pending if not f.done()]
        if late:
            answered = [
                ReceiverAnswer(i, self._names[c], f.result())
                for i, c, f in pending
                if f.done() and f.exception() is None
            ]
            for _, client, future in pending:
                if not future.done():
                    client.remove_pending_request(future)
                    future.cancel()
            names = sorted({self._names[c] for _, c in late})
            raise ReceiverUnavailableError(
                f"{len(late)} of {len(requests)} receiver evaluations got no answer within "
                f"{timeout:.1f} s from {', '.join(names)} (service stopped or too slow)",
                timed_out=True,
                answers=answered,
            )
        answers = []
        for i, client, future in pending:
            if future.exception() is not None:
                raise ReceiverUnavailableError(
                    f"{self._names[client]} failed: {future.exception()}"
                )
            answers.append(ReceiverAnswer(i, self._names[client], future.result()))
        return answers
