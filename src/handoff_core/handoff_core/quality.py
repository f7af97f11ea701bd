"""One dimensionless quality scale for hander and receiver grasps (thesis §3.2.3, §3.3.2, §3.4).

Eq 3.9 (Q_r) and eq 3.10 (Q_p) combine these qualities in `ranking.py`.

The thesis sums the GWS epsilon and volume of a grasp (§3.2.3) and averages
the hander's quality q_h with the mean receiver quality Q_r (eq 3.10). Raw
epsilon (Ferrari-Canny L1, a wrench length) and raw volume (a 6-D volume of
the wrench space) differ by orders of magnitude, so their plain sum is
dominated by epsilon and q_h, Q_r are only commensurate by accident. Here
every grasp quality is put on one scale:

    q = clip(0.5 (epsilon / epsilon_ref + volume / volume_ref), 0, 1)

with (epsilon_ref, volume_ref) the GWS of an ideal reference grasp computed
once per (mu, cone_edges): six frictional point contacts at the vertices of a
regular octahedron on a unit sphere (normals through the centre), torque
scale 1 = the sphere radius, i.e. the torque scale the planners use for any
object (its characteristic length). Six contacts is the most the three-finger,
two-phalanx grippers make (one per link) and the octahedron spreads them
evenly in every direction, so the reference is about the best a grasp can be:
q = 1 for that grasp, q = 0 for a grasp without force closure (epsilon = 0,
volume 0). Grasps on flat faces with lever arms larger than the torque scale
can exceed the reference in one term; the clip keeps q in [0, 1]. Since the
GWS wrenches are force / (force sum) and torque / (torque scale x force sum),
epsilon, volume and hence q are dimensionless and independent of the
gripper and of the object's size.

Pair quality (§3.3.2): the thesis adds a constant H, larger than any cost, to
the final cost C_f of a pair whose convex hulls intersect. In quality terms
the pair quality is q_r,i = q - H_q [hulls intersect] with H_q >= 1 > any q,
so every intersecting pair ranks below every non-intersecting one while the
intersecting ones keep their order.
"""

from __future__ import annotations

import functools

import numpy as np

from handoff_core.errors import PlanningError
from handoff_core.gws import GwsParams, GwsQuality, grasp_quality

HULL_PENALTY = 1.0
"""H_q of §3.3.2 in quality units: subtracted from the pair quality when hulls intersect."""


def octahedron_contacts() -> tuple[np.ndarray, np.ndarray]:
    """The reference grasp: `p (6, 3)` at +-x, +-y, +-z of a unit sphere and inward normals."""
    p = np.vstack([np.eye(3), -np.eye(3)])
    return p, -p


@functools.lru_cache(maxsize=32)
def _reference(mu: float, cone_edges: int) -> GwsQuality:
    p, n = octahedron_contacts()
    ref = grasp_quality(p, n, GwsParams(mu=mu, cone_edges=cone_edges), 1.0)
    if not (ref.epsilon > 0 and ref.volume > 0):
        raise PlanningError(
            f"the ideal reference grasp has no force closure for mu={mu}, "
            f"cone_edges={cone_edges}: use mu > 0"
        )
    return ref


def quality_reference(params: GwsParams) -> GwsQuality:
    """(epsilon_ref, volume_ref) of the octahedral reference grasp for `params.mu`, `cone_edges`.

    Computed once per (mu, cone_edges); `params.torque_scale` is ignored (the
    reference uses its own radius, 1). Raises PlanningError when mu gives the
    reference no force closure (mu = 0: frictionless contacts through the
    centre resist no torque).
    """
    return _reference(float(params.mu), int(params.cone_edges))


def normalized_quality(
    epsilon: float | np.ndarray, volume: float | np.ndarray, params: GwsParams
) -> float | np.ndarray:
    """q = clip(0.5 (epsilon / epsilon_ref + volume / volume_ref), 0, 1), dimensionless.

    `epsilon`, `volume` scalars or arrays (broadcast) from `gws.grasp_quality`
    with the same mu and cone_edges as `params`. NaN inputs count as 0.
    """
    ref = quality_reference(params)
    e = np.nan_to_num(np.asarray(epsilon, dtype=float), nan=0.0)
    v = np.nan_to_num(np.asarray(volume, dtype=float), nan=0.0)
    q = np.clip(0.5 * (e / ref.epsilon + v / ref.volume), 0.0, 1.0)
    return float(q) if q.ndim == 0 else q


def receiver_pair_quality(
    q: float | np.ndarray,
    hulls_intersect: bool | np.ndarray,
    hull_penalty: float = HULL_PENALTY,
) -> float | np.ndarray:
    """§3.3.2 in quality terms: q_r,i = q - H_q if the grippers' hulls intersect, else q.

    `q` on the scale of `normalized_quality` ([0, 1]); `hull_penalty` H_q >= 1
    so an intersecting pair never outranks a non-intersecting one.
    """
    if not hull_penalty >= 1.0:
        raise PlanningError(f"hull_penalty must be >= 1 (above any quality), got {hull_penalty}")
    out = np.asarray(q, dtype=float) - hull_penalty * np.asarray(hulls_intersect, dtype=float)
    return float(out) if out.ndim == 0 else out
