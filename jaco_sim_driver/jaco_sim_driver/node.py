"""jaco_sim_driver: the JACO + KG-3 arms of the scene simulated in PyBullet, as ROS 2 devices.

One node drives one or both arms of the scene (parameter `arms`), each under its own
sub-namespace <arm>. Names are relative (handoff_ros.graph), shown here as in the default
graph; under a namespace (``--ros-args -r __ns:=/<ns>``) they are /<ns>/<arm>/...:

- subscribes /<arm>/joint_trajectory (trajectory_msgs/JointTrajectory): executed with
  the arm's position motors, replacing the arm's running trajectory; refused (nothing
  executed) with the reason when it names unknown joints, its times do not increase, it
  leaves the position/speed limits, or it lasts more than 600 s
  (`sim_conversions.MAX_TRAJECTORY_DURATION`). An EMPTY trajectory (no points) cancels
  the arm's running trajectory and finger command, which stop where they are (the ROS
  convention);
- serves /<arm>/execute_trajectory (handoff_msgs/srv/ExecuteTrajectory): runs a
  trajectory and answers when it is over: completed, stopped (by its guard: with
  guard_support the arm stops as soon as the object touches the table or the floor; or
  by a cancel, a newer trajectory or a reset: success false), or refused (nothing moved);
- publishes /<arm>/joint_states (sensor_msgs/JointState, arm then finger joints) at
  `joint_state_rate` Hz (from a thread of its own, not an executor timer);
- serves /<arm>/gripper_command (handoff_msgs/srv/GripperCommand): OPEN, CLOSE until the
  fingers stall, SHAPE to joint_positions, RELEASE towards joint_positions until no
  gripper link has touched the object for free_time (targets checked: one finite value
  per finger joint, within the finger limits); answers when done, with the contacts;
- publishes /<arm>/execution_result (handoff_msgs/ExecutionResult) when a trajectory or
  gripper command ends or is refused;

and serves /reset_scene (handoff_msgs/srv/ResetScene) and, with two arms,
/handoff/sim_monitor (handoff_msgs/srv/SimMonitor: begin a phase of the step monitor,
set the holding arm and whether the object is airborne, wait some simulated time, and
answer the world's state: sim time, object pose, each arm's joints, fingers, palm pose,
object contacts and finger force, and the phase's statistics, with the process'
PyBullet bodies and constraints, Python threads and resident memory: leak checks); publishes
/handoff/object_pose (geometry_msgs/PoseStamped of the object in the world frame, at
`object_pose_rate` Hz) and /handoff/contact_events (handoff_msgs/ContactEvent) when a
contact between the two robots begins or ends. Every bad request is answered with
success=false and the reason, and the node keeps serving. The simulation itself is
handoff_core.sim.SimDriver, stepped in real time on its own thread (`real_time` false:
as fast as it goes; `lockstep`: only while a command runs, the world standing still in
between as in `handoff execute`); the message conversions are handoff_ros.sim_conversions.
"""

from __future__ import annotations

import math
import threading
import time

from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from handoff_core.errors import HandoffError
from handoff_core.objects import load_object
from handoff_core.scene import load_scene
from handoff_core.sim.driver import (
    ContactChange,
    DriverEvent,
    SimDriver,
    TaskCancelledError,
    finger_message,
)
from handoff_core.sim.gripper import GripperParams
from handoff_core.sim.robot import JointStateSnapshot
from handoff_core.sim.tasks import FingerTask, ReleaseTask, SimTask
from handoff_core.sim.world import SimParams, SimWorld
from handoff_msgs.msg import ContactEvent, ExecutionResult
from handoff_msgs.srv import ExecuteTrajectory, GripperCommand, ResetScene, SimMonitor
from handoff_ros import conversions, graph, sim_conversions
from handoff_ros.parameters import (
    ParameterSpec,
    declare,
    mesh_policy_from,
    mesh_policy_specs,
    start_only,
    values,
)
from handoff_ros.periodic import PeriodicThread
from handoff_ros.runtime import introspect, refuse, spin_node
from handoff_ros.serialized import SerializedStream

