"""Collision checking of one arm + gripper against the scene, with coal through Pinocchio.

The planning arm's collision geometry comes from its URDF (the primitives of
config/robots/*.yaml and config/grippers/*.yaml), reduced to the arm joints with the
fingers locked at a fixed posture (open by default). Everything else is a static
`Obstacle` placed in the planning arm's base frame B: the table, the object, and the
links of the other arm at its current configuration.

Checked pairs: every moving geometry (parent joint != universe) against every obstacle,
and self pairs whose parent joints are neither equal nor adjacent (a link never collides
with itself, the rigid gripper or its neighbour in the chain, so those pairs are dropped).

Three check modes share the pair list:

- ``FREE``: free-space motion. Arm-vs-environment pairs are inflated by `padding` [m]
  (coal's security margin), self pairs by `self_padding`.
- ``EXACT``: every pair, no margin.
- ``APPROACH``: the final straight approach to a grasp. The object is the target: the
  open fingers may touch it and the palm may come close. Finger-vs-object pairs accept
  a penetration up to `finger_tolerance` [m] and palm-vs-object pairs up to
  `contact_tolerance` [m] (coal's negative security margin), anything deeper is a
  collision; everything else (table, other arm, the arm's own links and the arm links
  vs the object) as ``EXACT``. For a non-convex object (a BVH mesh, where coal has no
  negative margin) finger-vs-object pairs are switched off and the palm gets no
  tolerance; likewise for a gripper link that is a mesh (a BVH: the Panda hand's).
"""

from __future__ import annotations

import enum
import functools
import hashlib
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import trimesh

from handoff_core.errors import PlanningError, RobotError


class CheckMode(enum.Enum):
    """Which pairs are active and with what margin (see the module docstring)."""

    FREE = "free"
    EXACT = "exact"
    APPROACH = "approach"


@dataclass(frozen=True)
class Obstacle:
    """A static collision geometry at pose `X_BO` (4, 4) in the planning arm's base frame.

    kind: "table", "object" (the grasp target: see CheckMode.APPROACH) or "arm" (a link
    of another arm), used in messages and for the approach exclusions.
    """

    name: str
    kind: str
    geometry: coal.CollisionGeometry
    X_BO: np.ndarray


def _se3(X: np.ndarray) -> pin.SE3:
    X = np.asarray(X, dtype=float)
    return pin.SE3(X[:3, :3].copy(), X[:3, 3].copy())


def box_geometry(size: np.ndarray) -> coal.Box:
    """A coal box of full side lengths `size` (3,) [m], centred on its frame."""
    x, y, z = (float(v) for v in size)
    return coal.Box(x, y, z)


_MESH_GEOMETRIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""mesh -> (its content hash, its coal geometry): `mesh_geometry`'s cache."""
_MESH_GEOMETRIES_LOCK = threading.Lock()


def mesh_geometry(mesh: trimesh.Trimesh) -> coal.CollisionGeometry:
    """coal geometry of a closed triangle mesh given in its own frame [m].

    A convex mesh becomes a `coal.Convex` (GJK, supports the negative margin of the
    approach mode); any other mesh a `coal.BVHModelOBBRSS` of its triangles (surface only:
    a link wholly inside the mesh is not detected, and no negative margin). Built once per
    mesh while it lives and its content (trimesh's hash) is unchanged: the executive
    attaches the held object to a hand for every candidate it checks, and coal reads a
    geometry without changing it, so the checkers share one.
    """
    content = hash(mesh)
    with _MESH_GEOMETRIES_LOCK:
        hit = _MESH_GEOMETRIES.get(mesh)
    if hit is not None and hit[0] == content:
        return hit[1]
    geometry = _build_mesh_geometry(mesh)
    with _MESH_GEOMETRIES_LOCK:
        _MESH_GEOMETRIES[mesh] = (content, geometry)
    return geometry


def _build_mesh_geometry(mesh: trimesh.Trimesh) -> coal.CollisionGeometry:
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(vertices) < 4 or len(faces) < 4:
        raise PlanningError(f"object mesh has {len(vertices)} vertices, {len(faces)} faces")
    if mesh.is_convex:
        points = coal.StdVec_Vec3s()
        for v in vertices:
            points.append(v)
        triangles = coal.StdVec_Triangle()
        for a, b, c in faces:
            triangles.append(coal.Triangle(int(a), int(b), int(c)))
        return coal.Convex(points, triangles)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(faces.astype(np.int32))
    bvh.endModel()
    return bvh


