"""Pre-grasp heuristics of thesis §3.2.1 and §3.3.1 (eqs 3.1-3.8), batched.

Every function takes plain arrays with the batch of N grasps on the first axis
and returns one cost per grasp, shape `(N,)`. Lengths are in metres, angles in
radians. All costs are *minimized* by the annealer, so heuristics the thesis
maximizes (opposition, eq 3.5, and gripper distance, eq 3.7) enter with a
minus sign.

Inputs come from the object's closest-point query and the gripper's virtual
contacts, both expressed in the object frame O:

- `d` `(N, nc)`: signed distance of each virtual contact C to the object
  surface (< 0 inside) [m];
- `n_OC` `(N, nc, 3)`: unit finger-pad normal at C, pointing out of the finger
  (towards the object);
- `n_OS` `(N, nc, 3)`: unit outward object normal at the surface point S
  closest to C;
- `d_sorted` `(N, nc, k)`: distances from C to its k nearest mesh vertices,
  ascending (`GraspObject.nearest_vertex_distances`) [m].
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

import numpy as np

from handoff_core.errors import PlanningError
from handoff_core.transforms import angle_between

DEFAULT_VERTEX_K = 8
"""Nearest vertices per contact in eq 3.4: the 1/(j+1) weights of the 9th and
later vertices sum to far less than the first few, yet cost a sort each."""


def distance_cost(d: np.ndarray) -> np.ndarray:
    """Eq 3.2: c_d = sum_i |d_i| over the nc virtual contacts [m].

    `d` `(N, nc)` are signed contact-to-surface distances; the absolute value
    makes a contact 1 cm inside the object as bad as one 1 cm outside.
    """
    return np.sum(np.abs(np.asarray(d, dtype=float)), axis=-1)


def angle_cost(n_OC: np.ndarray, n_OS: np.ndarray) -> np.ndarray:
    """Eq 3.3: c_a = sum_i angle(n_i, n_s) [rad], with the pad normal flipped.

    The thesis measures the angle between the finger's surface normal and the
    object's surface normal and wants it small when the two surfaces are
    parallel and touching. With `n_OC` pointing out of the pad (towards the
    object) and `n_OS` pointing out of the object, touching parallel surfaces
    have n_OC = -n_OS, so each term is angle(n_OC, -n_OS) in [0, pi]: 0 for a
    pad flat against the surface, pi for a pad facing away from it.

    `n_OC`, `n_OS` `(N, nc, 3)` unit vectors -> `(N,)`.
    """
    n_OC = np.asarray(n_OC, dtype=float)
    n_OS = np.asarray(n_OS, dtype=float)
    return np.sum(angle_between(n_OC, -n_OS), axis=-1)


def vertex_cost(d_sorted: np.ndarray) -> np.ndarray:
    """Eq 3.4: c_v = sum_i sum_j d_ij / (j + 1) [m], over the k nearest vertices.

    `d_sorted` `(N, nc, k)` holds, for each virtual contact i, the distances to
    its k nearest mesh vertices in ascending order (d_ij <= d_i,j+1), j = 0 the
    nearest. The thesis sums over all n vertices of the mesh; here c_v is taken
    over the k nearest only, k a parameter (the last axis of `d_sorted`,
    `DEFAULT_VERTEX_K` by default): the far terms are weighted 1/(j+1) and add
    almost nothing to the ranking of poses, but cost a full sort per contact.
    """
    d_sorted = np.asarray(d_sorted, dtype=float)
    weights = 1.0 / np.arange(1, d_sorted.shape[-1] + 1)
    return np.sum(d_sorted @ weights, axis=-1)


def opposition_cost(n_OS: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Eq 3.5 for P opposition pairs: c_o = -sum_p angle(n_s1, n_s2) [rad].

    `n_OS` `(N, nc, 3)` are the outward object normals closest to each virtual
    contact and `pairs` `(P, 2)` the indices of opposing contacts (e.g.
    thumb/index and thumb/pinkie). Each pair adds minus the angle between the
    two surface normals, so grasping antipodal faces (pi) gives the lowest cost
    -P pi and adjacent faces (pi/2) a higher one. Zero pairs give 0.
    """
    n_OS = np.asarray(n_OS, dtype=float)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n_OS.shape[-2]):
        raise PlanningError(
            f"opposition pair indices must be in [0, {n_OS.shape[-2]}), got {pairs.tolist()}"
        )
    angles = angle_between(n_OS[..., pairs[:, 0], :], n_OS[..., pairs[:, 1], :])
    return -np.sum(angles, axis=-1)


def gripper_distance_cost(p_OC_hander: np.ndarray, p_OC_receiver: np.ndarray) -> np.ndarray:
    """Eq 3.7 with a minus sign: -sum_i sum_j |p_OCh_i - p_OCr_j| [m].

    The thesis *maximizes* the sum of distances between all virtual contacts of
    the hander (nh) and the receiver (nr) grippers; since every cost here is
    minimized, the sum enters negated. `p_OC_hander` is `(nh, 3)` (one hander
    grasp shared by the batch) or `(N, nh, 3)`; `p_OC_receiver` `(N, nr, 3)`.
    """
    p_h = np.asarray(p_OC_hander, dtype=float)
    p_r = np.asarray(p_OC_receiver, dtype=float)
    if p_h.ndim == 2:
        p_h = p_h[None]
    diff = p_h[:, :, None, :] - p_r[:, None, :, :]
    return -np.sum(np.linalg.norm(diff, axis=-1), axis=(-2, -1))


