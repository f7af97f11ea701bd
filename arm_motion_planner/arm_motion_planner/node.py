"""arm_motion_planner: collision-free JACO trajectories (thesis Ch. 4.2 and Ch. 4 step 2).

Names are relative (handoff_ros.graph); below they are shown as in the default graph,
under a namespace (``--ros-args -r __ns:=/<ns>``) they are /<ns>/...

- service /plan_arm_trajectory (handoff_msgs/srv/PlanArmTrajectory): one arm to a palm
  pose X_BG (optionally through a pre-grasp `approach_distance` back along the palm's
  -z, then a straight approach), to a joint configuration, or (GOAL_CARTESIAN) along a
  straight palm line from the measured configuration to X_BG at most `max_palm_speed`
  (a lift, a retreat: `MotionPlanner.plan_cartesian`); `holding_object` leaves the
  object out of the arm's obstacles (it is in the hand); `execute` publishes the result.
  A failure answers its `rejection_code` (handoff_msgs/RejectionCode) and a text; a
  malformed request INVALID_GOAL and the reason. `planning_seconds` is the wall time of
  the whole request (IK, OMPL, timing, checks). GOAL_JOINTS and GOAL_CARTESIAN ignore
  approach_distance.
  The executive's fields (`handoff_executive.motion_port`): `start` arms planned from
  the given joints and fingers instead of the measured ones, `object_mode` (the node's
  object, none, or `object` at its pose, read under the node's mesh policy), `hands`
  re-modelled (fingers locked, the object held at X_GO), IK `seed_positions`, the
  segment name and `ignore`d obstacle kinds of a straight palm motion, arms it is
  `blind_to`, and factors on the velocity, acceleration and joint-step limits. Every
  request becomes the `handoff_core.execution.ports.MotionRequest` that the executive
  plans in process (`handoff_ros.motion_conversions`) and is planned by the same
  `LocalMotion`, so both plan the same motion.
- subscription /handoff/ranked_grasps (handoff_msgs/msg/RankedGrasps, transient local):
  the grasps are tried in rank order with the `approach_distance` parameter; the first
  feasible plan is published; every attempt, with the code of each failure, is
  published on /<arm>/grasp_attempts (handoff_msgs/msg/GraspAttempts, reliable,
  transient local, depth 1) after each message handled.
- subscriptions /<arm>/joint_states (sensor_msgs/JointState), the newest message taken at
  the start of every plan (`handoff_ros.latest`: no work per message at rest),
  and the pose of the other arm as an obstacle; the scene's home configuration until a
  state arrives; the finger joints, when a state has them all, shape each hand's
  collision model (open until then).
- publishers /<arm>/joint_trajectory (trajectory_msgs/JointTrajectory, reliable).

Obstacles: the scene's table, the other arm, and the object: the one of the last ranked
grasps message, else (parameter use_scene_object) the scene's object resting on the
table. Mesh files and inline meshes are read as the node's mesh policy allows
(`mesh_roots`, `max_mesh_*`: `handoff_core.mesh_policy`). The node only converts
messages and parameters; handoff_core.motion plans.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from handoff_core.errors import HandoffError
from handoff_core.execution.attached import HandModels
from handoff_core.execution.ports import LocalMotion, MotionRequest
from handoff_core.mesh_policy import MeshPolicy
from handoff_core.motion import (
    JointPlannerParams,
    MotionParams,
    MotionPlanner,
    MotionResult,
    WorldState,
)
from handoff_core.motion.joint_planner import PLANNERS
from handoff_core.objects import GraspObject, load_object
from handoff_core.results import RejectionCode
from handoff_core.scene import load_scene
from handoff_msgs.msg import GraspAttempt as GraspAttemptMsg
from handoff_msgs.msg import GraspAttempts, ObjectDescription, RankedGrasps
from handoff_msgs.srv import PlanArmTrajectory
from handoff_ros import conversions as ros_conversions
from handoff_ros import graph, motion_conversions
from handoff_ros.latest import LatestMessage
from handoff_ros.parameters import (
    ParameterSpec,
    declare,
    mesh_policy_from,
    mesh_policy_specs,
    values,
)
from handoff_ros.runtime import introspect, refuse, spin_node

PARAMETERS = [
    ParameterSpec(
        "scene", "scenes/handoff.yaml", "Scene file (relative to the config dir).", read_only=True
    ),
    ParameterSpec(
        "planner",
        "RRTConnect",
        "OMPL geometric planner (RRTConnect, RRT, PRM, ...).",
        choices=tuple(sorted(PLANNERS)),
    ),
    ParameterSpec("planning_timeout", 1.0, "OMPL search time limit per plan [s].", 0.01, 60.0),
    ParameterSpec(
        "collision_resolution", 0.02, "Joint step of OMPL's motion checks [rad].", 1e-4, 1.0
    ),
    ParameterSpec("planner_range", 0.0, "RRT extension length [rad]; 0: OMPL default.", 0.0, 50.0),
    ParameterSpec("simplify_timeout", 0.1, "Path simplification time [s]; 0: none.", 0.0, 10.0),
    ParameterSpec(
        "padding", 0.01, "Clearance from table, object and other arm in free motion [m].", 0.0, 0.2
    ),
    ParameterSpec("self_padding", 0.0, "Clearance between the arm's own links [m].", 0.0, 0.1),
    ParameterSpec(
        "contact_tolerance",
        0.003,
        "Palm penetration of a convex target object accepted at the grasp [m].",
        0.0,
        0.02,
    ),
    ParameterSpec(
        "finger_tolerance",
        0.005,
        "Open-finger penetration of a convex target object accepted on approach [m].",
        0.0,
        0.05,
    ),
    ParameterSpec(
        "approach_distance", 0.10, "Pre-grasp offset of ranked grasps, palm -z [m].", 0.0, 1.0
    ),
    ParameterSpec("approach_step", 0.005, "Cartesian step of the approach [m].", 1e-4, 0.1),
    ParameterSpec(
        "approach_max_joint_step", 0.1, "Largest joint change per approach step [rad].", 1e-3, 1.0
    ),
    ParameterSpec(
        "approach_velocity_scale", 0.5, "Approach speed as a fraction of the limits.", 0.01, 1.0
    ),
    ParameterSpec(
        "dense_resolution", 0.01, "Joint step of the final trajectory check [rad].", 1e-4, 0.5
    ),
    ParameterSpec("trajectory_dt", 0.02, "Sample period of published trajectories [s].", 1e-3, 1.0),
    ParameterSpec("velocity_scale", 1.0, "Fraction of the joint velocity limits used.", 0.01, 1.0),
    ParameterSpec(
        "acceleration_scale", 1.0, "Fraction of the joint acceleration limits used.", 0.01, 1.0
    ),
    ParameterSpec("max_goal_candidates", 3, "IK solutions handed to the planner.", 1, 20),
    ParameterSpec("ik_attempts", 8, "IK calls to find goal candidates.", 1, 100),
    ParameterSpec("seed", 0, "Seed of IK restarts and OMPL (OMPL: first plan only).", 0, 2**31 - 2),
    ParameterSpec(
        "use_scene_object",
        True,
        "Avoid the scene's object at rest on the table until ranked grasps name one (read "
        "at start).",
        read_only=True,
    ),
    ParameterSpec(
        "follow_ranked_grasps",
        True,
        "Plan the first feasible of each /handoff/ranked_grasps and publish it for execution "
        "(false when an executive drives the arms: handoff_executive).",
    ),
    *mesh_policy_specs(),
]


def motion_params(p: dict) -> MotionParams:
    """MotionParams of the node's parameter values."""
    return MotionParams(
        planner=JointPlannerParams(
            planner=p["planner"],
            timeout=p["planning_timeout"],
            resolution=p["collision_resolution"],
            range=p["planner_range"],
            simplify_timeout=p["simplify_timeout"],
            seed=p["seed"],
        ),
        padding=p["padding"],
        self_padding=p["self_padding"],
        contact_tolerance=p["contact_tolerance"],
        finger_tolerance=p["finger_tolerance"],
        approach_step=p["approach_step"],
        approach_max_joint_step=p["approach_max_joint_step"],
        approach_velocity_scale=p["approach_velocity_scale"],
        dense_resolution=p["dense_resolution"],
        trajectory_dt=p["trajectory_dt"],
        velocity_scale=p["velocity_scale"],
        acceleration_scale=p["acceleration_scale"],
        max_goal_candidates=p["max_goal_candidates"],
        ik_attempts=p["ik_attempts"],
        seed=p["seed"],
    )


