"""The handoff scene (config/scenes/*.yaml): support table, object placement, arm bases.

All poses are read as {position: [x, y, z] m, rpy: [roll, pitch, yaw] rad} (fixed
axes, R = Rz(yaw) Ry(pitch) Rx(roll)) and stored as 4x4 `X_W*` matrices.

Frame ids. Every pose the graph receives (a ``header.frame_id``) names its frame in one
convention, resolved by :meth:`Scene.resolve_pose`:

- ``"world"``: the scene's world frame W;
- ``"<arm>"`` or ``"<arm>_base"`` (e.g. ``"hander"``, ``"hander_base"``): the base frame
  B of that arm of the scene;
- ``""``: the default frame of the interface, which the interface documents (the
  hander arm's base for an ObjectDescription, the requested arm's base for
  PlanArmTrajectory's palm pose).

Anything else is refused with a SceneError listing the accepted names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from handoff_core.cli_defaults import DEFAULT_SCENE
from handoff_core.errors import SceneError
from handoff_core.paths import config_path
from handoff_core.transforms import angle_between, invert_pose, make_pose, rpy_to_matrix

WORLD_FRAME = "world"
BASE_SUFFIX = "_base"


def canonical_frame(frame_id: str, default: str) -> str:
    """``"world"`` or ``"<arm>_base"`` for a frame id of the convention ('' is `default`).

    Only the spelling is normalised (``"hander"`` -> ``"hander_base"``); whether the arm
    exists is checked by :meth:`Scene.frame_pose`.
    """
    frame = frame_id or default
    if frame == WORLD_FRAME or frame.endswith(BASE_SUFFIX):
        return frame
    return frame + BASE_SUFFIX


def pose_from_dict(data: Any, what: str) -> np.ndarray:
    """`X` from {position, rpy}; SceneError naming `what` when malformed."""
    try:
        position = np.asarray(data["position"], dtype=float).reshape(3)
        rpy = np.asarray(data.get("rpy", [0.0, 0.0, 0.0]), dtype=float).reshape(3)
    except (KeyError, TypeError, ValueError) as exc:
        raise SceneError(f"{what}: expected {{position: [x, y, z], rpy: [r, p, y]}}") from exc
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(rpy))):
        raise SceneError(f"{what}: pose has non-finite values")
    return make_pose(rpy_to_matrix(rpy), position)


@dataclass(frozen=True)
class Table:
    """A box-shaped support table: `size` [m] (x, y, z) and its centre pose `X_WT`."""

    size: np.ndarray
    X_WT: np.ndarray

    @property
    def top_height(self) -> float:
        """z of the top face in W [m] (the table is level)."""
        return float(self.X_WT[2, 3] + 0.5 * self.size[2])

    def top_plane_in(self, X_WF: np.ndarray) -> tuple[np.ndarray, float]:
        """The top face as (n_F, h): points p_F with n_F . p_F < h are below the table top."""
        X_FW = invert_pose(X_WF)
        n_F = X_FW[:3, :3] @ np.array([0.0, 0.0, 1.0])
        p_F = X_FW[:3, :3] @ np.array([0.0, 0.0, self.top_height]) + X_FW[:3, 3]
        return n_F, float(n_F @ p_F)


@dataclass(frozen=True)
class ArmPlacement:
    """One arm of the scene: its description files, base pose `X_WB` and home configuration."""

    name: str
    robot: Path
    gripper: Path
    urdf: Path
    X_WB: np.ndarray
    home: np.ndarray


@dataclass(frozen=True)
class Scene:
    """The handoff scene shared by every node."""

    name: str
    table: Table
    arms: dict[str, ArmPlacement]
    object_spec: str
    rest_xy: np.ndarray
    rest_yaw: float
    X_WO_handoff: np.ndarray
    path: Path
    X_WO_final: np.ndarray | None = None
    """`final.X_WO`: where the receiver places the object (thesis §1 step 5); None if absent."""

    def arm(self, name: str) -> ArmPlacement:
        """The named arm, or SceneError listing the arms of the scene."""
        if name not in self.arms:
            raise SceneError(f"scene {self.name!r} has no arm {name!r}; arms: {sorted(self.arms)}")
        return self.arms[name]

    def frame_pose(self, frame_id: str, default: str, what: str = "frame_id") -> np.ndarray:
        """`X_WF` of the frame F named `frame_id` (see the module docstring; '' is `default`).

        Raises:
            SceneError: naming `what` and the accepted frame ids.
        """
        frame = canonical_frame(frame_id, default)
        if frame == WORLD_FRAME:
            return np.eye(4)
        arm = frame.removesuffix(BASE_SUFFIX)
        if arm in self.arms:
            return self.arms[arm].X_WB
        accepted = ", ".join(f"'{a}' / '{a}{BASE_SUFFIX}'" for a in sorted(self.arms))
        raise SceneError(
            f"{what} {frame_id!r} is not '{WORLD_FRAME}', {accepted} or '' (here: {default!r})"
        )

    def resolve_pose(
        self,
        frame_id: str,
        X_FA: np.ndarray,
        target: str,
        default: str = WORLD_FRAME,
        what: str = "frame_id",
    ) -> np.ndarray:
        """`X_TA` of a pose `X_FA` given in frame F = `frame_id`, in frame T = `target`.

        X_TA = X_WT^-1 X_WF X_FA; both frames follow the frame-id convention of the
        module docstring, '' meaning `default`. Raises SceneError (naming `what`) for
        a frame id outside the convention.
        """
        X_WF = self.frame_pose(frame_id, default, what)
        X_WT = self.frame_pose(target, default, "target frame")
        X = np.array(X_FA, dtype=float)
        source, destination = canonical_frame(frame_id, default), canonical_frame(target, default)
        if source == destination:
            return X
        X_WA = X if source == WORLD_FRAME else X_WF @ X
        return X_WA if destination == WORLD_FRAME else invert_pose(X_WT) @ X_WA

    def object_pose_on_table(self, vertices_O: np.ndarray) -> np.ndarray:
        """`X_WO` of an object resting on the table top at the scene's xy and yaw.

        `vertices_O` (V, 3) are the object's vertices in O; the lowest one touches the top.
        """
        R = rpy_to_matrix([0.0, 0.0, self.rest_yaw])
        z_min = float(np.min((vertices_O @ R.T)[:, 2]))
        p = np.array([self.rest_xy[0], self.rest_xy[1], self.table.top_height - z_min])
        return make_pose(R, p)

    def target_angle(self) -> float:
        """Default G of eq 3.8 [rad]: angle between the arms' approach directions at the handoff.

        Each gripper is taken to approach the handoff point from its own base, so the
        approach axes are the unit vectors from each base to the handoff position.
        """
        p_WH = self.X_WO_handoff[:3, 3]
        hander, receiver = self.arm("hander"), self.arm("receiver")
        g_h = p_WH - hander.X_WB[:3, 3]
        g_r = p_WH - receiver.X_WB[:3, 3]
        return float(angle_between(g_h, g_r))


def scene_file(path: str | Path) -> tuple[Path, list[Path]]:
    """The file of a scene and the files looked at: a path (absolute, or relative to the
    config directory), or a bare file name of the config's scenes/ (`jaco_to_panda.yaml`
    is `scenes/jaco_to_panda.yaml`) when no such file is in the config directory itself."""
    file = config_path(path)
    bare = Path(path)
    if file.is_file() or bare.is_absolute() or bare.parent != Path("."):
        return file, [file]
    in_scenes = config_path(Path("scenes") / bare)
    return (in_scenes if in_scenes.is_file() else file), [file, in_scenes]


def load_scene(path: str | Path = DEFAULT_SCENE) -> Scene:
    """Read a scene file (relative paths resolve against the config directory; a bare
    file name also against its scenes/, see `scene_file`)."""
    file, looked_at = scene_file(path)
    try:
        data = yaml.safe_load(file.read_text())
    except FileNotFoundError as exc:
        where = " nor ".join(str(f) for f in looked_at)
        raise SceneError(f"scene file not found: {where}") from exc
    except yaml.YAMLError as exc:
        raise SceneError(f"scene file {file} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise SceneError(f"scene file {file}: expected a mapping at the top level")
    try:
        table_data = data["table"]
        size = np.asarray(table_data["size"], dtype=float).reshape(3)
        if np.any(size <= 0):
            raise SceneError(f"{file}: table size must be positive, got {size.tolist()}")
        table = Table(size=size, X_WT=pose_from_dict(table_data["X_WT"], "table.X_WT"))
        arms = {}
        for name, arm in data["arms"].items():
            arms[name] = ArmPlacement(
                name=name,
                robot=config_path(arm["robot"]),
                gripper=config_path(arm["gripper"]),
                urdf=config_path(arm["urdf"]),
                X_WB=pose_from_dict(arm["X_WB"], f"arms.{name}.X_WB"),
                home=np.asarray(arm["home"], dtype=float),
            )
        obj = data["object"]
        rest = obj.get("rest_on_table", {})
        scene = Scene(
            name=str(data.get("name", file.stem)),
            table=table,
            arms=arms,
            object_spec=str(obj["id"]),
            rest_xy=np.asarray(rest.get("xy", [0.0, 0.0]), dtype=float).reshape(2),
            rest_yaw=float(rest.get("yaw", 0.0)),
            X_WO_handoff=pose_from_dict(data["handoff"]["X_WO"], "handoff.X_WO"),
            path=file,
            X_WO_final=(
                pose_from_dict(data["final"]["X_WO"], "final.X_WO") if "final" in data else None
            ),
        )
    except SceneError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise SceneError(f"scene file {file}: missing or malformed field ({exc})") from exc
    for needed in ("hander", "receiver"):
        scene.arm(needed)
    return scene
