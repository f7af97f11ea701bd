"""The handoff graph in one place: every topic and service name, the QoS profiles, the nodes.

Names are relative (no leading ``/``): a node resolves them in its own namespace, so a
node started with ``--ros-args -r __ns:=/lab1`` serves ``/lab1/plan_handoff`` and talks
on ``/lab1/hander/joint_states``. In the default graph (no namespace) every name
resolves to the absolute name of the README, ``/plan_handoff``, ``/handoff/ranked_grasps``,
``/<arm>/joint_trajectory``, ...; :func:`resolve` gives the absolute name of a relative
one in a namespace (what readiness probes and recorders compare).

The default graph (:func:`default_graph`) is the list of processes, in start order,
with their package, executable, parameter file, namespace, parameter overrides, and the
services and topics each offers once it is up. The bring-up (``handoff_bringup``) and the
launch file (``handoff.launch.py``) both build their processes from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# --------------------------------------------------------------------------- services

PLAN_HANDOFF = "plan_handoff"
"""hander_grasp_planner: handoff_msgs/srv/PlanHandoff (Algorithm 1)."""
EVALUATE_RECEIVER_GRASPS = "evaluate_receiver_grasps"
"""receiver_grasp_planner: handoff_msgs/srv/EvaluateReceiverGrasps (Algorithm 1 steps 4-5)."""
PLAN_ARM_TRAJECTORY = "plan_arm_trajectory"
"""arm_motion_planner: handoff_msgs/srv/PlanArmTrajectory."""
RESET_SCENE = "reset_scene"
"""jaco_sim_driver: handoff_msgs/srv/ResetScene."""
SIM_MONITOR = "handoff/sim_monitor"
"""jaco_sim_driver: handoff_msgs/srv/SimMonitor (the world's state, the step monitor)."""
EXECUTE_HANDOFF = "execute_handoff"
"""handoff_executive: handoff_msgs/action/ExecuteHandoff (the whole handoff, executed)."""


def execute_trajectory(arm: str) -> str:
    """jaco_sim_driver: handoff_msgs/srv/ExecuteTrajectory of `arm` (answers when done)."""
    return f"{arm}/execute_trajectory"


def gripper_command(arm: str) -> str:
    """jaco_sim_driver: handoff_msgs/srv/GripperCommand of `arm`."""
    return f"{arm}/gripper_command"


def service_event(service: str) -> str:
    """The introspection topic of `service` (request and response contents)."""
    return f"{service}/_service_event"


# --------------------------------------------------------------------------- topics

RANKED_GRASPS = "handoff/ranked_grasps"
"""hander_grasp_planner -> arm_motion_planner: handoff_msgs/msg/RankedGrasps (RESULT_QOS)."""
MARKERS = "handoff/markers"
"""hander_grasp_planner: visualization_msgs/msg/MarkerArray of the top pairs (RESULT_QOS)."""
OBJECT_POSE = "handoff/object_pose"
"""jaco_sim_driver: geometry_msgs/msg/PoseStamped of the object in the world (SENSOR_QOS)."""
CONTACT_EVENTS = "handoff/contact_events"
"""jaco_sim_driver: handoff_msgs/msg/ContactEvent, robot-robot contacts (COMMAND_QOS)."""


def joint_trajectory(arm: str) -> str:
    """trajectory_msgs/msg/JointTrajectory to execute on `arm` (COMMAND_QOS)."""
    return f"{arm}/joint_trajectory"


def joint_states(arm: str) -> str:
    """sensor_msgs/msg/JointState of `arm`, arm then finger joints (JOINT_STATE_QOS)."""
    return f"{arm}/joint_states"


def execution_result(arm: str) -> str:
    """handoff_msgs/msg/ExecutionResult of `arm`'s trajectories and gripper commands."""
    return f"{arm}/execution_result"


def grasp_attempts(arm: str) -> str:
    """handoff_msgs/msg/GraspAttempts: the ranked grasps arm_motion_planner tried for `arm`."""
    return f"{arm}/grasp_attempts"


def join_namespace(*parts: str) -> str:
    """Namespaces joined into one absolute namespace ('' when every part is empty).

    ``join_namespace("/lab1", "receiver_2") == "/lab1/receiver_2"``.
    """
    names = [segment for part in parts for segment in part.split("/") if segment]
    return "/" + "/".join(names) if names else ""


def resolve(name: str, namespace: str = "") -> str:
    """The absolute name of `name` in `namespace` (absolute names are returned unchanged)."""
    if name.startswith("/"):
        return name
    return f"{join_namespace(namespace)}/{name}"


# --------------------------------------------------------------------------- QoS

RESULT_QOS = QoSProfile(
    depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
"""Results a late subscriber must still get (ranked grasps, markers, grasp attempts)."""
COMMAND_QOS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
"""Joint trajectories and execution results: reliable, volatile."""
JOINT_STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
"""What the driver publishes joint states with (reliable: every subscriber matches)."""
JOINT_STATE_SUBSCRIPTION_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Joint state subscriptions: best effort matches reliable and best-effort publishers."""
SENSOR_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
"""A measured stream recorded in bags (the object's pose): reliable, so a bag has it all."""
SERVICE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""The planners' services and their clients: a request queue deep enough that a burst of
requests (20 clients, or K_h receiver evaluations at once) is never dropped by the
middleware before the node takes it (the rmw default keeps the last 10)."""
SERVICE_EVENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
"""Service introspection events (``<service>/_service_event``), for the recorder."""

# --------------------------------------------------------------------------- the default graph

HANDER = "hander_grasp_planner"
RECEIVER = "receiver_grasp_planner"
MOTION = "arm_motion_planner"
SIM = "jaco_sim_driver"
EXECUTIVE = "handoff_executive"
RECORDER = "recorder"
GRAPH_NODES = (HANDER, RECEIVER, MOTION, SIM)
"""The planning graph (plan, pick and lift: `handoff_bringup.demo`)."""
HANDOFF_NODES = (*GRAPH_NODES, EXECUTIVE)
"""The planning graph and the executive (the whole handoff: `handoff_bringup.handoff_demo`)."""
"""The planning and execution nodes, in start order."""
RECORDER_NODE_NAME = "handoff_recorder"
RECORDER_PACKAGE = "handoff_bringup"
ARMS = ("hander", "receiver")
"""The scene arms the motion planner and the simulator serve."""
HANDER_ARM = "hander"
"""The arm whose gripper command and state show that the simulator is up."""


@dataclass(frozen=True)
class GraphNode:
    """One process of the graph.

    label: unique in the graph (log file, reports); package / executable: as for ``ros2
    run``; params_file: file name in the config directory, '' for none; namespace:
    relative to the graph's namespace ('' for the graph's own); parameters: overrides
    (name, value) on top of the file; services / topics: relative to the node's
    namespace, advertised (services) and published (topics) once it is up; node_name:
    the node's name, for nodes without services (seen in the graph when ready).
    """

    label: str
    package: str
    executable: str
    params_file: str = ""
    namespace: str = ""
    parameters: tuple[tuple[str, Any], ...] = ()
    services: tuple[str, ...] = ()
    topics: tuple[str, ...] = ()
    node_name: str = ""

    def full_namespace(self, graph_namespace: str = "") -> str:
        """The node's absolute namespace in a graph under `graph_namespace`."""
        return join_namespace(graph_namespace, self.namespace)

    def absolute_services(self, graph_namespace: str = "") -> tuple[str, ...]:
        """`services` resolved in the node's namespace."""
        ns = self.full_namespace(graph_namespace)
        return tuple(resolve(s, ns) for s in self.services)

    def absolute_topics(self, graph_namespace: str = "") -> tuple[str, ...]:
        """`topics` resolved in the node's namespace."""
        ns = self.full_namespace(graph_namespace)
        return tuple(resolve(t, ns) for t in self.topics)


def receiver_namespace(index: int, count: int) -> str:
    """Namespace of receiver instance `index` (1-based) of `count`: '' for one, else receiver_i."""
    return "" if count == 1 else f"receiver_{index}"


def receiver_service(index: int, count: int) -> str:
    """The service of receiver instance `index` of `count`, relative to the hander's namespace."""
    ns = receiver_namespace(index, count)
    return f"{ns}/{EVALUATE_RECEIVER_GRASPS}" if ns else EVALUATE_RECEIVER_GRASPS


def default_graph(
    nodes: Sequence[str] = GRAPH_NODES, receivers: int = 1, record: bool = True
) -> list[GraphNode]:
    """The processes of the graph in start order: the recorder (if `record`), then `nodes`.

    With `receivers` > 1, receiver instance i runs in namespace ``receiver_i`` and the
    hander's ``receiver_services`` parameter names their services.

    Raises:
        ValueError: an unknown node name, or receivers < 1.
    """
    unknown = [n for n in nodes if n not in HANDOFF_NODES]
    if unknown:
        raise ValueError(f"unknown nodes {unknown}; the graph's nodes are {list(HANDOFF_NODES)}")
    if receivers < 1:
        raise ValueError(f"receivers must be >= 1, got {receivers}")
    out: list[GraphNode] = []
    if record:
        out.append(GraphNode(RECORDER, RECORDER_PACKAGE, "recorder", node_name=RECORDER_NODE_NAME))
    services = [receiver_service(i, receivers) for i in range(1, receivers + 1)]
    for node in nodes:
        if node == HANDER:
            overrides = (("receiver_services", services),) if receivers > 1 else ()
            out.append(
                GraphNode(
                    HANDER,
                    HANDER,
                    HANDER,
                    f"{HANDER}.yaml",
                    parameters=overrides,
                    services=(PLAN_HANDOFF,),
                    topics=(RANKED_GRASPS,),
                )
            )
        elif node == RECEIVER:
            out += [
                GraphNode(
                    RECEIVER if receivers == 1 else f"{RECEIVER}_{i}",
                    RECEIVER,
                    RECEIVER,
                    f"{RECEIVER}.yaml",
                    namespace=receiver_namespace(i, receivers),
                    services=(EVALUATE_RECEIVER_GRASPS,),
                )
                for i in range(1, receivers + 1)
            ]
        elif node == MOTION:
            # with the executive in the graph, it alone moves the arms
            follow = (("follow_ranked_grasps", False),) if EXECUTIVE in nodes else ()
            out.append(
                GraphNode(
                    MOTION,
                    MOTION,
                    MOTION,
                    f"{MOTION}.yaml",
                    parameters=follow,
                    services=(PLAN_ARM_TRAJECTORY,),
                    topics=tuple(joint_trajectory(arm) for arm in ARMS),
                )
            )
        elif node == EXECUTIVE:
            out.append(
                GraphNode(
                    EXECUTIVE,
                    EXECUTIVE,
                    EXECUTIVE,
                    f"{EXECUTIVE}.yaml",
                    services=(f"{EXECUTE_HANDOFF}/_action/send_goal",),
                )
            )
        else:
            out.append(
                GraphNode(
                    SIM,
                    SIM,
                    SIM,
                    f"{SIM}.yaml",
                    services=(RESET_SCENE, gripper_command(HANDER_ARM), SIM_MONITOR),
                    topics=(joint_states(HANDER_ARM), execution_result(HANDER_ARM)),
                )
            )
    return out