def gripper_angle_cost(
    g_hander: np.ndarray, g_receiver: np.ndarray, target_angle: float
) -> np.ndarray:
    """Eq 3.8: c_ag = |angle(g_h, g_r) - G| [rad], G the `target_angle`.

    `g_hander` `(3,)` or `(N, 3)` and `g_receiver` `(N, 3)` are the grippers'
    approach axes (palm +z, the third column of R_OG); `target_angle` G [rad]
    is the desired angle between them, in [0, pi] (pi: grippers facing each
    other). (The thesis' G is this angle, not the palm frame G.)
    """
    g_h = np.asarray(g_hander, dtype=float)
    g_r = np.asarray(g_receiver, dtype=float)
    return np.abs(angle_between(np.broadcast_to(g_h, g_r.shape), g_r) - target_angle)


@dataclass(frozen=True)
class HeuristicWeights:
    """Weights of eqs 3.1 and 3.6; each makes its term dimensionless.

    The thesis gives no values. The defaults put one "unit of badness" on
    comparable mistakes so no term swamps the others:

    - `k_d` = 100 /m: a contact 1 cm off the surface costs 1;
    - `k_a` = 1 /rad: a pad tilted ~57 deg from the surface costs 1;
    - `k_c` = 15 /m: a secondary preference. On the 99 x 71 x 57 mm box of
      Table 5.1 (8 corner vertices, k = 8), moving a contact from mid-face to
      a corner lowers c_v by 3.2 cm, i.e. 0.5 per contact, as much as 5 mm of
      distance: it picks among close-fitting grasps but cannot pull the
      fingers off the surface. Not so on the 225 mm large box: c_v grows with
      the object, and of the 38 that eq 3.1 gives a top-down grasp across its
      width that closes with all six pads on the sides (epsilon 0.12), c_v
      makes 30, against the annealer's 25-30 for the states it settles on, whose
      closing mostly lacks force closure (k_c = 3 /m did not change its executed
      handoffs: 0 of 36 either way, stop 34's closing note);
    - `k_o` = 1 /rad: antipodal (pi) vs adjacent (pi/2) faces differ by 1.6
      per pair, about the cost of 1.5 cm of distance;
    - `k_dg` = 2 /m: a 3 x 3 contact pair set moved 5 cm apart gains ~0.9;
    - `k_ag` = 1 /rad: like `k_a`.
    """

    k_d: float = 100.0  # [1/m]
    k_a: float = 1.0  # [1/rad]
    k_c: float = 15.0  # [1/m]
    k_o: float = 1.0  # [1/rad]
    k_dg: float = 2.0  # [1/m]
    k_ag: float = 1.0  # [1/rad]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            is_number = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if not (is_number and math.isfinite(value) and value >= 0):
                raise PlanningError(
                    f"heuristic weight {f.name} must be a finite number >= 0, got {value!r}"
                )


def hander_cost(
    d: np.ndarray,
    n_OC: np.ndarray,
    n_OS: np.ndarray,
    d_sorted: np.ndarray | None,
    pairs: np.ndarray,
    weights: HeuristicWeights,
) -> np.ndarray:
    """Eq 3.1: C_h = k_d c_d + k_a c_a + k_c c_v + k_o c_o, `(N,)` dimensionless.

    Arguments as in `distance_cost`, `angle_cost`, `vertex_cost` and
    `opposition_cost`; `d_sorted` may be None only when `weights.k_c` is 0.
    """
    cost = weights.k_d * distance_cost(d) + weights.k_a * angle_cost(n_OC, n_OS)
    if weights.k_c > 0:
        if d_sorted is None:
            raise PlanningError("d_sorted (nearest vertex distances) is required when k_c > 0")
        cost = cost + weights.k_c * vertex_cost(d_sorted)
    if weights.k_o > 0:
        cost = cost + weights.k_o * opposition_cost(n_OS, pairs)
    return cost


def receiver_cost(
    c_h: np.ndarray,
    p_OC_hander: np.ndarray,
    p_OC_receiver: np.ndarray,
    g_hander: np.ndarray,
    g_receiver: np.ndarray,
    target_angle: float,
    weights: HeuristicWeights,
) -> np.ndarray:
    """Eq 3.6: C_r = C_h + k_dg c_dg + k_ag c_ag, `(N,)` dimensionless.

    `c_h` `(N,)` is eq 3.1 (`hander_cost`) of the receiver's own contacts, whose
    points are `p_OC_receiver`; see `gripper_distance_cost` (eq 3.7, enters negated)
    and `gripper_angle_cost` (eq 3.8) for the other arguments.
    """
    cost = c_h
    if weights.k_dg > 0:
        cost = cost + weights.k_dg * gripper_distance_cost(p_OC_hander, p_OC_receiver)
    if weights.k_ag > 0:
        cost = cost + weights.k_ag * gripper_angle_cost(g_hander, g_receiver, target_angle)
    return cost
