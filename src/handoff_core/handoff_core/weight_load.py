"""The object's weight as the wrench a grasp must apply to hold it (the lift check).

A grasp lifts the object only if its contacts can cancel gravity: with the object of
mass m [kg] and centre of mass p_OCom, and gravity g d_O (d_O the unit downward
direction in O, g = 9.81 m/s^2), the contacts must apply the wrench

    w_L = [f; (p_OCom - p_OCenter) x f / torque_scale],   f = -m g d_O,

in the GWS's units (`gws`: torques about p_OCenter divided by the object's
characteristic length). `gws.grasp_quality(..., loads=...)` gives the total normal
force the contacts need for it (`GwsQuality.hold_force`); a gripper whose grip force
is below that lets the object turn or slide out of its fingers as it rises, as the
KG-3 did with the large box held near one end (evaluation: the object "rose 0.0 cm").
The thesis' epsilon is the weakest direction of an arbitrary disturbance; the weight is
one known direction, and of a known size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoff_core.errors import PlanningError
from handoff_core.objects import GraspObject

GRAVITY = 9.81
"""m/s^2."""


@dataclass(frozen=True)
class ObjectWeight:
    """mass [kg] and centre of mass p_OCom [m] in O of a solid object."""

    mass: float
    p_OCom: np.ndarray


def object_weight(obj: GraspObject, density: float) -> ObjectWeight:
    """The mass and centre of mass of `obj`'s mesh filled at `density` [kg/m^3]."""
    if not (np.isfinite(density) and density > 0):
        raise PlanningError(f"object density must be > 0 kg/m^3, got {density!r}")
    volume = float(obj.mesh.volume)
    if not volume > 0:
        raise PlanningError(f"object {obj.name} encloses no volume: it has no weight to hold")
    return ObjectWeight(density * volume, np.asarray(obj.mesh.center_mass, dtype=float))


def weight_loads(
    weight: ObjectWeight,
    R_WOs: np.ndarray,
    torque_scale: float,
    p_OCenter: np.ndarray | None = None,
) -> np.ndarray:
    """`(L, 6)` wrenches w_L (module docstring) holding `weight` with the object at each
    orientation `R_WOs (L, 3, 3)` (world z up), torques about `p_OCenter` (default O's
    origin) divided by `torque_scale` [m]."""
    R = np.asarray(R_WOs, dtype=float).reshape(-1, 3, 3)
    d_O = -R[:, 2, :]  # world -z in O: R_WO^T (0, 0, -1)
    f = -weight.mass * GRAVITY * d_O
    center = np.zeros(3) if p_OCenter is None else np.asarray(p_OCenter, dtype=float)
    tau = np.cross(weight.p_OCom - center, f) / torque_scale
    return np.concatenate([f, tau], axis=1)
