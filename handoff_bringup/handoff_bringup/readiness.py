"""Is the graph up? Graph queries through an rclpy node, and what the specs still lack.

A node is ready when its services are advertised (or, for a node without services, its
name is seen in its namespace); when recording everything, the graph is up once the
recorder has also subscribed to every topic the nodes publish, so no early message is
lost.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

from handoff_bringup.specs import NodeSpec
from handoff_ros.graph import RECORDER_NODE_NAME

if TYPE_CHECKING:
    from rclpy.node import Node


class GraphProbe:
    """Graph queries through an rclpy node (its own context unless one is given).

    `recorder_namespace`: where the recorder whose subscriptions count runs.
    """

    def __init__(self, node: Node | None = None, recorder_namespace: str = "") -> None:
        self._own = node is None
        self.recorder_namespace = recorder_namespace or "/"
        if node is None:
            import rclpy
            from rclpy.context import Context

            self._context = Context()
            rclpy.init(context=self._context)
            node = rclpy.create_node(f"bringup_probe_{os.getpid()}", context=self._context)
        self.node = node

    def services(self) -> set[str]:
        """Absolute names of the services advertised in the graph."""
        return {name for name, _ in self.node.get_service_names_and_types()}

    def nodes(self) -> set[tuple[str, str]]:
        """(name, namespace) of the nodes in the graph; the root namespace is '/'."""
        return set(self.node.get_node_names_and_namespaces())

    def has_publisher(self, topic: str) -> bool:
        return bool(self.node.get_publishers_info_by_topic(topic))

    def recorded(self, topic: str) -> bool:
        """The recorder has subscribed to `topic`."""
        return any(
            info.node_name == RECORDER_NODE_NAME and info.node_namespace == self.recorder_namespace
            for info in self.node.get_subscriptions_info_by_topic(topic)
        )

    def close(self) -> None:
        if self._own:
            import rclpy

            self.node.destroy_node()
            rclpy.try_shutdown(context=self._context)


def missing(specs: Sequence[NodeSpec], probe: GraphProbe, check_recorder: bool) -> list[str]:
    """What the graph still lacks to be ready (services, nodes, recorder subscriptions)."""
    services = probe.services()
    nodes = probe.nodes()
    out = []
    for spec in specs:
        out += [f"service {s} ({spec.label})" for s in spec.services if s not in services]
        if spec.node_name and (spec.node_name, spec.namespace or "/") not in nodes:
            out.append(f"node {spec.node_name} ({spec.label})")
    if check_recorder:
        for spec in specs:
            for topic in spec.topics:
                if not probe.recorded(topic):
                    out.append(f"recorder subscription to {topic} ({spec.label})")
    return out
