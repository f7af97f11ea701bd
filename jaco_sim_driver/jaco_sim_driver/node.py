"""jaco_sim_driver: the JACO + KG-3 arms of the scene simulated in PyBullet, as ROS 2 devices.

One node drives one or both arms of the scene (parameter `arms`), each under its own
sub-namespace <arm>. Names are relative (handoff_ros.graph), shown here as in the default
graph; under a namespace (``--ros-args -r __ns:=/<ns>``) they are /<ns>/<arm>/...:

- subscribes /<arm>/joint_trajectory (trajectory_msgs/JointTrajectory): executed with
  the arm's position motors; refused (nothing executed) with the reason when it names
  unknown joints, its times do not increase, or it leaves the position/speed limits;
- publishes /<arm>/joint_states (sensor_msgs/JointState, arm then finger joints) on a
  timer at `joint_state_rate` Hz;
- serves /<arm>/gripper_command (handoff_msgs/srv/GripperCommand): open, or close until
  the fingers stall;
- publishes /<arm>/execution_result (handoff_msgs/ExecutionResult) when a trajectory or
  gripper command ends or is refused;

and serves /reset_scene (handoff_msgs/srv/ResetScene). The simulation itself is
handoff_core.sim.SimDriver, stepped in real time on its own thread.
"""

from __future__ import annotations

import math

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from handoff_core.errors import HandoffError
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import DriverEvent, SimDriver
from handoff_core.sim.gripper import GripperParams
from handoff_core.sim.world import SimParams
from handoff_msgs.msg import ExecutionResult
from handoff_msgs.srv import GripperCommand, ResetScene
from handoff_ros import conversions, graph
from handoff_ros.parameters import (
    ParameterSpec,
    declare,
    mesh_policy_from,
    mesh_policy_specs,
    values,
)
from handoff_ros.runtime import spin_node

PARAMETERS = [
    ParameterSpec("scene", "scenes/handoff.yaml", "Scene file (relative to the config dir)."),
    ParameterSpec("arms", ["hander", "receiver"], "Scene arms to simulate, one namespace each."),
    ParameterSpec("object", "", "Object at start, resting on the table ('' = the scene's)."),
    ParameterSpec("gui", False, "Open the PyBullet GUI instead of running headless (DIRECT)."),
    ParameterSpec("time_step", 1.0 / 480.0, "Physics step [s] (at most 1/240).", 1e-4, 1.0 / 240.0),
    ParameterSpec("real_time", True, "Pace the physics with the wall clock (false: flat out)."),
    ParameterSpec("joint_state_rate", 100.0, "JointState publishing rate [Hz].", 50.0, 1000.0),
    ParameterSpec("tracking_tolerance", 0.01, "Final tracking error for success [rad].", 1e-5, 1.0),
    ParameterSpec("density", 500.0, "Object density [kg/m^3].", 1.0, 20000.0),
    ParameterSpec("mu_object", 0.0, "Pad-object friction (0: the gripper yaml's).", 0.0, 5.0),
    ParameterSpec("mu_table", 0.5, "Table-object friction coefficient [-].", 0.01, 5.0),
    ParameterSpec(
        "finger_force", 0.0, "Per-finger force limit [N] (0: rated grip force / 3).", 0.0, 200.0
    ),
    ParameterSpec("gripper_timeout", 4.0, "Longest closing before giving up [s].", 0.5, 60.0),
    *mesh_policy_specs(),
]
MAX_EFFORT = 200.0
"""Largest per-finger force limit a gripper command may ask for [N] (as finger_force)."""


