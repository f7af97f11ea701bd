"""The running graph: start every process, wait until it is up, watch it, stop it in order.

Every process runs under :class:`handoff_bringup.supervisor.Supervisor` (its own session,
output to a log file); readiness is :mod:`handoff_bringup.readiness`. A node that dies
is reported with its exit status and its last output lines; stopping goes in reverse
start order (SIGINT, then SIGTERM, then SIGKILL after ``stop_timeout`` s each), so the
recorder, started first, stops last and closes the bag. A node named in the options'
``respawn`` is started again when it dies (as launch's ``respawn``), at most
``max_respawns`` times.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from handoff_bringup.errors import BringupError
from handoff_bringup.readiness import GraphProbe, missing
from handoff_bringup.specs import GraphOptions, default_bag_name, find_executable, graph_specs
from handoff_bringup.supervisor import ChildExit, Supervisor, SupervisorError, wait_until
from handoff_ros.graph import join_namespace, resolve

if TYPE_CHECKING:
    from rclpy.node import Node


class Graph:
    """The running graph: `start()`, `wait_ready()`, `check()`, `stop()`; a context manager.

    ``with Graph(options) as graph:`` starts every node and waits until it is ready;
    leaving the block stops them all. `bag_path` is the bag being recorded (None with
    record=False); `namespace` the graph's namespace ('' for none).
    """

    def __init__(self, options: GraphOptions, node: Node | None = None) -> None:
        self.options = options
        self.namespace = join_namespace(options.namespace)
        name = options.bag_name or default_bag_name()
        self.bag_path: Path | None = Path(options.bag_dir) / name if options.record else None
        if self.bag_path is not None and self.bag_path.exists():
            raise BringupError(f"bag directory {self.bag_path} already exists")
        self.log_dir = Path(options.log_dir or Path(options.bag_dir) / f"{name}.logs")
        self.specs = graph_specs(options, self.bag_path)
        self.supervisor = Supervisor(
            self.log_dir, echo=options.echo, stop_timeout=options.stop_timeout
        )
        self._node = node
        self.probe: GraphProbe | None = None
        self.exits: list[ChildExit] = []
        self.respawned: list[str] = []

    def name(self, relative: str) -> str:
        """The absolute name of a topic or service of handoff_ros.graph in this graph."""
        return resolve(relative, self.namespace)

    def start(self) -> None:
        """Start every process (BringupError naming one that cannot be started)."""
        paths = [find_executable(s.package, s.executable) for s in self.specs]
        if self.probe is None:
            self.probe = GraphProbe(self._node, recorder_namespace=self.namespace)
        for spec, path in zip(self.specs, paths, strict=True):
            try:
                self.supervisor.start(spec.label, spec.command(path))
            except SupervisorError as exc:
                raise BringupError(str(exc)) from exc

    def _abort_if_dead(self) -> None:
        dead = self.supervisor.dead()
        if dead:
            raise BringupError(
                "the graph did not come up:\n" + "\n".join(d.describe() for d in dead)
            )

    def missing(self) -> list[str]:
        """What the graph still lacks to be ready (services, nodes, recorder subscriptions)."""
        assert self.probe is not None
        check_recorder = self.options.record and not self.options.record_topics
        return missing(self.specs, self.probe, check_recorder)

    def wait_ready(self, timeout: float | None = None) -> None:
        """Wait until nothing is missing; BringupError when a node died or time ran out."""
        timeout = self.options.ready_timeout if timeout is None else timeout
        if not wait_until(lambda: not self.missing(), timeout, abort=self._abort_if_dead):
            raise BringupError(
                f"the graph is not up after {timeout:.0f} s; missing: "
                + ", ".join(self.missing())
                + f" (node logs in {self.log_dir})"
            )

    def wait_recorded(self, topics: Sequence[str], timeout: float = 10.0) -> bool:
        """Wait until the recorder subscribes to `topics` it records (False without recorder).

        Relative names are resolved in the graph's namespace.
        """
        if not self.options.record or self.probe is None:
            return False
        absolute = [self.name(t) for t in topics]
        if self.options.record_topics:
            wanted = {self.name(t) for t in self.options.record_topics}
            absolute = [t for t in absolute if t in wanted]
        probe = self.probe
        return wait_until(
            lambda: all(probe.recorded(t) for t in absolute), timeout, abort=self._abort_if_dead
        )

    def check(self) -> list[ChildExit]:
        """Nodes that died since the last check (each reported once); those to respawn are
        started again (`respawned` lists them, in order)."""
        deaths = self.supervisor.poll()
        for death in deaths:
            if self.respawns(death.label):
                try:
                    self.supervisor.restart(death.label)
                except SupervisorError as exc:
                    raise BringupError(str(exc)) from exc
                self.respawned.append(death.label)
        return deaths

    def respawns(self, label: str) -> bool:
        """The node `label` is to be restarted when it dies (and has restarts left)."""
        spec = next((s for s in self.specs if s.label == label), None)
        if spec is None or not ({label, spec.package} & set(self.options.respawn)):
            return False
        return self.supervisor.restarts.get(label, 0) < self.options.max_respawns

    def dead(self) -> list[ChildExit]:
        """Every node that died so far."""
        return self.supervisor.dead()

    def stop(self) -> list[ChildExit]:
        """Stop every node in reverse start order (the recorder last); exits in start order."""
        self.exits = self.supervisor.stop()
        if self.probe is not None:
            self.probe.close()
            self.probe = None
        return self.exits

    def __enter__(self) -> Graph:
        try:
            self.start()
            self.wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
