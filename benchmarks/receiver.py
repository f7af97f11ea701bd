"""Algorithm 1 figures (issues 3, 14): wall time at the thesis' settings against eq 5.1.

n_h = n_r = 70,000, K_h = K_r = 6 for the six objects of Table 5.1 and a generated
1,280-face mesh (`hander.mesh_object`), receivers evaluated by two worker processes
(this machine has 2 cores), with the compiled kernels and with the numpy reference
(one run each) and their ratio. The thesis' estimate is eq 5.1:
(n_h + K n_r) t_i = (70,000 + 6 x 70,000) x 0.83 ms = 407 s. Issue 14's targets
(<= 2 s per object, 4 s on a 1,000-face mesh, at a yardstick of 0.25 s) are printed
scaled by this run's yardstick, and each object's time over its target scaled by the
yardstick read just before it.
"""

from __future__ import annotations

import time

from benchmarks.hander import (
    REFERENCE_YARDSTICK,
    bench_objects,
    object_pose,
    print_yardstick,
    yardstick,
)
from handoff_core.algorithm1 import plan_handoff
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene

N, K = 70_000, 6
THESIS_SECONDS = (N + K * N) * 0.83e-3
TARGET = 2.0  # s per Table 5.1 object (issue 14)
TARGET_MESH = 4.0  # s on a 1,000-face mesh


def main(workers: int = 2) -> None:
    scale = print_yardstick()
    scene = load_scene()
    hander = HanderPlanner.from_scene(scene, "hander")
    receiver = ReceiverPlanner.from_scene(scene, "receiver")
    target_angle = scene.target_angle()
    print(
        f"thesis eq 5.1 estimate: {THESIS_SECONDS:.0f} s per object; {workers} workers; "
        f"target <= {TARGET * scale:.1f} s per object, {TARGET_MESH * scale:.1f} s on the "
        "mesh (scaled)"
    )
    print(
        f"{'object':>22} {'compiled [s]':>12} {'hander [s]':>10} {'receivers [s]':>13} "
        f"{'numpy [s]':>9} {'ratio':>6} {'vs 407 s':>8} {'rank1 Q_p':>9} {'free pairs':>10} "
        f"{'yardstick':>9} {'/target':>7}"
    )
    for obj in bench_objects():
        y = yardstick()  # the machine's speed drifts within minutes: read it per object
        target = TARGET_MESH if obj.name.startswith("mesh_") else TARGET
        target *= scale if y is None else y / REFERENCE_YARDSTICK
        X_BO = object_pose(scene, obj)
        walls, plans = {}, {}
        for backend in ("compiled", "numpy"):
            start = time.perf_counter()
            plans[backend] = plan_handoff(
                hander,
                receiver,
                obj,
                X_BO,
                HanderParams(n_iterations=N, k=K, seed=0, backend=backend),
                ReceiverParams(
                    n_iterations=N, k=K, seed=0, target_angle=target_angle, backend=backend
                ),
                workers=workers,
            )
            walls[backend] = time.perf_counter() - start
        plan, wall = plans["compiled"], walls["compiled"]
        free = sum(not r.hull_intersects for g in plan.grasps for r in g.receivers)
        pairs = sum(len(g.receivers) for g in plan.grasps)
        q_p = plan.grasps[0].Q_p if plan.grasps else float("nan")
        print(
            f"{obj.name:>22} {wall:>12.1f} {wall - plan.timing['receivers']:>10.1f} "
            f"{plan.timing['receivers']:>13.1f} {walls['numpy']:>9.1f} "
            f"{walls['numpy'] / wall:>5.1f}x {THESIS_SECONDS / wall:>7.0f}x "
            f"{q_p:>9.3f} {free:>4}/{pairs:<5} {y or float('nan'):>8.3f}s {wall / target:>6.1f}x"
        )
    print_yardstick()


if __name__ == "__main__":
    main()