class ArmGeometry:
    """Kinematics (Pinocchio, arm joints only) and collision geometry of one arm + gripper.

    Attributes: model / data (reduced Pinocchio model whose joints are `joint_names`),
    geometry (pin.GeometryModel of the arm's links, placed in the base frame B),
    links[i] the URDF link of geometry i, groups[i] "arm", "palm" or "finger".
    """

    def __init__(
        self,
        model: pin.Model,
        geometry: pin.GeometryModel,
        palm_link: str,
        finger_links: Sequence[str],
        source: Path,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.geometry = geometry
        self.geometry_data = geometry.createData()
        self.source = source
        self.joint_names: list[str] = list(model.names)[1:]
        self.palm_link = palm_link
        self.links: list[str] = [model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        fingers = set(finger_links)
        self.groups: list[str] = [
            "palm" if link == palm_link else "finger" if link in fingers else "arm"
            for link in self.links
        ]
        self.parent_joints: list[int] = [g.parentJoint for g in geometry.geometryObjects]

    @property
    def ngeoms(self) -> int:
        return self.geometry.ngeoms

    def placements(self, q: np.ndarray) -> np.ndarray:
        """X_BL of every collision geometry at joint angles q (n,) [rad]: (ngeoms, 4, 4)."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data)
        return np.array([M.homogeneous for M in self.geometry_data.oMg])

    def as_obstacles(self, q: np.ndarray, X_BA: np.ndarray, prefix: str) -> list[Obstacle]:
        """This arm's links at configuration q as static obstacles of another arm.

        X_BA (4, 4): this arm's base frame A in the other arm's base frame B.
        """
        return [
            Obstacle(f"{prefix}/{self.links[i]}", "arm", g.geometry, X_BA @ X_AL)
            for i, (g, X_AL) in enumerate(
                zip(self.geometry.geometryObjects, self.placements(q), strict=True)
            )
        ]


@functools.lru_cache(maxsize=8)
def _urdf_collision_model(path: str, digest: str) -> tuple[pin.Model, pin.GeometryModel]:
    """The URDF's full model and collision geometry, parsed once per file content.

    A new finger posture needs only `pin.buildReducedModel` (about 0.1 ms), not a parse
    (0.3 s for the Panda's collision meshes; 1 s when its visual meshes were read too): the
    receiver's release sweep asks for a few postures per candidate. The cached models are
    shared and never modified (the reduction copies them). digest: of the file's bytes, so
    an edited file is read again.
    """
    # package://<name>/... mesh paths resolve beside the URDF (pybullet_data's robots)
    dirs = [str(Path(path).parent), str(Path(path).parent.parent)]
    return pin.buildModelsFromUrdf(
        path, package_dirs=dirs, geometry_types=pin.GeometryType.COLLISION
    )


def load_arm_geometry(
    urdf_path: str | Path,
    arm_joint_names: Sequence[str],
    palm_link: str,
    finger_joints: dict[str, float] | None = None,
    finger_links: Sequence[str] = (),
) -> ArmGeometry:
    """Read the URDF's collision geometry and lock every joint but `arm_joint_names`.

    finger_joints: posture [rad] of locked joints by name (others at 0, clipped to their
    limits), e.g. the gripper's open posture.
    """
    path = Path(urdf_path)
    try:
        digest = hashlib.sha1(path.read_bytes()).hexdigest()
        full, collision = _urdf_collision_model(str(path), digest)
    except (OSError, RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: cannot read URDF collision geometry: {exc}") from None
    names = list(full.names)
    missing = [n for n in arm_joint_names if n not in names]
    if missing:
        raise RobotError(f"{path}: no joints {missing}")
    q_ref = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
    for name, value in (finger_joints or {}).items():
        if name in names:
            j = full.joints[full.getJointId(name)]
            q_ref[j.idx_q] = value
    lock = [full.getJointId(n) for n in names[1:] if n not in arm_joint_names]
    model, geometry = pin.buildReducedModel(full, collision, lock, q_ref)
    if list(model.names)[1:] != list(arm_joint_names):
        raise RobotError(
            f"{path}: reduced joints {list(model.names)[1:]} differ from {list(arm_joint_names)}"
        )
    return ArmGeometry(model, geometry, palm_link, finger_links, path)


class CollisionChecker:
    """Validity of configurations of one arm among static obstacles (module docstring).

    padding [m]: margin of arm-vs-environment pairs in FREE mode; self_padding [m]: of
    self pairs in FREE mode; contact_tolerance / finger_tolerance [m]: palm / finger
    penetration of the target object accepted in APPROACH mode (convex objects; for a
    mesh object the fingers are not checked against it and the palm has no tolerance).
    """

    def __init__(
        self,
        arm: ArmGeometry,
        obstacles: Sequence[Obstacle],
        *,
        padding: float = 0.01,
        self_padding: float = 0.0,
        contact_tolerance: float = 0.0,
        finger_tolerance: float = 0.005,
    ) -> None:
        if min(padding, self_padding, contact_tolerance, finger_tolerance) < 0:
            raise PlanningError("collision padding and contact tolerance must be >= 0")
        self.arm = arm
        self.obstacles = list(obstacles)
        self.model = arm.model
        self.data = arm.model.createData()
        gm = pin.GeometryModel()
        for g in arm.geometry.geometryObjects:
            gm.addGeometryObject(g.copy())
        n_arm = arm.ngeoms
        for ob in self.obstacles:
            gm.addGeometryObject(pin.GeometryObject(ob.name, 0, _se3(ob.X_BO), ob.geometry))
        self.names = [g.name for g in gm.geometryObjects]
        self.labels = list(arm.links) + [ob.name for ob in self.obstacles]
        # (pair index) -> margins per mode, or None when the pair is inactive in that mode.
        margins: dict[CheckMode, list[float | None]] = {m: [] for m in CheckMode}
        model = arm.model
        for i in range(n_arm):
            ji = arm.parent_joints[i]
            for j in range(i + 1, n_arm):
                jj = arm.parent_joints[j]
                if ji == jj or model.parents[jj] == ji or model.parents[ji] == jj:
                    continue
                gm.addCollisionPair(pin.CollisionPair(i, j))
                margins[CheckMode.FREE].append(self_padding)
                margins[CheckMode.EXACT].append(0.0)
                margins[CheckMode.APPROACH].append(0.0)
            if ji == 0:
                continue  # static base vs static obstacles: never changes
            for k, ob in enumerate(self.obstacles):
                gm.addCollisionPair(pin.CollisionPair(i, n_arm + k))
                margins[CheckMode.FREE].append(padding)
                margins[CheckMode.EXACT].append(0.0)
                approach: float | None = 0.0
                if ob.kind == "object":
                    # coal's negative margin needs two convex shapes: no BVH object or link
                    link = arm.geometry.geometryObjects[i].geometry
                    convex = isinstance(ob.geometry, coal.ConvexBase) and not isinstance(
                        link, coal.BVHModelBase
                    )
                    if arm.groups[i] == "finger":
                        approach = -finger_tolerance if convex else None
                    elif arm.groups[i] == "palm" and convex:
                        approach = -contact_tolerance
                margins[CheckMode.APPROACH].append(approach)
        self.geometry = gm
        self._datas: dict[CheckMode, pin.GeometryData] = {}
        for mode, values in margins.items():
            gd = gm.createData()
            for p, m in enumerate(values):
                if m is None:
                    gd.deactivateCollisionPair(p)
                else:
                    gd.collisionRequests[p].security_margin = float(m)
            self._datas[mode] = gd
        self.n_pairs = len(gm.collisionPairs)
        self.n_checks = 0

    def is_valid(self, q: np.ndarray, mode: CheckMode = CheckMode.FREE) -> bool:
        """True when no active pair collides at q (n,) [rad] (joint limits not checked)."""
        self.n_checks += 1
        gd = self._datas[mode]
        return not pin.computeCollisions(self.model, self.data, self.geometry, gd, q, True)

    def colliding_pairs(self, q: np.ndarray, mode: CheckMode = CheckMode.EXACT) -> list[int]:
        """Indices (into geometry.collisionPairs) of every colliding active pair at q."""
        gd = self._datas[mode]
        pin.computeCollisions(self.model, self.data, self.geometry, gd, np.asarray(q), False)
        return [
            p
            for p in range(self.n_pairs)
            if gd.activeCollisionPairs[p] and gd.collisionResults[p].isCollision()
        ]

    def collisions(self, q: np.ndarray, mode: CheckMode = CheckMode.EXACT) -> list[tuple[str, str]]:
        """Every colliding active pair at q, as (link, link or obstacle) names."""
        pairs = self.geometry.collisionPairs
        return [
            (self.labels[pairs[p].first], self.labels[pairs[p].second])
            for p in self.colliding_pairs(q, mode)
        ]

    def deactivate(self, pairs: Sequence[int]) -> None:
        """Leave these pairs out of every mode's checks from now on (e.g. the contacts a
        motion starts in)."""
        for gd in self._datas.values():
            for p in pairs:
                gd.deactivateCollisionPair(int(p))

    def describe(self, q: np.ndarray, mode: CheckMode = CheckMode.EXACT) -> str:
        """Human-readable list of the colliding pairs at q (empty string when none)."""
        pairs = self.collisions(q, mode)
        return ", ".join(f"{a} vs {b}" for a, b in pairs[:4]) + (
            f" (+{len(pairs) - 4} more)" if len(pairs) > 4 else ""
        )

    def first_invalid(
        self, path: np.ndarray, resolution: float, mode: CheckMode = CheckMode.FREE
    ) -> int | None:
        """Check a piecewise-linear joint path (K, n) at steps <= `resolution` [rad] (L-inf).

        Returns the index of the segment (0..K-2; K-1 for a single point) that holds the
        first invalid configuration, or None when the whole path is valid.
        """
        path = np.asarray(path, dtype=float)
        if not self.is_valid(path[0], mode):
            return 0
        for k in range(len(path) - 1):
            a, b = path[k], path[k + 1]
            n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
            for t in np.arange(1, n + 1) / n:
                if not self.is_valid(a + t * (b - a), mode):
                    return k
        return None
