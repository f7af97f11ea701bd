"""Hander planning figures (issue 2): t_i against the thesis, 70k-iteration plans, chain quality.

- t_i: annealing wall time / cost evaluations, against the thesis' 0.83 ms per
  iteration (i7-4700HQ, one thread, GraspIt!).
- Wall time of a complete hander plan (annealing, IK checks, closing, GWS) at
  n_h = 70,000, K_h = 6 for the six objects of Table 5.1.
- Batched chains against one chain at the same evaluation budget: the best
  heuristic cost reached, so quality is not traded for speed unseen.
"""

from __future__ import annotations

import time

import numpy as np

from handoff_core.annealing import Schedule, anneal
from handoff_core.cost_models import HanderCostModel
from handoff_core.grasp_state import GraspStateSpace
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.heuristics import HeuristicWeights
from handoff_core.objects import KNOWN_OBJECT_IDS, load_object
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose

THESIS_T_I = 0.83e-3  # s per iteration (thesis eq 5.1)
N_H = 70_000


def plans(planner: HanderPlanner, scene) -> None:
    print(
        f"{'object':>15} {'plan [s]':>9} {'anneal [s]':>10} {'t_i [us]':>9} "
        f"{'thesis/t_i':>10} {'rank1 eps':>9} {'IK':>3} {'grasps':>6}"
    )
    t_is = []
    for object_id in KNOWN_OBJECT_IDS:
        obj = load_object(object_id)
        X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
        start = time.perf_counter()
        plan = planner.plan(obj, X_BO, HanderParams(n_iterations=N_H, k=6, seed=0))
        wall = time.perf_counter() - start
        t_i = plan.timing["annealing"] / plan.stats["iterations"]
        t_is.append(t_i)
        best = plan.grasps[0].hander
        print(
            f"{object_id:>15} {wall:>9.2f} {plan.timing['annealing']:>10.2f} "
            f"{1e6 * t_i:>9.1f} {THESIS_T_I / t_i:>10.0f} {best.epsilon:>9.3f} "
            f"{'yes' if best.ik_feasible else 'no':>3} {len(plan.grasps):>6}"
        )
    t_i = float(np.mean(t_is))
    print(
        f"mean t_i = {1e6 * t_i:.1f} us per iteration (amortized over the batch, incl. IK "
        f"checks), {THESIS_T_I / t_i:.0f}x faster than the thesis' 830 us"
    )


def chains(scene, object_ids=("cube", "large_cylinder"), seeds=(0, 1, 2)) -> None:
    print("best heuristic cost at n = 70,000 evaluations (lower is better; no IK checks):")
    print(f"{'object':>15} {'chains':>6} {'best cost (mean over seeds)':>28} {'time [s]':>9}")
    gripper = HanderPlanner.from_scene(scene).gripper
    for object_id in object_ids:
        obj = load_object(object_id)
        X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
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


def main() -> None:
    scene = load_scene()
    planner = HanderPlanner.from_scene(scene)
    plans(planner, scene)
    chains(scene)


if __name__ == "__main__":
    main()
