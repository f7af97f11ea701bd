"""Algorithm 1 through `/plan_handoff` while the graph runs, against the CLI (issue 14).

Issue 14's target: the same plan through `/plan_handoff` while the whole graph runs
within 1.2x of the CLI's time. For the cube and the 1,280-face mesh (`hander.mesh_object`,
sent as an STL file in a temporary directory of the user's data directory, one of the
node's default `mesh_roots`), n_h = n_r = 70,000, K_h = K_r = 6, seed 0:

1. The graph up (`handoff_bringup.lifecycle.Graph`: the planners, two
   receiver_grasp_planner instances so the K_h receiver jobs run on both cores as the
   CLI's two workers do, arm_motion_planner and jaco_sim_driver at rest; no recorder).
2. Per object, after one warm-up of each, `RUNS` rounds of: `plan_handoff` in this
   process with 2 worker processes (what `handoff plan --pairs --workers 2` runs); the
   CLI itself (`python -m handoff_core.cli plan --pairs --json`, the process's wall
   time, start-up included); a `/plan_handoff` request with `evaluate_pairs`, its round
   trip from this client. One after the other, as the machine's speed drifts within
   minutes.
3. Prints the medians, the graph's time over the in-process plan's and over the CLI
   process's, whether the graph ranked the same hander grasps as the in-process plan
   (their Q_p to 1e-9), and the yardstick before and after.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from benchmarks.hander import mesh_object, object_pose, print_yardstick
from handoff_core.algorithm1 import plan_handoff
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.mesh_policy import user_data_dir
from handoff_core.objects import load_object
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import load_scene

N, K, SEED, RUNS = 70_000, 6, 0, 3
TARGET_RATIO = 1.2  # issue 14: /plan_handoff within 1.2x of the CLI
ROOT = Path(__file__).resolve().parents[1]


class InProcess:
    """`plan_handoff` with 2 worker processes, in this process (what `handoff plan --pairs
    --workers 2` runs)."""

    def __init__(self) -> None:
        self.scene = load_scene()
        self.hander = HanderPlanner.from_scene(self.scene, "hander")
        self.receiver = ReceiverPlanner.from_scene(self.scene, "receiver")

    def __call__(self, spec: str) -> tuple[float, list[float]]:
        """(wall [s], Q_p best first) of one plan."""
        obj = load_object(spec)
        start = time.perf_counter()
        plan = plan_handoff(
            self.hander, self.receiver, obj, object_pose(self.scene, obj),
            HanderParams(n_iterations=N, k=K, seed=SEED),
            ReceiverParams(n_iterations=N, k=K, seed=SEED, target_angle=self.scene.target_angle()),
            workers=2,
        )  # fmt: skip
        return time.perf_counter() - start, [g.Q_p for g in plan.grasps]


def cli(spec: str) -> float:
    """Wall time [s] of the CLI process planning all of Algorithm 1 for `spec`."""
    command = [
        sys.executable, "-m", "handoff_core.cli", "plan", "--object", spec, "--pairs",
        "--workers", "2", "--seed", str(SEED), "--n-hander", str(N), "--k-hander", str(K),
        "--n-receiver", str(N), "--k-receiver", str(K), "--json", "--quiet",
    ]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT, env=dict(os.environ))
    return time.perf_counter() - start


def measure(specs: dict[str, str]) -> dict[str, dict]:
    """{object: {"local", "cli", "graph": median [s]; "same": bool}}: with the graph up,
    each round runs the in-process plan, the CLI process and the `/plan_handoff` request
    one after the other (the machine's speed drifts within minutes), after one warm-up
    of the first and the last."""
    from handoff_bringup.client import GraphClient
    from handoff_bringup.demo import object_description, resting_pose
    from handoff_bringup.lifecycle import Graph
    from handoff_bringup.specs import GraphOptions
    from handoff_core.scene import WORLD_FRAME
    from handoff_msgs.srv import PlanHandoff
    from handoff_ros import graph as names
    from handoff_ros.graph import GRAPH_NODES, HANDER

    local = InProcess()
    scene = local.scene
    options = replace(GraphOptions(), nodes=GRAPH_NODES, receivers=2, record=False)
    client = GraphClient(namespace=options.namespace)
    out = {}
    try:
        graph = Graph(options, node=client.node)
        try:
            graph.start()
            graph.wait_ready()

            def through_graph(request) -> tuple[float, list[float]]:
                start = time.perf_counter()
                response = client.call(
                    PlanHandoff, names.PLAN_HANDOFF, request, 900.0, graph, server=HANDER
                )
                if not response.success:
                    raise RuntimeError(f"/plan_handoff: {response.message}")
                return time.perf_counter() - start, [g.q_p for g in response.result.grasps]

            for name, spec in specs.items():
                X_WO = resting_pose(scene, load_object(spec))
                X_BO = scene.resolve_pose(WORLD_FRAME, X_WO, "hander_base")
                request = PlanHandoff.Request(
                    object=object_description(spec, X_BO, "hander_base"),
                    n_hander=N, k_hander=K, n_receiver=N, k_receiver=K, seed=SEED,
                    target_angle=math.nan, evaluate_pairs=True,
                )  # fmt: skip
                local(spec), through_graph(request)  # warm-up: each object's first plan
                walls: dict[str, list[float]] = {"local": [], "cli": [], "graph": []}
                same = True
                for _ in range(RUNS):
                    t_local, q_local = local(spec)
                    walls["local"].append(t_local)
                    walls["cli"].append(cli(spec))
                    t_graph, q_graph = through_graph(request)
                    walls["graph"].append(t_graph)
                    same &= len(q_local) == len(q_graph) and all(
                        abs(a - b) <= 1e-9 * max(1.0, abs(a))
                        for a, b in zip(q_local, q_graph, strict=True)
                    )
                out[name] = {k: statistics.median(v) for k, v in walls.items()} | {"same": same}
        finally:
            graph.stop()
    finally:
        client.close()
    return out


def main() -> None:
    print_yardstick()
    data = user_data_dir()  # inside the planner node's default mesh roots
    data.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=data, prefix="benchmark-") as tmp:
        mesh = mesh_object()
        mesh_file = Path(tmp) / f"{mesh.name}.stl"
        mesh.mesh.export(mesh_file)
        specs = {"cube": "cube", mesh.name: str(mesh_file)}
        results = measure(specs)
    print(
        f"Algorithm 1, n = {N}, K = {K}, seed {SEED}; medians of {RUNS} after a warm-up; "
        f"target: the graph within {TARGET_RATIO}x of the CLI"
    )
    print(
        f"{'object':>16} {'in process [s]':>14} {'CLI process [s]':>15} {'graph [s]':>9} "
        f"{'graph/in process':>16} {'graph/CLI':>9} {'same Q_p':>8}"
    )
    for name, r in results.items():
        print(
            f"{name:>16} {r['local']:>14.2f} {r['cli']:>15.2f} {r['graph']:>9.2f} "
            f"{r['graph'] / r['local']:>15.2f}x {r['graph'] / r['cli']:>8.2f}x "
            f"{json.dumps(r['same']):>8}"
        )
    print_yardstick()


if __name__ == "__main__":
    main()
