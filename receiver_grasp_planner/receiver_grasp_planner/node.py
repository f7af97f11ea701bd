"""receiver_grasp_planner: serves /evaluate_receiver_grasps (Algorithm 1, steps 4-5).

Given the object and one hander grasp, the node synthesizes receiving grasps
around the held object (eqs 3.6-3.8), closes and GWS-scores the top K_r, tests
the convex hulls of both grippers (§3.3.2) and answers the ranked pairs and
Q_r (eq 3.9). Several instances may run (under namespaces) to share the work
of one /plan_handoff request.

Every evaluation is bounded in time: its deadline (the request's, else the `deadline`
parameter, else (D.1) of `handoff_core.deadline` from n_r) counts from when the
evaluation starts; past it the annealing stops and the answer is success=false with
`deadline_exceeded` and what was found so far. Requests are evaluated one at a time,
in arrival order (the service's queue holds `graph.SERVICE_QOS` depth).

The re-plan on the held object (thesis §6.3): a request with `warm_start` grasps (valid
poses and fingers, the gripper's number of finite amplitudes) seeds the annealing with
them (`ReceiverPlanner.evaluate`), and with `receiver_ik` only
receivers the scene arm reaches with the object at `object.pose` are kept (IK inside the
search with an avoid list; `handoff_ros.receiver_conversions`).
"""

from __future__ import annotations

import math
import time
import uuid
from pathlib import Path

import rclpy
from rclpy.node import Node

from handoff_core.arm import ArmModel, load_arm
from handoff_core.deadline import MAX_DEADLINE, Deadline, choose_deadline
from handoff_core.errors import DeadlineExceededError, GripperError, HandoffError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.objects import check_reach
from handoff_core.params import RANGES, ParameterError
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene
from handoff_msgs.srv import EvaluateReceiverGrasps
from handoff_ros import conversions, graph, parameters
from handoff_ros.parameters import ParameterSpec, values
from handoff_ros.receiver_conversions import replan_inputs
from handoff_ros.runtime import introspect, load_kernels, refuse, spin_node

ROLE = "receiver"
SEARCH = (
    "n_iterations",
    "k",
    "n_chains",
    "seed",
    "gws_mu",
    "gws_cone_edges",
    "min_rim_margin",
    "sweep_clearance",
    "max_tip_fingers",
)
"""Core tunables declared as parameters (n_iterations as n_receiver, k as k_receiver)."""
WEIGHTS = ("k_d", "k_a", "k_c", "k_o", "k_dg", "k_ag")
PARAMETERS = [
    ParameterSpec("scene", "scenes/handoff.yaml", "Scene file (relative to the config dir)."),
    ParameterSpec("arm", "receiver", "Scene arm whose gripper receives the object."),
    ParameterSpec(
        "gripper", "", "Receiving gripper description file; empty: the scene arm's gripper."
    ),
    *parameters.search_specs(ReceiverParams(), ROLE, SEARCH),
    ParameterSpec(
        "target_angle",
        float("nan"),
        "G of eq 3.8 [rad] between the approach axes; NaN: from the scene's arm placement.",
        *RANGES["target_angle"],
        nan_allowed=True,
    ),
    *parameters.weight_specs(WEIGHTS),
    ParameterSpec(
        "place_clear",
        ReceiverParams().place_clear,
        "Refuse receiving grasps whose hand is under the object where the scene sets it "
        "down (final.X_WO or a pose equivalent under the object's symmetries): in the "
        "annealing and after closing (CANNOT_PLACE; handoff_core.place_clearance).",
    ),
    ParameterSpec(
        "hold_weight",
        ReceiverParams().hold_weight,
        "Refuse receiving grasps that need more than the gripper's grip force to hold the "
        "object's weight at the scene's handoff and final orientations "
        "(CANNOT_HOLD_WEIGHT; handoff_core.weight_load).",
    ),
    ParameterSpec(
        "physics_trial",
        ReceiverParams().physics_trial,
        "Try each receiving grasp that passes the other checks in PyBullet before accepting "
        "it: the hand alone closes on the object pinned at the scene's handoff orientation, "
        "the pin is removed, and the grasps that let the object fall or slide out are "
        "refused (DROPS_IN_SIMULATION; handoff_core.sim.grasp_trial).",
    ),
    ParameterSpec(
        "object_density",
        ReceiverParams().object_density,
        "Density of the object [kg/m^3] for its weight (hold_weight, physics_trial).",
        1.0,
        30_000.0,
    ),
    *parameters.mesh_policy_specs(),
    ParameterSpec(
        "deadline",
        0.0,
        "Seconds an evaluation may take when the request gives no deadline; 0: from n_r, "
        "30 s + 200 us per iteration (handoff_core.deadline).",
        0.0,
        MAX_DEADLINE,
    ),
]


