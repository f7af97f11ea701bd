"""Renders of planned grasp pairs: the object and both grippers, as the thesis' raters saw
them (§5.3.3: "the object, and the two grippers, identified with different colors").

`render_plan_file(plan, out, ranks)` reads a plan document (an evaluation's
`DIR/plans/*.json`, or `handoff plan --pairs --json` output) and draws, for each
requested rank, the object's mesh with the hander's grasp (blue) and its best planned
receiving grasp (orange) from two viewpoints, in the object frame O. Grippers are drawn
as their links' collision primitives sampled `SPACING` apart (`closing.dense_link_samples`)
at the planned finger joints. Matplotlib 3D with the Agg backend: no display needed.
Figure: 2 viewpoints wide (`PANEL` pixels each) and one row per pair.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from handoff_core.closing import dense_link_samples
from handoff_core.evaluation.spec import EvaluationError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.objects import load_object
from handoff_core.scene import DEFAULT_SCENE, load_scene
from handoff_core.transforms import pose_from_quat, transform_points

SPACING = 0.004
"""m between the samples drawn on the grippers' primitives."""
PANEL = 400
"""Pixels of one viewpoint's panel (width and height)."""
VIEWS = ((25.0, -60.0), (-20.0, 120.0))
"""(elevation, azimuth) [deg] of the two viewpoints."""
COLOURS = {"hander": "tab:blue", "receiver": "tab:orange", "object": "0.75"}


def _pose(d: dict) -> np.ndarray:
    return pose_from_quat(np.asarray(d["position"]), np.asarray(d["orientation"]))


def _joints(gripper: GripperModel, grasp: dict) -> np.ndarray:
    """The grasp's finger joints [rad] in the gripper's order."""
    joints = grasp.get("finger_joints", {})
    missing = [n for n in gripper.joint_names if n not in joints]
    if missing:
        raise EvaluationError(f"the plan's grasp has no value for joints {missing}")
    return np.array([float(joints[n]) for n in gripper.joint_names])


def gripper_points(gripper: GripperModel, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Samples `(M, 3)` [m] of the gripper's primitives at palm pose X_OG, joints q, in O."""
    X_GL = gripper.link_poses(q)
    parts = [
        transform_points(X_OG @ X_GL[i], p_L)
        for i, p_L in enumerate(dense_link_samples(gripper, SPACING))
        if p_L.size
    ]
    return np.concatenate(parts)


def load_plan(path: str | Path) -> dict:
    """A plan document: {"object_spec", "scene", "plan": {...}} (or a bare plan)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise EvaluationError(f"cannot read the plan {path}: {exc}") from None
    if not isinstance(doc, dict):
        raise EvaluationError(f"{path} is not a plan document (a JSON object)")
    if "plan" not in doc:  # `handoff plan --json` output
        doc = {"object_spec": doc.get("object"), "scene": DEFAULT_SCENE, "plan": doc}
    grasps = doc["plan"].get("grasps") if isinstance(doc["plan"], dict) else None
    if not isinstance(grasps, list) or not grasps:
        raise EvaluationError(f"{path} has no ranked grasps to render")
    return doc


def render_plan_file(
    plan: str | Path,
    out: str | Path,
    ranks: list[int] | None = None,
    object_spec: str | None = None,
) -> tuple[int, int]:
    """Render the pairs of `ranks` (default all) of a plan file to the PNG `out`.

    `object_spec` overrides the plan's object (a mesh path, say). Returns the image's
    (width, height) in pixels. EvaluationError (or HandoffError) on a bad plan or rank.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    doc = load_plan(plan)
    obj = load_object(object_spec or doc["object_spec"])
    scene = load_scene(doc.get("scene") or DEFAULT_SCENE)
    grippers = {n: load_gripper(scene.arm(n).gripper) for n in ("hander", "receiver")}
    by_rank = {int(g["rank"]): g for g in doc["plan"]["grasps"]}
    ranks = sorted(by_rank) if ranks is None else ranks
    unknown = [k for k in ranks if k not in by_rank]
    if unknown:
        raise EvaluationError(f"the plan has no rank {unknown}; ranks {sorted(by_rank)}")
    dpi = 100
    fig = plt.figure(figsize=(2 * PANEL / dpi, len(ranks) * PANEL / dpi), dpi=dpi)
    triangles = obj.mesh.vertices[obj.mesh.faces]
    for row, k in enumerate(ranks):
        grasp = by_rank[k]
        clouds = {"hander": gripper_points(grippers["hander"], _pose(grasp["pose"]),
                                           _joints(grippers["hander"], grasp))}  # fmt: skip
        receivers = grasp.get("receivers") or []
        if receivers:
            r = receivers[0]
            clouds["receiver"] = gripper_points(
                grippers["receiver"], _pose(r["pose"]), _joints(grippers["receiver"], r)
            )
        everything = np.concatenate([obj.mesh.vertices, *clouds.values()])
        center = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
        half = 0.5 * float(np.max(everything.max(axis=0) - everything.min(axis=0)))
        for col, (elev, azim) in enumerate(VIEWS):
            ax = fig.add_subplot(len(ranks), 2, 2 * row + col + 1, projection="3d")
            ax.add_collection3d(
                Poly3DCollection(
                    triangles, facecolor=COLOURS["object"], edgecolor="none", alpha=0.6
                )
            )
            for name, p in clouds.items():
                ax.scatter(*p.T, s=0.5, c=COLOURS[name], depthshade=False, label=name)
            ax.set(xlim=(center[0] - half, center[0] + half),
                   ylim=(center[1] - half, center[1] + half),
                   zlim=(center[2] - half, center[2] + half))  # fmt: skip
            ax.set_box_aspect((1, 1, 1), zoom=1.4)
            ax.view_init(elev=elev, azim=azim)
            ax.set_axis_off()
            quality = f"Q_p {grasp['Q_p']:.2f}" if "Q_p" in grasp else f"q_h {grasp['q_h']:.2f}"
            ax.set_title(f"{obj.name} rank {k} ({quality}), view {col + 1}", fontsize=8)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95, wspace=0, hspace=0.05)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    size = tuple(int(v) for v in fig.canvas.get_width_height())
    plt.close(fig)
    return size
