"""Launch the handoff graph on a machine with ROS 2 Jazzy (launch_ros installed).

    ros2 launch handoff_bringup handoff.launch.py [receivers:=1] [record:=true]
        [bag_dir:=bags] [namespace:=] [config_dir:=<share/handoff_core/config>]

Starts the processes of the default graph (handoff_ros.graph.default_graph, the same
list `bringup` starts): the recorder (record:=true), hander_grasp_planner,
receiver_grasp_planner (receivers:=N instances; with N > 1 in namespaces receiver_i,
and the hander's receiver_services parameter names their services),
arm_motion_planner and jaco_sim_driver, each with its parameter file
config/<node>.yaml, all under `namespace` if one is given. Without launch_ros (the
PyPI wheels), use `ros2 run handoff_bringup bringup`, which does the same.

The launch packages are imported only by `generate_launch_description`, so that
`node_arguments` (what each launch_ros Node gets) can be checked without them.
"""

from __future__ import annotations

import os
from typing import Any

from handoff_ros.graph import RECORDER, default_graph, join_namespace


def node_arguments(
    config_dir: str, receivers: int, record: bool, bag_dir: str, namespace: str = ""
) -> list[dict[str, Any]]:
    """The keyword arguments of one launch_ros ``Node`` per process, in start order."""
    out = []
    for node in default_graph(receivers=receivers, record=record):
        parameters: list[Any] = []
        if node.params_file:
            parameters.append(os.path.join(config_dir, node.params_file))
        overrides = dict(node.parameters)
        if node.label == RECORDER:
            overrides["output_dir"] = bag_dir
            if join_namespace(namespace):
                overrides["topic_regex"] = f"^{join_namespace(namespace)}/"
        if overrides:
            parameters.append(overrides)
        out.append(
            {
                "package": node.package,
                "executable": node.executable,
                "namespace": node.full_namespace(namespace) or None,
                "parameters": parameters,
                "output": "screen",
            }
        )
    return out


def _nodes(context: Any) -> list[Any]:
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def value(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    arguments = node_arguments(
        value("config_dir"),
        int(value("receivers")),
        value("record").lower() in ("true", "1", "yes"),
        value("bag_dir"),
        value("namespace"),
    )
    return [Node(**kwargs) for kwargs in arguments]


def generate_launch_description() -> Any:
    """Arguments receivers, record, bag_dir, namespace, config_dir; the nodes of the graph."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    default_config = os.path.join(get_package_share_directory("handoff_core"), "config")
    return LaunchDescription(
        [
            DeclareLaunchArgument("receivers", default_value="1", description="receiver nodes"),
            DeclareLaunchArgument("record", default_value="true", description="start recorder"),
            DeclareLaunchArgument("bag_dir", default_value="bags", description="bag directory"),
            DeclareLaunchArgument(
                "namespace", default_value="", description="namespace of the whole graph"
            ),
            DeclareLaunchArgument(
                "config_dir", default_value=default_config, description="parameter files"
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
