"""Hander planning figures (issues 2, 14): plan time and t_i, compiled kernels against numpy.

- The yardstick of this run (`../shared/tools/yardstick.py`, `total`) first: issue 14's
  targets hold on a machine whose yardstick reads 0.25 s, so each is printed scaled to
  this machine (target x yardstick / 0.25 s).
- Wall time of a complete hander plan (annealing, IK checks, closing, GWS) at
  n_h = 70,000, K_h = 6 for the six objects of Table 5.1 and a generated 1,280-face
  mesh, with the compiled kernels (median of `RUNS`) and the numpy reference (one run),
  the yardstick read just before the object and the plan's time over the target scaled
  by it (the machine's speed drifts by up to 2x within an hour),
  their ratio, t_i = annealing time / iterations against the thesis' 0.83 ms, and the
  grasps found (K honoured: 6 of 6, or the shortfall).
- Batched chains against one chain at the same evaluation budget: the best
  heuristic cost reached, so quality is not traded for speed unseen.
- The annealing loop alone (cost, collisions, acceptance, archive; no IK) at n =
  70,000, with the hander's and the receiver's cost models (the receiver around a
  hander gripper over the object's top): the compiled block loop (`annealing_block`)
  against the step-by-step loop in the same process, alternated, median of `RUNS`, and
  whether both gave the same run.
- The grasp trial in the simulator (`HanderParams.physics_trial`, off by default): the
  hander plan of each Table 5.1 object with it on, the trials it ran and the grasps they
  dropped, its wall time per trial, and the plan's time against the plan without it
  (one run each, alternated).
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from pathlib import Path

import numpy as np
import trimesh

from handoff_core.annealing import Schedule, anneal
from handoff_core.cost_models import HanderCostModel, ReceiverCostModel
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.heuristics import HeuristicWeights
from handoff_core.objects import KNOWN_OBJECT_IDS, GraspObject, load_object, object_from_mesh
from handoff_core.obstacles import HanderObstacle
from handoff_core.place_clearance import place_planes
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose, make_pose

THESIS_T_I = 0.83e-3  # s per iteration (thesis eq 5.1)
N_H = 70_000
RUNS = 3
YARDSTICK = Path(__file__).resolve().parents[2] / "shared" / "tools" / "yardstick.py"
REFERENCE_YARDSTICK = 0.25  # s: the machine issue 14's targets are stated for
TARGET_PLAN = 0.5  # s, a Table 5.1 object (issue 14)
TARGET_PLAN_MESH = 1.0  # s, a 1,000-face mesh
TARGET_T_I = 5e-6  # s per iteration, IK checks included


def yardstick() -> float | None:
    """This machine's yardstick `total` [s] now, or None without ../shared/tools."""
    if not YARDSTICK.is_file():
        return None
    spec = importlib.util.spec_from_file_location("yardstick", YARDSTICK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return float(module.yardstick()["total"])


def print_yardstick() -> float:
    """Print the yardstick and the factor the targets scale by; returns the factor."""
    y = yardstick()
    if y is None:
        print("yardstick: ../shared/tools/yardstick.py not found; targets unscaled")
        return 1.0
    scale = y / REFERENCE_YARDSTICK
    print(f"yardstick total = {y:.3f} s (targets x {scale:.2f} on this machine)")
    return scale


def mesh_object() -> GraspObject:
    """A 1,280-face watertight ellipsoid, 10 x 8 x 6 cm: a mesh with no analytic query."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.vertices *= [1.0, 0.8, 0.6]
    return object_from_mesh(mesh.vertices, mesh.faces, f"mesh_{len(mesh.faces)}_faces")


def bench_objects() -> list[GraspObject]:
    """The six Table 5.1 objects and `mesh_object()`."""
    return [load_object(i) for i in KNOWN_OBJECT_IDS] + [mesh_object()]


def object_pose(scene, obj: GraspObject) -> np.ndarray:
    """X_BO of `obj` resting on the scene's table, in the hander's base frame."""
    return invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)


def plans(planner: HanderPlanner, scene, scale: float) -> None:
    print(
        f"hander plan at n_h = {N_H}, K_h = 6; compiled: median of {RUNS}, numpy: one run; "
        f"target <= {TARGET_PLAN * scale:.2f} s per object, {TARGET_PLAN_MESH * scale:.2f} s "
        f"on the mesh, t_i <= {1e6 * TARGET_T_I * scale:.1f} us (scaled)"
    )
    print(
        f"{'object':>22} {'compiled [s]':>12} {'numpy [s]':>9} {'ratio':>6} {'t_i [us]':>8} "
        f"{'thesis/t_i':>10} {'rank1 eps':>9} {'grasps':>6} {'yardstick':>9} {'/target':>7}"
    )
    t_is = []
    for obj in bench_objects():
        y = yardstick()  # the machine's speed drifts within minutes: read it per object
        target = TARGET_PLAN_MESH if obj.name.startswith("mesh_") else TARGET_PLAN
        target *= scale if y is None else y / REFERENCE_YARDSTICK
        X_BO = object_pose(scene, obj)
        walls, plan = [], None
        for _ in range(RUNS):
            start = time.perf_counter()
            plan = planner.plan(obj, X_BO, HanderParams(n_iterations=N_H, k=6, seed=0))
            walls.append(time.perf_counter() - start)
        start = time.perf_counter()
        planner.plan(obj, X_BO, HanderParams(n_iterations=N_H, k=6, seed=0, backend="numpy"))
        wall_numpy = time.perf_counter() - start
        wall = statistics.median(walls)
        t_i = plan.timing["annealing"] / plan.stats["iterations"]
        t_is.append(t_i)
        eps = plan.grasps[0].hander.epsilon if plan.grasps else float("nan")
        print(
            f"{obj.name:>22} {wall:>12.2f} {wall_numpy:>9.2f} {wall_numpy / wall:>5.1f}x "
            f"{1e6 * t_i:>8.1f} {THESIS_T_I / t_i:>10.0f} {eps:>9.3f} {len(plan.grasps):>4}/6 "
            f"{y or float('nan'):>8.3f}s {wall / target:>6.1f}x"
        )
        if plan.shortfall:
            print(f"{'':>22} {plan.shortfall}")
    t_i = float(np.mean(t_is))
    print(
        f"mean t_i = {1e6 * t_i:.1f} us per iteration (compiled, amortized over the batch, "
        f"incl. IK checks), {THESIS_T_I / t_i:.0f}x faster than the thesis' 830 us"
    )


def chains(scene, object_ids=("cube", "large_cylinder"), seeds=(0, 1, 2)) -> None:
    print("best heuristic cost at n = 70,000 evaluations (lower is better; no IK checks):")
    print(f"{'object':>15} {'chains':>6} {'best cost (mean over seeds)':>28} {'time [s]':>9}")
    gripper = HanderPlanner.from_scene(scene).gripper
    for object_id in object_ids:
        obj = load_object(object_id)
        X_BO = object_pose(scene, obj)
        table = scene.table.top_plane_in(scene.arm("hander").X_WB @ X_BO)
        space = GraspStateSpace.for_grasp(obj, gripper)
        cost = HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, table)
        for n_chains in (1, 8, 32, 64):
            best, elapsed = [], 0.0
            for seed in seeds:
                start = time.perf_counter()
                result = anneal(
                    cost,
                    space.dimension,
                    n_iterations=N_H,
                    seed=seed,
                    n_chains=n_chains,
                    schedule=Schedule(),
                    keep=1,
                    periodic=space.periodic,
                    feasible_fn=cost.feasible,
                )
                elapsed += time.perf_counter() - start
                best.append(result.costs[0])
            print(
                f"{object_id:>15} {n_chains:>6} {np.mean(best):>14.3f} "
                f"(+- {np.std(best):.3f}) {elapsed / len(seeds):>12.2f}"
            )


def receiver_cost(obj: GraspObject, gripper) -> ReceiverCostModel:
    """The receiver's cost model around a hander gripper half closed over the top of `obj`
    (palm 2 cm above its bounding box, facing down), placed as the scene sets it down."""
    top = float(np.asarray(obj.half_extents)[2]) + 0.02
    X_OGh = make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, top]))
    hander = HanderObstacle(gripper, X_OGh, gripper.joint_positions(np.full(2, 0.5)))
    return ReceiverCostModel(
        obj, gripper, GraspStateSpace.for_grasp(obj, gripper), hander,
        weights=HeuristicWeights(), vertex_k=8, target_angle=np.pi, clearance=0.005,
        place_planes=place_planes(obj, np.eye(3)),
    )  # fmt: skip


def loops(scene) -> None:
    print(
        f"annealing loop at n = {N_H} (no IK checks), hander and receiver cost models: "
        f"compiled block against step by step, alternated, median of {RUNS}"
    )
    print(
        f"{'object':>22} {'role':>8} {'block [s]':>9} {'steps [s]':>9} {'ratio':>6} {'same run':>8}"
    )
    gripper = HanderPlanner.from_scene(scene).gripper
    for obj in bench_objects():
        table = scene.table.top_plane_in(scene.arm("hander").X_WB @ object_pose(scene, obj))
        space = GraspStateSpace.for_grasp(obj, gripper)
        costs = {
            "hander": HanderCostModel(obj, gripper, space, HeuristicWeights(), 8, table),
            "receiver": receiver_cost(obj, gripper),
        }
        for role, cost in costs.items():
            times: dict[bool, list[float]] = {True: [], False: []}
            results = {}
            for _ in range(RUNS):
                for fused in (True, False):
                    start = time.perf_counter()
                    results[fused] = anneal(
                        cost, space.dimension, n_iterations=N_H, seed=0, keep=12,
                        periodic=space.periodic,
                        feasible_fn=cost.feasible if fused else (lambda s, c=cost: c.feasible(s)),
                    )  # fmt: skip
                    times[fused].append(time.perf_counter() - start)
            same = np.array_equal(results[True].states, results[False].states) and np.array_equal(
                results[True].history_best, results[False].history_best
            )
            block, steps = statistics.median(times[True]), statistics.median(times[False])
            print(
                f"{obj.name:>22} {role:>8} {block:>9.3f} {steps:>9.3f} {steps / block:>5.2f}x "
                f"{same!s:>8}"
            )


def physics_trials(planner: HanderPlanner, scene) -> None:
    print(f"grasp trial in the simulator (physics_trial), hander plan at n_h = {N_H}, K_h = 6")
    print(
        f"{'object':>22} {'trials':>6} {'dropped':>7} {'s/trial':>7} {'plan on [s]':>11} "
        f"{'plan off [s]':>12} {'ratio':>6}"
    )
    per_trial = []
    for name in KNOWN_OBJECT_IDS:
        obj = load_object(name)
        X_BO = object_pose(scene, obj)
        walls = {}
        for on in (False, True):
            start = time.perf_counter()
            plan = planner.plan(obj, X_BO, HanderParams(n_iterations=N_H, seed=0, physics_trial=on))
            walls[on] = time.perf_counter() - start
        n = plan.stats["physics_trials"]
        each = plan.timing["physics_trial"] / n if n else float("nan")
        per_trial += [each] if n else []
        print(
            f"{name:>22} {n:>6} {plan.stats['physics_dropped']:>7} {each:>7.2f} "
            f"{walls[True]:>11.2f} {walls[False]:>12.2f} {walls[True] / walls[False]:>5.1f}x"
        )
    if per_trial:
        print(f"median {statistics.median(per_trial):.2f} s of wall time per trial")


def main() -> None:
    scale = print_yardstick()
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene)
    plans(planner, scene, scale)
    loops(scene)
    chains(scene)
    physics_trials(planner, scene)
    print_yardstick()


if __name__ == "__main__":
    main()
