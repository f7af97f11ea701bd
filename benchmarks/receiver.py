"""Algorithm 1 figures (issue 3): wall time at the thesis' settings against eq 5.1.

n_h = n_r = 70,000, K_h = K_r = 6 for the six objects of Table 5.1, receivers
evaluated by two worker processes (this machine has 2 cores). The thesis'
estimate is eq 5.1: (n_h + K n_r) t_i = (70,000 + 6 x 70,000) x 0.83 ms = 407 s.
"""

from __future__ import annotations

import time

from handoff_core.algorithm1 import plan_handoff
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import KNOWN_OBJECT_IDS, load_object
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene
from handoff_core.transforms import invert_pose

N, K = 70_000, 6
THESIS_SECONDS = (N + K * N) * 0.83e-3


def main(workers: int = 2) -> None:
    scene = load_scene()
    hander = HanderPlanner.from_scene(scene, "hander")
    receiver = ReceiverPlanner.from_scene(scene, "receiver")
    target_angle = scene.target_angle()
    print(f"thesis eq 5.1 estimate: {THESIS_SECONDS:.0f} s per object; {workers} workers")
    print(
        f"{'object':>15} {'total [s]':>9} {'hander [s]':>10} {'receivers [s]':>13} "
        f"{'speed-up':>8} {'rank1 Q_p':>9} {'free pairs':>10}"
    )
    for object_id in KNOWN_OBJECT_IDS:
        obj = load_object(object_id)
        X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
        start = time.perf_counter()
        plan = plan_handoff(
            hander,
            receiver,
            obj,
            X_BO,
            HanderParams(n_iterations=N, k=K, seed=0),
            ReceiverParams(n_iterations=N, k=K, seed=0, target_angle=target_angle),
            workers=workers,
        )
        wall = time.perf_counter() - start
        free = sum(not r.hull_intersects for g in plan.grasps for r in g.receivers)
        pairs = sum(len(g.receivers) for g in plan.grasps)
        print(
            f"{object_id:>15} {wall:>9.1f} {wall - plan.timing['receivers']:>10.1f} "
            f"{plan.timing['receivers']:>13.1f} {THESIS_SECONDS / wall:>7.0f}x "
            f"{plan.grasps[0].Q_p:>9.3f} {free:>4}/{pairs:<5}"
        )


if __name__ == "__main__":
    main()