class JacoSimDriverNode(Node):
    """ROS 2 shell around handoff_core.sim.driver.SimDriver."""

    def __init__(self) -> None:
        super().__init__("jaco_sim_driver")
        declare(self, PARAMETERS)
        p = values(self, PARAMETERS)
        self._scene = load_scene(p["scene"])
        arms = list(p["arms"])
        for arm in arms:
            self._scene.arm(arm)
        params = SimParams(
            time_step=p["time_step"],
            gui=p["gui"],
            density=p["density"],
            mu_object=p["mu_object"] or None,
            mu_table=p["mu_table"],
            finger_force=p["finger_force"] or None,
            tracking_tolerance=p["tracking_tolerance"],
            gripper=GripperParams(close_timeout=p["gripper_timeout"]),
        )
        self._gripper_wait = p["gripper_timeout"] + 5.0
        obj = load_object(p["object"] or self._scene.object_spec)
        self._results = {
            arm: self.create_publisher(
                ExecutionResult, graph.execution_result(arm), graph.COMMAND_QOS
            )
            for arm in arms
        }
        self._states = {
            arm: self.create_publisher(JointState, graph.joint_states(arm), graph.JOINT_STATE_QOS)
            for arm in arms
        }
        self._driver = SimDriver(
            self._scene, arms, params, obj=obj, real_time=p["real_time"], on_event=self._on_event
        )
        self._driver.start()
        for arm in arms:
            self.create_subscription(
                JointTrajectory,
                graph.joint_trajectory(arm),
                lambda msg, arm=arm: self._on_trajectory(arm, msg),
                graph.COMMAND_QOS,
                callback_group=MutuallyExclusiveCallbackGroup(),
            )
            self.create_service(
                GripperCommand,
                graph.gripper_command(arm),
                lambda req, res, arm=arm: self._on_gripper(arm, req, res),
                callback_group=MutuallyExclusiveCallbackGroup(),
            )
        self.create_service(
            ResetScene,
            graph.RESET_SCENE,
            self._on_reset,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_timer(
            1.0 / p["joint_state_rate"], self._publish_states, MutuallyExclusiveCallbackGroup()
        )
        self.get_logger().info(
            f"simulating {arms} of scene {self._scene.name!r} at {1.0 / params.time_step:.0f} Hz "
            f"({'real time' if p['real_time'] else 'as fast as possible'}, "
            f"{'GUI' if params.gui else 'headless'}), object {obj.name!r}"
        )

    def shutdown(self) -> None:
        """Stop the simulation thread."""
        self._driver.stop()

    def _stamp(self):
        return self.get_clock().now().to_msg()

    def _on_event(self, event: DriverEvent) -> None:
        """Runs on the simulation thread: publish the ExecutionResult."""
        pub = self._results.get(event.arm)
        if pub is not None:
            pub.publish(conversions.execution_result_msg(event, self._stamp()))
        text = f"[{event.arm}] {event.action}: {event.message}"
        if event.success:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _publish_states(self) -> None:
        stamp = self._stamp()
        for arm, pub in self._states.items():
            snapshot = self._driver.joint_states(arm)
            if snapshot is not None:
                pub.publish(conversions.joint_state_msg(snapshot, stamp))

    def _on_trajectory(self, arm: str, msg: JointTrajectory) -> None:
        try:
            trajectory = conversions.trajectory_from_msg(msg)
        except HandoffError as exc:  # malformed message: report it like a refusal
            self._on_event(DriverEvent(arm, "trajectory", False, f"refused: {exc}"))
            return
        try:
            self._driver.submit_trajectory(arm, trajectory)
        except HandoffError:
            pass  # already reported as a failed trajectory event by the driver
        except Exception as exc:
            self._on_event(DriverEvent(arm, "trajectory", False, f"internal error: {exc}"))

    def _on_gripper(
        self, arm: str, request: GripperCommand.Request, response: GripperCommand.Response
    ) -> GripperCommand.Response:
        if request.arm and request.arm != arm:
            response.success = False
            service = self.resolve_service_name(graph.gripper_command(arm))
            response.message = f"request for arm {request.arm!r} sent to {service}"
            return response
        if not (math.isfinite(request.max_effort) and request.max_effort <= MAX_EFFORT):
            response.success = False
            response.message = (
                f"max_effort must be a finite force <= {MAX_EFFORT:g} N "
                f"(<= 0: the rated grip force), got {request.max_effort!r}"
            )
            return response
        if request.command not in (GripperCommand.Request.OPEN, GripperCommand.Request.CLOSE):
            response.success = False
            response.message = f"command {request.command} is neither OPEN (0) nor CLOSE (1)"
            return response
        try:
            close = request.command == GripperCommand.Request.CLOSE
            force = request.max_effort if request.max_effort > 0 else None
            report = self._driver.gripper_command(arm, close, force, timeout=self._gripper_wait)
        except Exception as exc:
            response.success = False
            response.message = f"gripper command failed: {type(exc).__name__}: {exc}"
            return response
        response.success = report.success
        response.message = report.message
        response.joint_names = list(report.joint_names)
        response.joint_positions = [float(v) for v in report.positions]
        response.contact_count = report.contact_count
        return response

    def _on_reset(
        self, request: ResetScene.Request, response: ResetScene.Response
    ) -> ResetScene.Response:
        try:
            policy = mesh_policy_from(values(self, PARAMETERS))
            obj, X_WO = conversions.reset_request(request.object, self._scene, policy=policy)
            response.message = self._driver.reset(obj, X_WO)
            response.success = True
        except HandoffError as exc:
            response.success = False
            response.message = str(exc)
        except Exception as exc:
            response.success = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        if response.success:
            self.get_logger().info(f"reset_scene: {response.message}")
        else:
            self.get_logger().warning(f"reset_scene refused: {response.message}")
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run jaco_sim_driver jaco_sim_driver`."""
    spin_node(JacoSimDriverNode, args, num_threads=4)


if __name__ == "__main__":
    main()
