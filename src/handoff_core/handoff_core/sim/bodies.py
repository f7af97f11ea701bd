"""PyBullet bodies of the scene: the support table and the grasped object.

The object's collision shape is the convex hull of its mesh (exact for the Table 5.1
boxes, cylinders and the sphere, which are convex). A non-convex mesh is also replaced by
its hull: a conservative stand-in (fingers cannot enter concavities), stated in
`ObjectBody.collision`. Hulls with more than `MAX_HULL_VERTICES` vertices (the sphere's
fine icosphere) are reduced by farthest-point sampling of the hull vertices; the reduced
hull lies inside the original, e.g. within 0.3 mm for the 38 mm sphere.

Mass properties come from the mesh and a uniform density rho [kg/m^3]: m = rho V, the
centre of mass and the principal moments of inertia of the solid (trimesh), so the
simulated object is a rigid body with its true inertia. PyBullet reports and resets a
multibody base at its inertial frame I; `ObjectBody` converts to the object frame O.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import trimesh

from handoff_core.errors import ObjectError
from handoff_core.objects import GraspObject
from handoff_core.params import OBJECT_DENSITY
from handoff_core.transforms import invert_pose, make_pose, matrix_to_quat, quat_to_matrix

MAX_HULL_VERTICES = 256

DEFAULT_DENSITY = OBJECT_DENSITY
"""Object density [kg/m^3]: a packed cardboard box or softwood (pine 350-550 kg/m^3), the
one the hander planner's weight check assumes (`params.OBJECT_DENSITY`).

