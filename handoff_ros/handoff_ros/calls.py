"""A blocking service call for worker threads: bounded in time, abandonable."""

from __future__ import annotations

import threading
import time
from typing import Any

from handoff_core.errors import HandoffError

POLL = 0.05
"""Seconds between looks at the stop event while waiting [s]."""
LOST_AFTER = 1.0
"""Seconds a pending call's service must have had no server on the graph before the call
is given up [s]: its server died or was stopped, and a request sent to it is never
answered (a restarted server does not get it: service requests are volatile)."""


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
    it is not available, its server leaves the graph before answering (for LOST_AFTER s:
    killed, it leaves once DDS notices, at the end of its participant's lease), or it does
    not answer in time, CallCancelledError (within POLL s) when `stop` is set meanwhile;
    the pending request is then dropped.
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
    start = time.monotonic()
    gone_since: float | None = None  # when the service last had no server
    while not done.wait(POLL):
        if stop is not None and stop.is_set():
            client.remove_pending_request(future)
            raise CallCancelledError(f"{name}: cancelled")
        now = time.monotonic()
        if now >= deadline:
            client.remove_pending_request(future)
            raise HandoffError(f"{name}: no answer within {timeout:g} s")
        if client.service_is_ready():
            gone_since = None
        elif gone_since is None:
            gone_since = now
        elif now - gone_since >= LOST_AFTER and not done.is_set():
            client.remove_pending_request(future)
            raise HandoffError(
                f"{name}: its server left the graph {now - start:.1f} s into the call, "
                "without answering (it died or was stopped)"
            )
    if future.exception() is not None:
        raise HandoffError(f"{name} failed: {future.exception()}")
    return future.result()