PARAMETERS = [
    ParameterSpec("scene", "scenes/handoff.yaml", "Scene file (relative to the config dir)."),
    ParameterSpec("arms", ["hander", "receiver"], "Scene arms to simulate, one namespace each."),
    ParameterSpec("object", "", "Object at start, resting on the table ('' = the scene's)."),
    ParameterSpec("gui", False, "Open the PyBullet GUI instead of running headless (DIRECT)."),
    ParameterSpec("time_step", 1.0 / 480.0, "Physics step [s] (at most 1/240).", 1e-4, 1.0 / 240.0),
    ParameterSpec("real_time", True, "Pace the physics with the wall clock (false: flat out)."),
    ParameterSpec(
        "lockstep",
        False,
        "Step physics only while a command runs (the world stands still in between, as in "
        "`handoff execute`).",
    ),
    ParameterSpec("joint_state_rate", 100.0, "JointState publishing rate [Hz].", 50.0, 1000.0),
    ParameterSpec("tracking_tolerance", 0.01, "Final tracking error for success [rad].", 1e-5, 1.0),
    ParameterSpec("density", 500.0, "Object density [kg/m^3].", 1.0, 20000.0),
    ParameterSpec("mu_object", 0.0, "Pad-object friction (0: the gripper yaml's).", 0.0, 5.0),
    ParameterSpec("mu_table", 0.5, "Table-object friction coefficient [-].", 0.01, 5.0),
    ParameterSpec(
        "finger_force", 0.0, "Per-finger force limit [N] (0: rated grip force / 3).", 0.0, 200.0
    ),
    ParameterSpec("gripper_timeout", 4.0, "Longest closing before giving up [s].", 0.5, 60.0),
    ParameterSpec(
        "object_pose_rate", 50.0, "Object PoseStamped publishing rate [Hz].", 30.0, 1000.0
    ),
    ParameterSpec(
        "task_timeout",
        60.0,
        "Longest wall-clock wait [s] for a service beyond 3x its simulated duration.",
        1.0,
        3600.0,
    ),
    *mesh_policy_specs(),
]
PARAMETERS = start_only(PARAMETERS, live=[spec.name for spec in mesh_policy_specs()])
"""Read at start, except the mesh policy (read at every reset)."""
MAX_EFFORT = 200.0
"""Largest per-finger force limit a gripper command may ask for [N] (as finger_force)."""
SLOWDOWN = 3.0
"""Wall time per simulated second a service waits for (a loaded machine runs slower than
real time), on top of `task_timeout`."""
EXECUTOR_THREADS = 10
"""Two blocking services per arm, the monitor, the reset, subscriptions and timers."""
POOL_THREAD_PREFIX = "ThreadPoolExecutor-"
"""Name prefix of the executor's worker threads (rclpy's MultiThreadedExecutor runs
callbacks on a concurrent.futures.ThreadPoolExecutor, which starts them on demand up to
EXECUTOR_THREADS)."""
GRIPPER_COMMANDS = {
    GripperCommand.Request.OPEN: "gripper_open",
    GripperCommand.Request.CLOSE: "gripper_close",
    GripperCommand.Request.SHAPE: "gripper_shape",
    GripperCommand.Request.RELEASE: "gripper_release",
}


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
        self._task_timeout = p["task_timeout"]
        self._gripper_wait = self._task_timeout + SLOWDOWN * p["gripper_timeout"]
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
        self._object_pose = self.create_publisher(PoseStamped, graph.OBJECT_POSE, graph.SENSOR_QOS)
        self._contact_events = self.create_publisher(
            ContactEvent, graph.CONTACT_EVENTS, graph.COMMAND_QOS
        )
        self._driver = SimDriver(
            self._scene,
            arms,
            params,
            obj=obj,
            real_time=p["real_time"],
            lockstep=p["lockstep"],
            on_event=self._on_event,
            on_contact=self._on_contact,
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
            execute = self.create_service(
                ExecuteTrajectory,
                graph.execute_trajectory(arm),
                lambda req, res, arm=arm: self._on_execute(arm, req, res),
                callback_group=MutuallyExclusiveCallbackGroup(),
            )
            introspect(self, execute)  # every executed trajectory is in the bag
        self.create_service(
            ResetScene,
            graph.RESET_SCENE,
            self._on_reset,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            SimMonitor,
            graph.SIM_MONITOR,
            self._on_monitor,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        # the streams' messages, kept serialized and refilled (handoff_ros.serialized):
        # {arm: (its last snapshot, its stream)}; at rest the driver keeps its snapshots.
        # Both streams publish from one thread of their own: executor timers at 100 Hz
        # cost the node a wait-set rebuild per period (handoff_ros.periodic)
        self._state_streams: dict[str, tuple[JointStateSnapshot, SerializedStream]] = {}
        self._pose_stream = sim_conversions.object_pose_stream()
        self._last_pose = None
        self._sim_time_active, self._sim_time_checked = False, -math.inf
        self._streams = PeriodicThread(
            self,
            "streams",
            [
                (1.0 / p["joint_state_rate"], self._publish_states),
                (1.0 / p["object_pose_rate"], self._publish_object_pose),
            ],
        )
        self._streams.start()
        self.get_logger().info(
            f"simulating {arms} of scene {self._scene.name!r} at {1.0 / params.time_step:.0f} Hz "
            f"({'real time' if p['real_time'] else 'as fast as possible'}, "
            f"{'GUI' if params.gui else 'headless'}), object {obj.name!r}"
        )

    def shutdown(self) -> None:
        """Stop the publishing thread and the simulation thread."""
        self._streams.stop()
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

    def _on_contact(self, change: ContactChange) -> None:
        """Runs on the simulation thread: publish the ContactEvent."""
        self._contact_events.publish(sim_conversions.contact_event_msg(change, self._stamp()))
        what = "began" if change.begin else "ended"
        self.get_logger().warning(
            f"robot-robot contact {what} at t = {change.sim_time:.3f} s in phase "
            f"{change.phase!r}: {', '.join(change.pairs[:3])}"
        )

    def _stamp_ns(self) -> int:
        """The node clock's time [ns]: the system time unless ROS time is overridden (the
        same value as `now()` without its objects; the override is read once a second)."""
        now = time.monotonic()
        if now >= self._sim_time_checked + 1.0:
            self._sim_time_active = self.get_clock().ros_time_is_active
            self._sim_time_checked = now
        return self.get_clock().now().nanoseconds if self._sim_time_active else time.time_ns()

    def _publish_object_pose(self) -> None:
        pose = self._driver.object_pose()
        if pose is not None:
            # at rest the driver keeps its snapshot: restamp the bytes, skip the pose math
            block = None if pose is self._last_pose else (sim_conversions.pose_block(pose[1]),)
            self._last_pose = pose
            self._object_pose.publish(self._pose_stream.fill(self._stamp_ns(), block))

    def _publish_states(self) -> None:
        stamp_ns = self._stamp_ns()
        for arm, pub in self._states.items():
            snapshot = self._driver.joint_states(arm)
            if snapshot is None:
                continue
            last, stream = self._state_streams.get(arm, (None, None))
            if stream is None or last.names != snapshot.names:
                stream, last = conversions.joint_state_stream(snapshot.names), None
            blocks = (snapshot.positions, snapshot.velocities, snapshot.efforts)
            self._state_streams[arm] = (snapshot, stream)
            pub.publish(stream.fill(stamp_ns, None if snapshot is last else blocks))

    def _on_trajectory(self, arm: str, msg: JointTrajectory) -> None:
        if not msg.points:  # the ROS convention: an empty trajectory stops the arm
            try:
                n = self._driver.cancel_tasks(arm, "cancelled by an empty trajectory")
                self.get_logger().info(f"[{arm}] empty trajectory: {n} motions cancelled")
            except Exception as exc:
                self.get_logger().error(f"[{arm}] cancel failed: {type(exc).__name__}: {exc}")
            return
        try:
            trajectory = sim_conversions.driver_trajectory(msg)
        except HandoffError as exc:  # malformed message: report it like a refusal
            self._on_event(DriverEvent(arm, "trajectory", False, f"refused: {exc}"))
            return
        try:
            self._driver.submit_trajectory(arm, trajectory)
        except HandoffError:
            pass  # already reported as a failed trajectory event by the driver
        except Exception as exc:
            self._on_event(DriverEvent(arm, "trajectory", False, f"internal error: {exc}"))

    def _finger_task(self, arm: str, request: GripperCommand.Request) -> SimTask:
        """The finger task of a GripperCommand request; HandoffError for a bad one."""
        if request.arm and request.arm != arm:
            service = self.resolve_service_name(graph.gripper_command(arm))
            raise HandoffError(f"request for arm {request.arm!r} sent to {service}")
        if request.command not in GRIPPER_COMMANDS:
            raise HandoffError(
                f"command {request.command} is neither OPEN (0), CLOSE (1), SHAPE (2) "
                "nor RELEASE (3)"
            )
        if not (math.isfinite(request.max_effort) and request.max_effort <= MAX_EFFORT):
            raise HandoffError(
                f"max_effort must be a finite force <= {MAX_EFFORT:g} N "
                f"(<= 0: the rated grip force), got {request.max_effort!r}"
            )
        if request.command == GripperCommand.Request.OPEN:
            return FingerTask(arm, self._driver.q_open(arm))
        if request.command == GripperCommand.Request.CLOSE:
            force = request.max_effort if request.max_effort > 0 else None
            return FingerTask(arm, None, force)
        names, lower, upper = self._driver.finger_limits(arm)
        q = sim_conversions.finger_targets(request.joint_positions, names, lower, upper)
        if request.command == GripperCommand.Request.SHAPE:
            return FingerTask(arm, q)
        return ReleaseTask(arm, q, sim_conversions.free_time(request.free_time))

    def _on_gripper(
        self, arm: str, request: GripperCommand.Request, response: GripperCommand.Response
    ) -> GripperCommand.Response:
        try:
            task = self._finger_task(arm, request)
            action = GRIPPER_COMMANDS[request.command]
            try:
                outcome = self._driver.run_task(task, self._gripper_wait, action)
                success = not outcome.timed_out
                force = self._driver.finger_force(arm) if action == "gripper_close" else math.nan
                message = finger_message(action, outcome, force)
            except TaskCancelledError as exc:
                outcome, success, message = exc.outcome, False, exc.reason
            names = self._driver.finger_limits(arm)[0]
            return sim_conversions.finger_outcome_to_response(
                outcome, response, names, success, message
            )
        except Exception as exc:
            return refuse(response, exc, self.get_logger(), f"{arm} gripper_command")

    def _on_execute(
        self, arm: str, request: ExecuteTrajectory.Request, response: ExecuteTrajectory.Response
    ) -> ExecuteTrajectory.Response:
        try:
            trajectory = sim_conversions.driver_trajectory(request.trajectory)
        except HandoffError as exc:  # malformed: nothing moved
            response.refused = True
            response.stopped_at = math.nan
            return refuse(response, exc, self.get_logger(), f"{arm} execute_trajectory")
        try:
            timeout = self._task_timeout + SLOWDOWN * trajectory.duration
            outcome = self._driver.execute(arm, trajectory, request.guard_support, timeout)
            return sim_conversions.move_outcome_to_response(outcome, response)
        except TaskCancelledError as exc:
            return sim_conversions.move_outcome_to_response(exc.outcome, response, exc.reason)
        except Exception as exc:
            response.stopped_at = math.nan
            return refuse(response, exc, self.get_logger(), f"{arm} execute_trajectory")

    def _on_monitor(
        self, request: SimMonitor.Request, response: SimMonitor.Response
    ) -> SimMonitor.Response:
        try:
            args = sim_conversions.monitor_request(request)
            timeout = self._task_timeout + SLOWDOWN * max(0.0, args["wait"])
            snapshot = self._driver.monitor_command(**args, timeout=timeout)
            sim_conversions.snapshot_to_response(snapshot, response)
            bodies, constraints = self._driver.read(_physics_counts)
            threads = threading.enumerate()
            pool = sum(t.name.startswith(POOL_THREAD_PREFIX) for t in threads)
            return sim_conversions.resources_to_response(
                response, bodies, constraints, len(threads), pool, resident_memory()
            )
        except Exception as exc:
            return refuse(response, exc, self.get_logger(), "sim_monitor")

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


def _physics_counts(world: SimWorld) -> tuple[int, int]:
    """(bodies, constraints) in the world's PyBullet client (on the simulation thread)."""
    return world.client.getNumBodies(), world.client.getNumConstraints()


def resident_memory() -> float:
    """This process' resident set size [MB] (VmRSS of /proc/self/status; NaN without it)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run jaco_sim_driver jaco_sim_driver`."""
    spin_node(JacoSimDriverNode, args, num_threads=EXECUTOR_THREADS)


if __name__ == "__main__":
    main()
