"""Any mesh (issue 11): what repairing an open mesh costs, and planning on the repair.

- For generated open meshes (a sphere with punched holes, a box without its top, a
  finned sphere, an L-shape and a torus with a non-manifold fin, a 20,480-face sphere
  with holes): the repair method `object_from_mesh` chose, its wall time (median of 3,
  after one warm-up run that compiles the winding-number kernel), the faces after it and
  the volume error against the closed original.
- A hander plan (n_h = 5,000, K_h = 3, seed 0, no arm) on the closed sphere mesh and on
  its repaired holed copy: wall times and the rank-1 epsilon of each.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import trimesh

from benchmarks.hander import print_yardstick
from handoff_core.gripper import load_gripper
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import object_from_mesh
from handoff_core.paths import config_path

RUNS = 3


def punched(mesh: trimesh.Trimesh, faces) -> tuple[np.ndarray, np.ndarray]:
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[list(faces)] = False
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)[keep]


def finned(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = f[0, 0], f[0, 1]
    tip = v[[a, b]].mean(axis=0) + np.array([0.0, 0.0, 0.004])
    return np.vstack([v, tip]), np.vstack([f, [a, b, len(v)]])


def l_shape() -> trimesh.Trimesh:
    outline = np.array([[0, 0], [0.10, 0], [0.10, 0.03], [0.03, 0.03], [0.03, 0.10], [0, 0.10]])
    triangles = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    return trimesh.creation.extrude_triangulation(outline, triangles, height=0.03)


def cases() -> list[tuple[str, trimesh.Trimesh, tuple[np.ndarray, np.ndarray]]]:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    big = trimesh.creation.icosphere(subdivisions=5, radius=0.04)
    box = trimesh.creation.box((0.08, 0.06, 0.05))
    top = np.flatnonzero(box.face_normals[:, 2] > 0.5)
    torus = trimesh.creation.torus(0.05, 0.015)
    L = l_shape()
    return [
        ("sphere, 6 faces punched", sphere, punched(sphere, [0, 1, 2, 300, 301, 600])),
        ("box without its top", box, punched(box, top)),
        ("finned sphere", sphere, finned(*punched(sphere, [5, 400]))),
        ("L-shape, finned", L, finned(*punched(L, [1, 10]))),
        ("torus, finned", torus, finned(*punched(torus, [1, 1024]))),
        ("20,480-face sphere, holed", big, punched(big, range(0, 2000, 7))),
    ]


def repairs() -> None:
    print(f"{'mesh':>28} {'faces':>6} {'method':>13} {'median [s]':>10} {'after':>6} {'dV':>7}")
    for name, closed, (v, f) in cases():
        object_from_mesh(v, f, "warm-up")
        walls = []
        for _ in range(RUNS):
            start = time.perf_counter()
            obj = object_from_mesh(v, f, name)
            walls.append(time.perf_counter() - start)
        dv = obj.mesh.volume / closed.volume - 1.0
        print(
            f"{name:>28} {len(f):>6} {obj.repair.method:>13} {statistics.median(walls):>10.3f} "
            f"{len(obj.mesh.faces):>6} {100 * dv:>6.1f}%"
        )


def planning() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    planner = HanderPlanner(load_gripper(config_path("grippers/kg3.yaml")), None, None, np.eye(4))
    params = HanderParams(n_iterations=5000, k=3, seed=0)
    for name, (v, f) in (
        ("closed sphere mesh", (sphere.vertices, sphere.faces)),
        ("repaired holed sphere", punched(sphere, [0, 1, 2, 300, 301, 600])),
    ):
        obj = object_from_mesh(v, f, name)
        start = time.perf_counter()
        plan = planner.plan(obj, np.eye(4), params)
        wall = time.perf_counter() - start
        eps = plan.grasps[0].hander.epsilon if plan.grasps else float("nan")
        print(f"plan on the {name:>22}: {wall:6.2f} s, rank-1 epsilon {eps:.4f}")


def main() -> None:
    print_yardstick()
    repairs()
    planning()


if __name__ == "__main__":
    main()