class ArmMotionPlannerNode(Node):
    """ROS 2 shell around handoff_core.motion.MotionPlanner."""

    def __init__(self) -> None:
        super().__init__("arm_motion_planner")
        declare(self, PARAMETERS)
        p = values(self, PARAMETERS)
        self._scene = load_scene(p["scene"])
        self._planner = MotionPlanner.from_scene(self._scene, motion_params(p))
        self._motion = LocalMotion(HandModels(self._planner))
        self._object_cache: tuple[tuple, GraspObject] | None = None
        self._plan_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._object: tuple[object, np.ndarray, str] | None = None
        if p["use_scene_object"]:
            obj = load_object(self._scene.object_spec)
            self._object = (obj.mesh, self._scene.object_pose_on_table(obj.vertices), obj.name)
        self._states: dict[str, LatestMessage[JointState]] = {}
        self._trajectory_pubs = {}
        self._attempt_pubs = {}
        for name in self._planner.arms:
            self._trajectory_pubs[name] = self.create_publisher(
                JointTrajectory, graph.joint_trajectory(name), graph.COMMAND_QOS
            )
            self._attempt_pubs[name] = self.create_publisher(
                GraspAttempts, graph.grasp_attempts(name), graph.RESULT_QOS
            )
            # read at the start of a plan, not per message (handoff_ros.latest)
            self._states[name] = LatestMessage(
                self, JointState, graph.joint_states(name), graph.JOINT_STATE_SUBSCRIPTION_QOS
            )
        self.create_subscription(
            RankedGrasps,
            graph.RANKED_GRASPS,
            self._on_ranked,
            graph.RESULT_QOS,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self._service = self.create_service(
            PlanArmTrajectory,
            graph.PLAN_ARM_TRAJECTORY,
            self._on_plan,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        introspect(self, self._service)
        service = self.resolve_service_name(graph.PLAN_ARM_TRAJECTORY)
        self.get_logger().info(
            f"serving {service} for arms {sorted(self._planner.arms)} of scene "
            f"{self._scene.name!r} with {p['planner']}"
        )

    # ----------------------------------------------------------------- state

    def _world(self) -> WorldState:
        """Measured joints (home until measured), fingers and the node's object."""
        positions = {n: a.home.copy() for n, a in self._planner.arms.items()}
        fingers = {}
        for arm, state in self._states.items():
            msg = state.get()
            if msg is None:
                continue
            entry = self._planner.arm(arm)
            q = ros_conversions.joint_positions(msg, entry.joint_names)
            if q is not None:
                positions[arm] = q
            if entry.gripper is not None and entry.gripper.joint_names:
                q_fingers = ros_conversions.joint_positions(msg, entry.gripper.joint_names)
                if q_fingers is not None:
                    fingers[arm] = q_fingers
        with self._state_lock:
            obj = self._object
        if obj is None:
            return WorldState(positions, finger_positions=fingers)
        return WorldState(positions, obj[0], obj[1], obj[2], fingers)

    def _mesh_policy(self) -> MeshPolicy:
        return mesh_policy_from(values(self, PARAMETERS))

    def _resolve_object(self, msg: ObjectDescription) -> GraspObject:
        """The object a request gives, under the mesh policy; the last one is kept, so an
        executive sending the same object with every motion has it loaded once."""
        policy = self._mesh_policy()
        key: tuple = (policy, msg.source, msg.id, msg.mesh_scale)
        if msg.source == ObjectDescription.SOURCE_MESH_FILE:
            real = policy.resolve(msg.mesh_path)
            info = real.stat()
            key += (str(real), info.st_mtime_ns, info.st_size)
        elif msg.source == ObjectDescription.SOURCE_INLINE_MESH:
            key += (serialize_message(msg.mesh),)
        if self._object_cache is not None and self._object_cache[0] == key:
            return self._object_cache[1]
        obj = ros_conversions.object_from_msg(msg, policy)
        self._object_cache = (key, obj)
        return obj

    def _configure(self) -> None:
        """Apply the current parameter values (they may have been set since the last plan)."""
        self._planner.params = motion_params(values(self, PARAMETERS))
        self._planner.params.validate()

    def _base_pose(self, arm: str, X: np.ndarray, frame: str, what: str) -> np.ndarray:
        """A pose in frame `frame` (frame ids of handoff_core.scene; '' = `arm`'s base), in B."""
        base = f"{arm}_base"
        return self._scene.resolve_pose(
            frame, X, base, default=base, what=f"{what}.header.frame_id"
        )

    # ----------------------------------------------------------------- service

    def _on_plan(
        self, request: PlanArmTrajectory.Request, response: PlanArmTrajectory.Response
    ) -> PlanArmTrajectory.Response:
        start = time.monotonic()
        log = self.get_logger()
        arm = request.arm
        try:
            with self._plan_lock:
                self._configure()
                motion = motion_conversions.motion_request_from_msg(
                    request, self._planner, self._world(), self._resolve_object
                )
                cartesian = request.goal_type == PlanArmTrajectory.Request.GOAL_CARTESIAN
                result = self._plan(motion, request.max_palm_speed if cartesian else 0.0)
        except Exception as exc:
            response.planning_seconds = time.monotonic() - start
            if isinstance(exc, HandoffError):
                response.rejection_code = int(RejectionCode.INVALID_GOAL)
            return refuse(response, exc, log)
        response.planning_seconds = time.monotonic() - start
        motion_conversions.result_to_response(result, response)
        if not result.success:
            log.warning(f"{arm}: no plan: {response.message}")
            return response
        if request.execute:
            self._trajectory_pubs[arm].publish(response.trajectory)
        log.info(f"{arm}: {result.message}" + (" (published)" if request.execute else ""))
        return response

    def _plan(self, request: MotionRequest, palm_speed: float) -> MotionResult:
        """`LocalMotion.plan`; a straight palm motion under a speed cap [m/s] (which a
        MotionRequest does not carry) on the same request's planner."""
        if request.goal != "cartesian" or palm_speed == 0.0:
            return self._motion.plan(request)
        try:
            request.validate()
            return self._motion.planner(request).plan_cartesian(
                request.arm,
                request.target,
                request.state,
                speed=palm_speed,
                segment=request.segment,
                ignore=request.ignore,
            )
        except HandoffError as exc:
            return MotionResult(False, RejectionCode.INVALID_GOAL, str(exc))

    # ----------------------------------------------------------------- ranked grasps

    def _on_ranked(self, msg: RankedGrasps) -> None:
        log = self.get_logger()
        tag = msg.request_id or "ranked grasps"
        try:
            arm = msg.hander_arm or "hander"
            self._planner.arm(arm)
            obj = ros_conversions.object_from_msg(msg.object, self._mesh_policy())
            X = ros_conversions.pose_to_matrix(msg.object.pose.pose, "object.pose")
            X_BO = self._base_pose(arm, X, msg.object.pose.header.frame_id, "object.pose")
            X_WO = self._planner.arm(arm).X_WB @ X_BO
            with self._state_lock:
                self._object = (obj.mesh, X_WO, obj.name)
            if not values(self, PARAMETERS)["follow_ranked_grasps"]:
                log.info(f"[{tag}] ranked grasps of {obj.name}: not followed (an executive drives)")
                return
            grasps, hints = [], []
            names = self._planner.arm(arm).joint_names
            for g in msg.grasps:
                grasps.append(ros_conversions.pose_to_matrix(g.hander.pose, f"rank {g.rank}"))
                ok = list(g.hander.arm_joint_names) == names and len(
                    g.hander.arm_joint_positions
                ) == len(names)
                hints.append(np.asarray(g.hander.arm_joint_positions) if ok else None)
            world = self._world()
            log.info(f"[{tag}] planning {len(grasps)} ranked grasps of {obj.name} for {arm}")
            with self._plan_lock:
                self._configure()
                ranked = self._planner.plan_ranked_grasps(
                    arm,
                    X_BO,
                    grasps,
                    world,
                    values(self, PARAMETERS)["approach_distance"],
                    hints,
                )
        except HandoffError as exc:
            log.warning(f"[{tag}] refused: {exc}")
            return
        except Exception as exc:  # the node must keep running
            log.error(f"[{tag}] internal error: {type(exc).__name__}: {exc}")
            return
        report = GraspAttempts(request_id=msg.request_id, arm=arm, chosen=ranked.chosen)
        report.header.stamp = self.get_clock().now().to_msg()
        report.header.frame_id = f"{arm}_base"
        for attempt in ranked.attempts:
            r = attempt.result
            rank = msg.grasps[attempt.rank - 1].rank
            report.attempts.append(
                GraspAttemptMsg(
                    rank=rank,
                    palm_pose=ros_conversions.matrix_to_pose(attempt.X_BG),
                    success=r.success,
                    rejection_code=int(r.code),
                    rejection_reason="" if r.success else r.message,
                    planning_seconds=attempt.seconds,
                )
            )
            if not r.success:
                log.info(f"[{tag}] rank {rank}: {r.code.name}: {r.message}")
        self._attempt_pubs[arm].publish(report)
        if ranked.result is None:
            log.warning(f"[{tag}] none of the {len(grasps)} grasps is feasible")
            return
        rank = msg.grasps[ranked.chosen].rank
        publisher = self._trajectory_pubs[arm]
        publisher.publish(ros_conversions.trajectory_to_msg(ranked.result.trajectory))
        log.info(f"[{tag}] rank {rank}: {ranked.result.message}; published {publisher.topic_name}")


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run arm_motion_planner arm_motion_planner`."""
    spin_node(ArmMotionPlannerNode, args, num_threads=4)


if __name__ == "__main__":
    main()
