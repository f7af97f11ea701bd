"""A blocking service call for worker threads: bounded in time, abandonable."""

from __future__ import annotations

import threading
import time
from typing import Any

from handoff_core.errors import HandoffError

POLL = 0.05
"""Seconds between looks at the stop event while waiting [s]."""


class CallCancelledError(HandoffError):
    """The wait for an answer was abandoned because `stop` was set."""


def call_service(
    client: Any,
    request: Any,
    timeout: float,
    what: str = "",
    stop: threading.Event | None = None,
) -> Any:
    """Call `client`'s service and wait for the answer at most `timeout` [s].

    Must run outside the thread that spins the client's node (e.g. in an action's execute
    callback on a multi-threaded executor). Raises HandoffError naming the service when
    it is not available or does not answer in time, CallCancelledError (within POLL s)
    when `stop` is set meanwhile; the pending request is then dropped.
    """
    name = what or client.srv_name
    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        if stop is not None and stop.is_set():
            raise CallCancelledError(f"{name}: cancelled")
        if time.monotonic() >= deadline:
            raise HandoffError(f"service {name} is not available")
        client.wait_for_service(timeout_sec=0.1)
    future = client.call_async(request)
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    while not done.wait(POLL):
        if stop is not None and stop.is_set():
            client.remove_pending_request(future)
            raise CallCancelledError(f"{name}: cancelled")
        if time.monotonic() >= deadline:
            client.remove_pending_request(future)
            raise HandoffError(f"{name}: no answer within {timeout:g} s")
    if future.exception() is not None:
        raise HandoffError(f"{name} failed: {future.exception()}")
    return future.result()