class ReceiverGraspPlannerNode(Node):
    """ROS 2 shell around handoff_core.receiver_planner."""

    def __init__(self) -> None:
        super().__init__("receiver_grasp_planner")
        p = parameters.declared_values(self, PARAMETERS)
        self._scene = load_scene(p["scene"])
        placement = self._scene.arm(p["arm"])
        gripper_file = config_path(p["gripper"]) if p["gripper"] else placement.gripper
        self._planner = ReceiverPlanner(
            load_gripper(gripper_file),
            R_WO_final=self._scene.X_WO_final,
            R_WO_handoff=self._scene.X_WO_handoff,
        )
        load_kernels(self)
        self._arm_name = p["arm"]
        self._arm_model: ArmModel | None = None
        self._grippers: dict[str, GripperModel] = {}
        self._service = self.create_service(
            EvaluateReceiverGrasps,
            graph.EVALUATE_RECEIVER_GRASPS,
            self._on_evaluate,
            qos_profile=graph.SERVICE_QOS,
        )
        introspect(self, self._service)
        service = self.resolve_service_name(graph.EVALUATE_RECEIVER_GRASPS)
        self.get_logger().info(f"serving {service} with gripper {self._planner.gripper.name!r}")

    def _hander_gripper(self, name: str) -> GripperModel:
        """The hander's gripper by description name (config/grippers/<name>.yaml)."""
        if not name:
            raise GripperError("hander_grasp.gripper is empty: name the hander's gripper")
        if name not in self._grippers:
            path = config_path(Path("grippers") / f"{name}.yaml")
            if not path.is_file():
                raise GripperError(f"unknown gripper {name!r}: no description {path}")
            self._grippers[name] = load_gripper(path)
        return self._grippers[name]

    def _arm(self) -> ArmModel:
        """The receiver arm (tip at the gripper's palm), loaded at the first IK request."""
        if self._arm_model is None:
            urdf = self._scene.arm(self._arm_name).urdf
            self._arm_model = load_arm(urdf, tip_frame=self._planner.gripper.palm_link)
        return self._arm_model

    def _params_for(self, request: EvaluateReceiverGrasps.Request) -> ReceiverParams:
        """Node parameters with the request's overrides (the hander's GWS parameters among
        them, so Q_r is on the hander's scale); PlanningError naming the parameter."""
        p = values(self, PARAMETERS)
        angle = request.target_angle if math.isfinite(request.target_angle) else p["target_angle"]
        if not math.isfinite(angle):
            angle = self._scene.target_angle()
        overrides = {
            "n_iterations": request.n_receiver if request.n_receiver != 0 else None,
            "k": request.k_receiver if request.k_receiver != 0 else None,
            "seed": request.seed if request.seed >= 0 else None,
            "gws_mu": request.gws_mu if request.gws_mu > 0.0 else None,
            "gws_cone_edges": request.gws_cone_edges if request.gws_cone_edges > 0 else None,
        }
        kwargs = parameters.search_values(p, ROLE, SEARCH)
        kwargs.update({f: v for f, v in overrides.items() if v is not None})
        weights = parameters.weights_from(p, WEIGHTS)
        params = ReceiverParams(
            **kwargs,
            weights=weights,
            target_angle=angle,
            place_clear=p["place_clear"],
            hold_weight=p["hold_weight"],
            physics_trial=p["physics_trial"],
            object_density=p["object_density"],
        )
        try:
            params.validate()
        except ParameterError as exc:
            raise parameters.in_ros_names(exc, ROLE) from exc
        return params

    def _on_evaluate(self, request, response):
        start = time.monotonic()
        tag = uuid.uuid4().hex[:6]
        log = self.get_logger()
        try:
            params = self._params_for(request)
            seconds = choose_deadline(
                request.deadline, values(self, PARAMETERS)["deadline"], params.n_iterations
            )
            if request.deadline_clock > 0.0:  # the hander's deadline on the ROS clock
                left = request.deadline_clock - self.get_clock().now().nanoseconds * 1e-9
                seconds = min(seconds, max(left, 0.0))
            deadline = Deadline(seconds, start=start)
            deadline.check("the queue", found="the hander's deadline passed before it started")
            policy = parameters.mesh_policy_from(values(self, PARAMETERS))
            obj = conversions.object_from_msg(request.object, policy)
            hander = conversions.grasp_from_msg(request.hander_grasp, "hander_grasp")
            hander_gripper = self._hander_gripper(hander.gripper)
            warm, ik = replan_inputs(
                request,
                self._scene,
                self._arm_name,
                self._arm() if request.receiver_ik else None,
                self._planner.gripper.eigengrasps.shape[0],
            )
            check_reach(
                obj,
                {
                    f"receiver {self._planner.gripper.name}": self._planner.gripper.reach,
                    f"hander {hander_gripper.name}": hander_gripper.reach,
                },
            )
            log.info(
                f"[{tag}] {obj.name}: n_r={params.n_iterations} K_r={params.k} "
                f"deadline {seconds:.3g} s"
                + (f", {len(warm)} warm-start grasps" if warm else "")
                + (", receiver IK" if ik is not None else "")
            )

            def progress(_stage: str, _fraction: float, _best: float) -> None:
                if not rclpy.ok():
                    raise HandoffError("receiver_grasp_planner is shutting down")

            evaluation = self._planner.evaluate(
                obj,
                hander,
                hander_gripper,
                params,
                progress=deadline.progress(progress),
                warm_start=warm,
                ik=ik,
            )
            if deadline.passed():
                raise deadline.exceeded(
                    "closing, GWS and hulls",
                    1.0,
                    found=f"{len(evaluation.pairs)} receiving grasps, Q_r {evaluation.Q_r:.3f}",
                )
        except Exception as exc:
            response.deadline_exceeded = isinstance(exc, DeadlineExceededError)
            response.seconds = time.monotonic() - start
            return refuse(response, exc, log, tag)
        conversions.evaluation_to_response(evaluation, response)
        response.seconds = time.monotonic() - start
        response.success = True
        response.message = (
            f"{len(evaluation.pairs)} receiving grasps, Q_r {evaluation.Q_r:.3f}, "
            f"{len(evaluation.rejected)} rejected"
            + (f" ({evaluation.reason})" if evaluation.reason else "")
            + "".join(f"; {note}" for note in obj.notes)
        )
        log.info(f"[{tag}] {response.message} in {response.seconds:.2f} s")
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run receiver_grasp_planner receiver_grasp_planner`."""
    spin_node(ReceiverGraspPlannerNode, args, num_threads=1)
