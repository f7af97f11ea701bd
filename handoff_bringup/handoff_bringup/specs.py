"""What the bring-up starts: the options, and the command line of every process.

The processes are those of the default graph (:func:`handoff_ros.graph.default_graph`);
each is started the way ``ros2 run`` starts it, ``<prefix>/lib/<package>/<exe>
--ros-args --params-file <config>/<node>.yaml ...`` (the prefix found on
``AMENT_PREFIX_PATH``), with ``-r __ns:=<namespace>`` when the graph (or the node, like
receiver instance i of several) has a namespace, and ``-p NAME:=VALUE`` for the graph's
parameter overrides and the caller's. ROS-free.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

from handoff_bringup.errors import BringupError
from handoff_ros.ament import ament_prefixes
from handoff_ros.graph import GRAPH_NODES, RECORDER, GraphNode, default_graph, join_namespace


@dataclass(frozen=True)
class NodeSpec:
    """One process of the graph, ready to start.

    label: unique name (log file, reports); package/executable: as for ``ros2 run``;
    params_file: ``--params-file`` argument; ros_args: further ``--ros-args`` arguments;
    namespace: the node's absolute namespace ('' for none); services: absolute names
    advertised when the node is ready; topics: absolute names the node publishes
    (recorded); node_name: for nodes without services, seen in the graph when ready.
    """

    label: str
    package: str
    executable: str
    params_file: Path | None = None
    ros_args: tuple[str, ...] = ()
    namespace: str = ""
    services: tuple[str, ...] = ()
    topics: tuple[str, ...] = ()
    node_name: str = ""

    def command(self, executable_path: Path) -> list[str]:
        """The command line: the executable, then ``--ros-args`` and the arguments."""
        args = [str(executable_path)]
        ros = list(self.ros_args)
        if self.params_file is not None:
            ros = ["--params-file", str(self.params_file), *ros]
        if ros:
            args += ["--ros-args", *ros]
        return args


@dataclass(frozen=True)
class GraphOptions:
    """What to start and how.

    nodes: which of GRAPH_NODES to start; receivers: receiver_grasp_planner instances;
    namespace: the graph's namespace ('' for none: the absolute names of the README);
    record: start the recorder; bag_dir / bag_name: where the bag goes (default name
    ``handoff_YYYY_MM_DD-HH_MM_SS``); record_topics: topics to record (empty: all, or
    with a namespace all under it); config_dir: parameter files (default: handoff_core's
    config directory); log_dir: node logs (default ``<bag_dir>/<bag_name>.logs``);
    parameters: extra ``-p NAME:=VALUE`` per node label or package; ready_timeout /
    stop_timeout [s]; respawn: labels or packages of the nodes restarted when they die
    (as launch's ``respawn``), at most `max_respawns` times each; echo: stream to copy node
    output to (prefixed with the node's
    label), None for silence.
    """

    nodes: tuple[str, ...] = GRAPH_NODES
    receivers: int = 1
    namespace: str = ""
    record: bool = True
    bag_dir: Path = Path("bags")
    bag_name: str = ""
    record_topics: tuple[str, ...] = ()
    config_dir: Path | None = None
    log_dir: Path | None = None
    parameters: dict[str, dict[str, str]] = field(default_factory=dict)
    ready_timeout: float = 120.0
    stop_timeout: float = 5.0
    respawn: tuple[str, ...] = ()
    max_respawns: int = 5
    echo: TextIO | None = None


def default_bag_name() -> str:
    """``handoff_YYYY_MM_DD-HH_MM_SS`` (what rosbag2 would call it), now."""
    return datetime.now().strftime("handoff_%Y_%m_%d-%H_%M_%S")


def find_executable(package: str, executable: str, prefixes: Sequence[Path] | None = None) -> Path:
    """``<prefix>/lib/<package>/<executable>`` on ``AMENT_PREFIX_PATH``, as ``ros2 run`` does."""
    for prefix in ament_prefixes() if prefixes is None else prefixes:
        candidate = Path(prefix) / "lib" / package / executable
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise BringupError(
        f"{package}/{executable} is not installed under any AMENT_PREFIX_PATH prefix "
        "(build with `make setup` and source install/setup.bash)"
    )


def parameter_text(value: Any) -> str:
    """`value` as the right-hand side of ``-p NAME:=VALUE`` (YAML: lists, booleans)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(parameter_text(v) for v in value) + "]"
    return str(value)


def _config_dir(options: GraphOptions) -> Path:
    if options.config_dir is not None:
        return Path(options.config_dir)
    from handoff_core.paths import config_dir

    return config_dir()


def _caller_parameters(options: GraphOptions, label: str, package: str) -> list[str]:
    merged = {**options.parameters.get(package, {}), **options.parameters.get(label, {})}
    out: list[str] = []
    for name, value in merged.items():
        out += ["-p", f"{name}:={value}"]
    return out


def _recorder_parameters(options: GraphOptions, bag_path: Path) -> list[str]:
    args = {
        "output_dir": str(bag_path.parent),
        "bag_name": bag_path.name,
        "discovery_period": "0.5",
    }
    if options.record_topics:
        args["topics"] = parameter_text(list(options.record_topics))
    elif options.namespace:
        args["topic_regex"] = f"^{join_namespace(options.namespace)}/"
    return [a for name, value in args.items() for a in ("-p", f"{name}:={value}")]


def node_spec(
    node: GraphNode, options: GraphOptions, config: Path, bag_path: Path | None
) -> NodeSpec:
    """The process of one node of the default graph under `options`."""
    params_file = None
    if node.params_file:
        params_file = config / node.params_file
        if not params_file.is_file():
            raise BringupError(f"parameter file of {node.label} not found: {params_file}")
    namespace = node.full_namespace(options.namespace)
    args = ["-r", f"__ns:={namespace}"] if namespace else []
    for name, value in node.parameters:
        args += ["-p", f"{name}:={parameter_text(value)}"]
    if node.label == RECORDER:
        assert bag_path is not None
        args += _recorder_parameters(options, bag_path)
    args += _caller_parameters(options, node.label, node.package)
    return NodeSpec(
        node.label,
        node.package,
        node.executable,
        params_file,
        tuple(args),
        namespace=namespace,
        services=node.absolute_services(options.namespace),
        topics=node.absolute_topics(options.namespace),
        node_name=node.node_name,
    )


def graph_specs(options: GraphOptions, bag_path: Path | None) -> list[NodeSpec]:
    """The processes to start, in start order (BringupError for an unknown node name)."""
    try:
        nodes = default_graph(options.nodes, options.receivers, options.record)
    except ValueError as exc:
        raise BringupError(str(exc)) from exc
    config = _config_dir(options)
    return [node_spec(node, options, config, bag_path) for node in nodes]
