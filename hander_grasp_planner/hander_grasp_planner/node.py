"""hander_grasp_planner: serves plan_handoff with Algorithm 1 of the thesis.

The node converts the request and its parameters to handoff_core types, calls
the core planner, and publishes the ranked result on handoff/ranked_grasps
(transient local, so late subscribers such as arm_motion_planner get it). Names are
relative (handoff_ros.graph): /plan_handoff in the default graph, /<ns>/plan_handoff
when started with ``--ros-args -r __ns:=/<ns>``.

Every request is bounded in time: its deadline (the request's, else the `deadline`
parameter, else (D.1) of `handoff_core.deadline` from n) counts from its arrival, and
past it the plan stops and is answered success=false with what was found so far.
One request is planned at a time; up to `max_queue` wait in arrival order and any
further one is refused at once with `busy` and its queue position
(`handoff_ros.admission`).
"""

from __future__ import annotations

import threading
import time
import uuid

import numpy as np
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from hander_grasp_planner.receivers import ReceiverClients, ReceiverUnavailableError
from handoff_core.algorithm1 import ReceiverJob, evaluate_pairs
from handoff_core.deadline import MAX_DEADLINE, Deadline, choose_deadline
from handoff_core.errors import DeadlineExceededError, HandoffError
from handoff_core.gripper import reaches_of
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import check_reach
from handoff_core.params import ParameterError, ReceiverParams
from handoff_core.results import ReceiverEvaluation, rejection_summary
from handoff_core.scene import load_scene
from handoff_msgs.msg import RankedGrasps
from handoff_msgs.srv import PlanHandoff
from handoff_ros import conversions, graph, parameters
from handoff_ros.admission import AdmissionQueue, BusyError, executor_threads
from handoff_ros.markers import plan_markers
from handoff_ros.parameters import ParameterSpec, values
from handoff_ros.runtime import load_kernels, refuse, spin_node

ROLE = "hander"
SEARCH = (
    "n_iterations",
    "k",
    "n_chains",
    "seed",
    "vertex_k",
    "ik_check_interval",
    "gws_mu",
    "gws_cone_edges",
    "max_tip_fingers",
)
"""Core tunables declared as parameters (n_iterations as n_hander, k as k_hander)."""
WEIGHTS = ("k_d", "k_a", "k_c", "k_o")
PARAMETERS = [
    ParameterSpec("scene", "scenes/handoff.yaml", "Scene file (relative to the config dir)."),
    ParameterSpec("arm", "hander", "Scene arm that executes the hander grasp."),
    *parameters.search_specs(HanderParams(), ROLE, SEARCH),
    *parameters.weight_specs(WEIGHTS),
    ParameterSpec(
        "handoff_ik",
        HanderParams().handoff_ik,
        "Require the hander arm's IK at the scene's handoff pose (handoff.X_WO) as well as at "
        "the pick, in the avoid-list check and the final filter (false: at the pick only, "
        "as in the thesis §3.2.2).",
    ),
    ParameterSpec(
        "hold_weight",
        HanderParams().hold_weight,
        "Refuse grasps that need more than the gripper's grip force to hold the object's "
        "weight at the pick and the handoff pose (CANNOT_HOLD_WEIGHT; "
        "handoff_core.weight_load).",
    ),
    ParameterSpec(
        "physics_trial",
        HanderParams().physics_trial,
        "Try each grasp that passes the other checks in PyBullet before accepting it: the "
        "hand alone closes on the object resting on a table top and lifts it, refusing the "
        "grasps that leave the object behind or drop it (DROPS_IN_SIMULATION; "
        "handoff_core.sim.grasp_trial).",
    ),
    ParameterSpec(
        "object_density",
        HanderParams().object_density,
        "Density of the object [kg/m^3] for its weight (hold_weight, physics_trial).",
        1.0,
        30_000.0,
    ),
    ParameterSpec("progress_period", 1.0, "Seconds between progress log lines.", 0.0, 3600.0),
    ParameterSpec(
        "receiver_services",
        [graph.EVALUATE_RECEIVER_GRASPS],
        "EvaluateReceiverGrasps services (relative: in the node's namespace); requests are "
        "spread over them round-robin.",
    ),
    ParameterSpec(
        "receiver_timeout",
        120.0,
        "Seconds to wait for all receiver evaluations of one plan before failing it.",
        0.1,
        86400.0,
    ),
    ParameterSpec(
        "deadline",
        0.0,
        "Seconds a request may take from its arrival (queue wait included) when it gives no "
        "deadline; 0: from its iterations, 30 s + 200 us per iteration (handoff_core.deadline).",
        0.0,
        MAX_DEADLINE,
    ),
    *parameters.mesh_policy_specs(),
    ParameterSpec(
        "max_queue",
        4,
        "Requests that may wait while one is planned; more are refused at once as busy.",
        0,
        64,
        read_only=True,
    ),
]


