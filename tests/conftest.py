"""Shared test fixtures: an isolated ROS domain and node processes started like `ros2 run`;
the executive's grasp checks for an object in the default scene."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def claim_domain_id(first: int = 20, last: int = 99) -> tuple[int, object]:
    """A ROS domain id no other test session on this machine holds, and its lock.

    Each session holds an exclusive lock on a file per id (released when the process
    ends, even by SIGKILL) for as long as it runs, so concurrent sessions (two
    checkouts, a soak beside `make test`) never share a domain; ids are tried from a
    PID-seeded start so sessions rarely contend for the same file.
    """
    import fcntl
    import tempfile

    ids = list(range(first, last + 1))
    start = random.Random(os.getpid()).randrange(len(ids))
    for domain in ids[start:] + ids[:start]:
        path = Path(tempfile.gettempdir()) / f"handoff-tests-ros-domain-{domain}.lock"
        lock = open(path, "w")  # noqa: SIM115 (held open for the whole session)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"every ROS domain id {first}-{last} is held by another test session")


# One ROS domain per test session, localhost only, so parallel runs and other
# sessions on the machine never see each other. Set before rclpy is imported; an id
# given in the environment is used as it is.
if "ROS_DOMAIN_ID" not in os.environ:
    _DOMAIN, _DOMAIN_LOCK = claim_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def executable(package: str, name: str) -> Path:
    """Where `ros2 run package name` finds the executable: <prefix>/lib/<package>/<name>."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "lib" / package / name
        if candidate.is_file():
            return candidate
    pytest.fail(f"{package}/{name} not installed: run `make setup` and source install/setup.bash")


class NodeProcess:
    """A node started as its own process; output goes to a log file kept for failures."""

    def __init__(self, package: str, name: str, args: list[str], log_dir: Path) -> None:
        self.log_path = log_dir / f"{name}.log"
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            [str(executable(package, name)), *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=os.environ.copy(),
            cwd=REPO,
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.alive():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator:
    """`start_node(package, executable, *args)` -> NodeProcess, stopped after the test."""
    started: list[NodeProcess] = []

    def start(package: str, name: str, *args: str) -> NodeProcess:
        node = NodeProcess(package, name, list(args), tmp_path)
        started.append(node)
        return node

    yield start
    for node in started:
        node.stop()


@pytest.fixture(scope="module")
def ros_node():
    """An rclpy node in the test process (module scope)."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(f"test_client_{os.getpid()}")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def wait_until(predicate: Callable[[], bool], timeout: float, interval: float = 0.01) -> bool:
    """Poll `predicate` every `interval` [s] until it holds or `timeout` [s] has passed;
    whether it held (checked once more at the deadline)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


def wait_for_service(node, client, timeout: float, process: NodeProcess | None = None) -> None:
    """Wait until `client`'s service is up; fail with the server's log when it is not."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.2):
            return
        if process is not None and not process.alive():
            pytest.fail(f"server died:\n{process.log()}")
    pytest.fail(
        f"service {client.srv_name} not up after {timeout} s"
        + (f":\n{process.log()}" if process else "")
    )


def call(node, client, request, timeout: float):
    """Call a service and spin until the answer arrives (fails after `timeout` s)."""
    import rclpy

    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        pytest.fail(f"{client.srv_name}: no answer within {timeout} s")
    return future.result()


@pytest.fixture(scope="session")
def scene_checks() -> Callable:
    """A builder of the executive's `GraspChecks` for a named object in the default scene,
    the target its final pose set on the table (`HandoffExecutive` builds them so)."""
    # imported here: the node tests import this module and need none of the core
    from handoff_core.execution import ExecutionParams
    from handoff_core.execution.attached import HandModels
    from handoff_core.execution.choice import GraspChecks
    from handoff_core.execution.final_pose import final_pose_on_table
    from handoff_core.motion import MotionPlanner
    from handoff_core.objects import load_object
    from handoff_core.scene import load_scene

    def build(name: str) -> GraspChecks:
        scene = load_scene()
        obj = load_object(name)
        X_WO_final = final_pose_on_table(scene, scene.X_WO_final, obj.vertices)
        return GraspChecks(
            HandModels(MotionPlanner.from_scene(scene)), obj, ExecutionParams(), X_WO_final
        )

    return build