The Table 5.1 objects then weigh 0.12 kg (sphere) to 0.55 kg (large box), well within
the KG-3 payload figure in the gripper description.
"""


def hull_vertices(mesh: trimesh.Trimesh, max_vertices: int = MAX_HULL_VERTICES) -> np.ndarray:
    """Vertices `(K, 3)` [m] of the mesh's convex hull, at most `max_vertices` of them.

    Reduction keeps the extreme vertices spread over the hull (farthest-point sampling
    seeded with the vertex farthest from the centroid), so the reduced hull is inside the
    full one and close to it.
    """
    V = np.asarray(mesh.convex_hull.vertices, dtype=float)
    if len(V) <= max_vertices:
        return V
    centre = V.mean(axis=0)
    first = int(np.argmax(np.linalg.norm(V - centre, axis=1)))
    keep = [first]
    d = np.linalg.norm(V - V[first], axis=1)
    for _ in range(max_vertices - 1):
        i = int(np.argmax(d))
        keep.append(i)
        d = np.minimum(d, np.linalg.norm(V - V[i], axis=1))
    return V[np.array(keep)]


@dataclass(frozen=True)
class MassProperties:
    """Mass [kg], inertial frame X_OI (centre of mass, principal axes), moments [kg m^2]."""

    mass: float
    X_OI: np.ndarray
    principal_moments: np.ndarray


def mass_properties(mesh: trimesh.Trimesh, density: float) -> MassProperties:
    """Solid mass properties of a closed mesh of uniform `density` [kg/m^3]."""
    if not (np.isfinite(density) and density > 0):
        raise ObjectError(f"object density must be > 0 kg/m^3, got {density!r}")
    volume = float(mesh.volume)
    if not volume > 0:
        raise ObjectError("object mesh encloses no volume: cannot give it a mass")
    solid = mesh.copy()
    solid.density = density
    inertia = np.asarray(solid.moment_inertia, dtype=float)  # about the COM, mesh axes
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    moments = np.maximum(moments, 1e-12)
    return MassProperties(
        mass=density * volume,
        X_OI=make_pose(axes, np.asarray(solid.center_mass, dtype=float)),
        principal_moments=moments,
    )


class ObjectBody:
    """The object as a PyBullet rigid body; poses are `X_WO` (4, 4) of its frame O."""

    def __init__(
        self,
        client,
        obj: GraspObject,
        X_WO: np.ndarray,
        density: float = DEFAULT_DENSITY,
        friction: float = 0.5,
        spinning_friction: float = 0.0,
        rolling_friction: float = 0.0,
        shapes: dict | None = None,
    ) -> None:
        """`shapes`: the client's cache of (collision, visual) shape ids by mesh content.

        PyBullet keeps a mesh shape until its client disconnects (removeBody does not
        free it, and removeCollisionShape is refused while a body used it), so a world
        that replaces its object on every reset passes one cache and creates each
        object's shapes once: its memory stays flat over successive executions.
        """
        self.client = client
        self.obj = obj
        self.mass_properties = mass_properties(obj.mesh, density)
        self.density = density
        convex = bool(obj.mesh.is_convex)
        V = hull_vertices(obj.mesh)
        self.collision = (
            f"convex hull ({len(V)} vertices)"
            if convex
            else f"convex hull of a non-convex mesh ({len(V)} vertices; concavities are filled)"
        )
        X_OI = self.mass_properties.X_OI
        self._X_IO = invert_pose(X_OI)
        # The collision shape is given in the inertial frame I (the multibody base frame).
        V_I = (V - X_OI[:3, 3]) @ X_OI[:3, :3]
        V_vis = (np.asarray(obj.mesh.vertices) - X_OI[:3, 3]) @ X_OI[:3, :3]
        faces = np.asarray(obj.mesh.faces, dtype=np.int64)
        key = _shape_key(V_I, V_vis, faces)
        if shapes is not None and key in shapes:
            shape, visual = shapes[key]
        else:
            shape = client.createCollisionShape(client.GEOM_MESH, vertices=V_I.tolist())
            visual = client.createVisualShape(
                client.GEOM_MESH,
                vertices=V_vis.tolist(),
                indices=faces.reshape(-1).tolist(),
                rgbaColor=[0.85, 0.55, 0.2, 1.0],
            )
            if shapes is not None:
                shapes[key] = (shape, visual)
        self.shape_ids = (shape, visual)
        X_WI = np.asarray(X_WO, dtype=float) @ X_OI
        self.id = client.createMultiBody(
            baseMass=self.mass_properties.mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=X_WI[:3, 3].tolist(),
            baseOrientation=matrix_to_quat(X_WI[:3, :3]).tolist(),
        )
        client.changeDynamics(
            self.id,
            -1,
            lateralFriction=friction,
            spinningFriction=spinning_friction,
            rollingFriction=rolling_friction,
            localInertiaDiagonal=self.mass_properties.principal_moments.tolist(),
        )

    @property
    def mass(self) -> float:
        """Mass [kg]."""
        return self.mass_properties.mass

    def pose(self) -> np.ndarray:
        """X_WO (4, 4): the object frame in the world."""
        p, q = self.client.getBasePositionAndOrientation(self.id)
        X_WI = make_pose(quat_to_matrix(np.asarray(q)), np.asarray(p))
        return X_WI @ self._X_IO

    def set_pose(self, X_WO: np.ndarray) -> None:
        """Teleport the object to X_WO, at rest."""
        X_WI = np.asarray(X_WO, dtype=float) @ self.mass_properties.X_OI
        self.client.resetBasePositionAndOrientation(
            self.id, X_WI[:3, 3].tolist(), matrix_to_quat(X_WI[:3, :3]).tolist()
        )
        self.client.resetBaseVelocity(self.id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear velocity of the centre of mass [m/s], angular velocity [rad/s]) in W."""
        v, w = self.client.getBaseVelocity(self.id)
        return np.asarray(v), np.asarray(w)

    def remove(self) -> None:
        """Remove the body from the simulation."""
        self.client.removeBody(self.id)


def _shape_key(V_I: np.ndarray, V_visual: np.ndarray, faces: np.ndarray) -> str:
    """Digest of the shapes' content: equal meshes at equal inertial frames share shapes."""
    h = hashlib.blake2b(digest_size=16)
    for a in (V_I, V_visual, faces):
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(str(a.shape).encode())
    return h.hexdigest()


def create_table(client, size: np.ndarray, X_WT: np.ndarray, friction: float) -> int:
    """A static box table of `size` [m] (x, y, z) centred at X_WT; returns the body id."""
    shape = client.createCollisionShape(
        client.GEOM_BOX, halfExtents=(np.asarray(size) / 2).tolist()
    )
    visual = client.createVisualShape(
        client.GEOM_BOX, halfExtents=(np.asarray(size) / 2).tolist(), rgbaColor=[0.6, 0.5, 0.4, 1]
    )
    body = client.createMultiBody(
        0.0,
        shape,
        visual,
        np.asarray(X_WT)[:3, 3].tolist(),
        matrix_to_quat(np.asarray(X_WT)[:3, :3]).tolist(),
    )
    client.changeDynamics(body, -1, lateralFriction=friction)
    return body