class HanderGraspPlannerNode(Node):
    """ROS 2 shell around handoff_core.hander_planner."""

    def __init__(self) -> None:
        super().__init__("hander_grasp_planner")
        p = parameters.declared_values(self, PARAMETERS)
        self._scene = load_scene(p["scene"])
        self._arm_name = p["arm"]
        self._planner = HanderPlanner.from_scene(self._scene, self._arm_name)
        load_kernels(self)
        self._queue = AdmissionQueue(p["max_queue"])
        self.executor_threads = executor_threads(p["max_queue"])
        """Threads `handoff_ros.runtime.spin_node` gives the executor."""
        self._receivers = ReceiverClients(self, list(p["receiver_services"]))
        self._publisher = self.create_publisher(RankedGrasps, graph.RANKED_GRASPS, graph.RESULT_QOS)
        self._markers = self.create_publisher(MarkerArray, graph.MARKERS, graph.RESULT_QOS)
        self._service = self.create_service(
            PlanHandoff,
            graph.PLAN_HANDOFF,
            self._on_plan,
            qos_profile=graph.SERVICE_QOS,
            callback_group=ReentrantCallbackGroup(),
        )
        service = self.resolve_service_name(graph.PLAN_HANDOFF)
        self.get_logger().info(
            f"serving {service} for arm {self._arm_name!r} of scene {self._scene.name!r} "
            f"(gripper {self._planner.gripper.name!r})"
        )

    def _params_for(self, request: PlanHandoff.Request) -> HanderParams:
        """Node parameters with the request's overrides; PlanningError naming the parameter."""
        p = values(self, PARAMETERS)
        kwargs = parameters.search_values(p, ROLE, SEARCH)
        if request.n_hander != 0:
            kwargs["n_iterations"] = request.n_hander
        if request.k_hander != 0:
            kwargs["k"] = request.k_hander
        if request.seed >= 0:
            kwargs["seed"] = request.seed
        params = HanderParams(
            **kwargs,
            weights=parameters.weights_from(p, WEIGHTS),
            handoff_ik=p["handoff_ik"],
            hold_weight=p["hold_weight"],
            physics_trial=p["physics_trial"],
            object_density=p["object_density"],
        )
        try:
            params.validate()
        except ParameterError as exc:
            raise parameters.in_ros_names(exc, ROLE) from exc
        return params

    def _deadline_for(
        self, request: PlanHandoff.Request, params: HanderParams, start: float
    ) -> Deadline:
        """The request's deadline from `start` (its arrival): the request's, the parameter's,
        or (D.1) of its iterations n_h (+ K_h n_r with the receivers, one after the other)."""
        iterations = params.n_iterations
        if request.evaluate_pairs:
            n_r = request.n_receiver if request.n_receiver > 0 else ReceiverParams().n_iterations
            iterations += params.k * n_r
        seconds = choose_deadline(
            request.deadline, values(self, PARAMETERS)["deadline"], iterations
        )
        return Deadline(seconds, start=start)

    def _object_pose(self, request: PlanHandoff.Request) -> np.ndarray:
        """X_BO from the request pose (frame ids of handoff_core.scene; '' = the arm's base)."""
        stamped = request.object.pose
        X = conversions.pose_to_matrix(stamped.pose, "object.pose")
        base = f"{self._arm_name}_base"
        return self._scene.resolve_pose(
            stamped.header.frame_id, X, base, default=base, what="object.pose.header.frame_id"
        )

    def _evaluate_pairs(
        self, request, plan, params: HanderParams, request_id: str, deadline: Deadline
    ) -> None:
        """Algorithm 1 steps 3-7 (`algorithm1.evaluate_pairs`) with the receivers over DDS.

        The core builds the jobs (seeds, the hander's GWS parameters) and ranks; this
        node's evaluator sends one request per job, all in flight, each with the time
        left of `deadline` as its own, and waits at most until the deadline (or the
        receiver timeout); then DeadlineExceededError names what was answered so far.
        """
        timeout = values(self, PARAMETERS)["receiver_timeout"]

        def over_dds(jobs: list[ReceiverJob]) -> list[ReceiverEvaluation]:
            left = deadline.remaining()
            if left <= 0.0:
                raise deadline.exceeded("receivers", 0.0, found=_found(plan))
            requests = [conversions.receiver_request_msg(job, request) for job in jobs]
            now = self.get_clock().now().nanoseconds * 1e-9
            for r in requests:
                r.deadline = left
                r.deadline_clock = now + left
            self.get_logger().info(
                f"[{request_id}] evaluating {len(requests)} hander grasps on "
                f"{', '.join(self._receivers.services)} ({left:.1f} s left)"
            )
            wait = min(timeout, left)
            try:
                answers = self._receivers.evaluate_all(requests, wait)
            except ReceiverUnavailableError as exc:
                if deadline.passed() or (wait < timeout and exc.timed_out):
                    raise _receivers_exceeded(deadline, plan, exc.answers, len(jobs)) from exc
                raise
            evaluations = []
            for answer, job in zip(answers, jobs, strict=True):
                if not answer.response.success:
                    if answer.response.deadline_exceeded:
                        raise _receivers_exceeded(deadline, plan, answers, len(jobs))
                    raise HandoffError(
                        f"{answer.service} refused hander grasp {answer.index + 1}: "
                        f"{answer.response.message}"
                    )
                evaluations.append(conversions.evaluation_from_response(answer.response, job))
            return evaluations

        evaluate_pairs(plan, over_dds, seed=params.seed, gws=params.gws)

    def _on_plan(
        self, request: PlanHandoff.Request, response: PlanHandoff.Response
    ) -> PlanHandoff.Response:
        start = time.monotonic()
        request_id = uuid.uuid4().hex[:8]
        log = self.get_logger()
        plan = None
        try:
            params = self._params_for(request)
            deadline = self._deadline_for(request, params, start)
            with self._queue.turn(deadline) as ahead:
                response.queue_position = ahead
                policy = parameters.mesh_policy_from(values(self, PARAMETERS))
                obj = conversions.object_from_msg(request.object, policy)
                check_reach(obj, reaches_of({n: a.gripper for n, a in self._scene.arms.items()}))
                X_BO = self._object_pose(request)
                log.info(
                    f"[{request_id}] planning {obj.name}: n_h={params.n_iterations} "
                    f"K_h={params.k} seed={params.seed} deadline {deadline.seconds:.3g} s"
                    + (f" (waited {deadline.elapsed():.2f} s behind {ahead})" if ahead else "")
                )
                period = values(self, PARAMETERS)["progress_period"]
                last = [0.0]

                def progress(stage: str, fraction: float, best: float) -> None:
                    if not rclpy.ok():
                        raise HandoffError("hander_grasp_planner is shutting down")
                    now = time.monotonic()
                    if now - last[0] >= period or fraction >= 1.0:
                        last[0] = now
                        log.info(
                            f"[{request_id}] {stage}: {100 * fraction:5.1f}% best cost {best:.4g}"
                        )

                plan = self._planner.plan(obj, X_BO, params, progress=deadline.progress(progress))
                if deadline.passed():
                    raise deadline.exceeded("closing and GWS", 1.0, found=_found(plan))
                if request.evaluate_pairs and plan.grasps:
                    self._evaluate_pairs(request, plan, params, request_id, deadline)
        except Exception as exc:
            if isinstance(exc, BusyError):
                response.busy = True
                response.queue_position = exc.position
            if isinstance(exc, DeadlineExceededError) and plan is not None:
                response.result = self._result_msg(plan, request, obj, request_id)
            return refuse(response, exc, log, request_id, (ReceiverUnavailableError,))
        result = self._result_msg(plan, request, obj, request_id)
        response.result = result
        response.success = bool(plan.grasps)
        best = plan.grasps[0] if plan.grasps else None
        if best is None:
            response.message = (
                f"no grasp found: all {len(plan.rejected)} candidates rejected "
                f"({rejection_summary(plan.rejected)}); try more iterations (n_hander)"
            )
        elif plan.pairs_evaluated:
            response.message = (
                f"{len(plan.grasps)} hander grasps ranked by Q_p in "
                f"{time.monotonic() - start:.2f} s; rank 1 Q_p {best.Q_p:.3f} "
                f"(q_h {best.q_h:.3f}, Q_r {best.Q_r:.3f})"
            )
        else:
            response.message = (
                f"{len(plan.grasps)} grasps in {time.monotonic() - start:.2f} s; rank 1 "
                f"q_h {best.q_h:.3f}, epsilon {best.hander.epsilon:.3g}"
            )
        if obj.notes:  # a repaired mesh, a suspicious size
            response.message += "; " + "; ".join(obj.notes)
        self._publisher.publish(result)
        # Markers are for people: built and published after the answer, not before it.
        threading.Thread(
            target=self._publish_markers, args=(result, obj, request_id), daemon=True
        ).start()
        log.info(f"[{request_id}] {response.message}")
        return response

    def _publish_markers(self, result: RankedGrasps, obj, request_id: str) -> None:
        """Publish the plan's markers (handoff/markers); a failure is logged, never raised."""
        try:
            self._markers.publish(plan_markers(result, obj=obj))
        except HandoffError as exc:
            self.get_logger().warning(f"[{request_id}] no markers: {exc}")
        except Exception as exc:  # the context may be shutting down
            self.get_logger().warning(f"[{request_id}] markers not published: {exc}")

    def _result_msg(self, plan, request, obj, request_id: str) -> RankedGrasps:
        """The RankedGrasps of `plan`, stamped now, in the object frame."""
        result = conversions.plan_to_msg(plan, request.object, self._arm_name)
        result.header.stamp = self.get_clock().now().to_msg()
        result.header.frame_id = "object"
        result.request_id = request_id
        return result


def _found(plan) -> str:
    """What a plan stopped at its deadline had found, for the refusal's message."""
    if not plan.grasps:
        return f"no hander grasp accepted ({len(plan.rejected)} rejected)"
    return (
        f"{len(plan.grasps)} hander grasps found (best q_h {plan.grasps[0].q_h:.3f}), "
        "returned in result"
    )


def _receivers_exceeded(
    deadline: Deadline, plan, answers: list, n_jobs: int
) -> DeadlineExceededError:
    """The deadline passed while the receivers evaluated: what they and the hander found."""
    done = [a for a in answers if a.response.success]
    best = max((a.response.q_r for a in done), default=float("nan"))
    found = f"{_found(plan)}; {len(done)} of {n_jobs} receiver evaluations answered"
    if done:
        found += f" (best Q_r {best:.3f})"
    return deadline.exceeded(
        "receivers", len(done) / max(n_jobs, 1), best, found=found + ", pairs not ranked"
    )


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run hander_grasp_planner hander_grasp_planner`."""
    spin_node(HanderGraspPlannerNode, args, num_threads=4)
