"""Running a node process: init, spin until SIGINT / SIGTERM or shutdown, clean up."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import rclpy
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    ShutdownException,
)
from rclpy.node import Node
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.signals import SignalHandlerOptions

from handoff_core.errors import HandoffError
from handoff_ros.graph import SERVICE_EVENT_QOS
from handoff_ros.signals import StopSignal

STOP_POLL = 0.5
"""Seconds between the main thread's checks that the executor thread is still spinning
(a stop signal ends its wait at once)."""
JOIN_TIMEOUT = 10.0
"""Longest wait [s] for the executor thread to end after the context was shut down."""


def spin_in_thread(executor: Executor) -> tuple[threading.Thread, list[BaseException]]:
    """Start `executor.spin()` on a daemon thread named "executor"; the thread and the
    list that receives the exception it ended on (a context shut down ends it quietly),
    for the caller's thread to re-raise."""
    failure: list[BaseException] = []

    def spin() -> None:
        try:
            executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass
        except BaseException as exc:
            failure.append(exc)

    thread = threading.Thread(target=spin, name="executor", daemon=True)
    thread.start()
    return thread, failure


def spin_node(
    factory: Callable[[], Node], args: list[str] | None = None, num_threads: int = 4
) -> None:
    """Create the node with `factory` and spin it on a multi-threaded executor.

    The executor has `num_threads` threads, or the node's `executor_threads` attribute
    when it has one (a node with a bounded request queue, `handoff_ros.admission`).

    The executor spins on a thread of its own, waking only for work (an executor polled
    with a timeout rebuilds its wait set in Python at every poll, a share of a core for
    nothing at rest); the main thread waits for SIGINT or SIGTERM
    (:class:`handoff_ros.signals.StopSignal`), which interrupt that wait at once, or for
    the executor to end (an external shutdown; an exception in a callback is re-raised
    here). The context is shut down first, so that long callbacks watching
    ``rclpy.ok()`` give up; then the node's optional `shutdown()` method runs and the
    node is destroyed.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    with StopSignal() as stop:
        try:
            node = factory()
            # A node may need more threads than the default (its `executor_threads`).
            executor = MultiThreadedExecutor(
                num_threads=getattr(node, "executor_threads", num_threads)
            )
            executor.add_node(node)
            spinner, failure = spin_in_thread(executor)
            while spinner.is_alive() and not stop.wait(STOP_POLL):
                pass
            rclpy.try_shutdown()  # wakes the executor: its spin ends
            spinner.join(JOIN_TIMEOUT)
            if failure:
                raise failure[0]
        except ExternalShutdownException:
            pass
        finally:
            rclpy.try_shutdown()
            if node is not None:
                if hasattr(node, "shutdown"):
                    node.shutdown()
                node.destroy_node()


def refuse(response, exc: BaseException, logger, tag: str = "", expected: tuple = ()):
    """Fill `response` with success=false and the reason, log it, and return it.

    HandoffError (bad input, infeasible request) and the `expected` exception types
    are refusals, logged as warnings; anything else is an internal error, logged as
    an error, and the node keeps serving either way.
    """
    prefix = f"[{tag}] " if tag else ""
    response.success = False
    if isinstance(exc, (HandoffError, *expected)):
        response.message = str(exc)
        logger.warning(f"{prefix}refused: {exc}")
    else:
        response.message = f"internal error: {type(exc).__name__}: {exc}"
        logger.error(f"{prefix}failed: {response.message}")
    return response


def introspect(node: Node, service_or_client) -> None:
    """Publish request and response contents on `<service>/_service_event` (for the recorder)."""
    service_or_client.configure_introspection(
        node.get_clock(), SERVICE_EVENT_QOS, ServiceIntrospectionState.CONTENTS
    )


def load_kernels(node: Node) -> float:
    """Load the compiled kernels (numba's cache, filled at build time) before serving.

    A planner's first request would otherwise pay for it (0.5-2 s: the first kernel call
    of a process reads and links the cached machine code). Returns the seconds taken and
    logs them.
    """
    from handoff_core import kernels

    t0 = time.perf_counter()
    kernels.warm()
    seconds = time.perf_counter() - t0
    node.get_logger().info(f"compiled kernels loaded in {seconds:.2f} s")
    return seconds
