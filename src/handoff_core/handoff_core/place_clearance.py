"""Can the receiver set the object down with this grasp? Its hand above the table there.

After the handoff the receiver places the object at the scene's final pose X_WO_final,
or at any pose equivalent to it under the object's symmetries (`object_symmetry`: a
cube may land on any face), and opens its hand. A receiving grasp with a finger under
the object cannot: the finger would be inside the table (PLACE_FAILED, "its fingers are
under the object", the most frequent late failure of the evaluation's small box and
small cylinder). The planner knows this before any arm moves.

With the object resting on the table at an orientation R_WO (world z up), the table top
is the plane n_O . p_O = h in O, with n_O = R_WO^T e_z (up, in O) and h = min over
the mesh vertices v of n_O . v (the lowest vertex touches the table). A gripper posture
is placeable at that orientation when every one of its surface samples p_O satisfies
n_O . p_O >= h + margin; a grasp is placeable when some equivalent orientation takes
both its closed posture and its opened one (the release: `GripperModel.more_open` of
the closed and the pre-grasp posture).

`place_planes` lists the distinct planes (P, 4) = [n_O, h] of the equivalent final
orientations (for a round object, which rests on any point of its surface, the
`object_symmetry.round_directions` as n_O); `placeable` tests batches of samples
against them. It is a necessary condition of the executive's release check
(`execution.choice.release_height`, which also asks for the receiver arm's IK there and
sweeps the opening fingers), cheap enough for the annealing's feasibility test.
"""

from __future__ import annotations

import numpy as np

from handoff_core.object_symmetry import is_round, round_directions, symmetries
from handoff_core.objects import GraspObject

PLANE_DECIMALS = 9
"""Planes whose [n_O, h] agree to this many decimals are one plane."""


def place_planes(obj: GraspObject, R_WO_final: np.ndarray) -> np.ndarray:
    """`(P, 4)` distinct table planes [n_O, h] in O of `obj` resting at `R_WO_final` (3, 3)
    or at any orientation equivalent to it under the object's symmetries (a round
    object: resting with any of the `round_directions` up)."""
    R = np.asarray(R_WO_final, dtype=float)[:3, :3]
    V = np.asarray(obj.vertices, dtype=float)
    if is_round(obj):
        ups = round_directions()
    else:  # world up in O at each orientation R S
        ups = np.array([(R @ S).T[:, 2] for S in symmetries(obj)])
    planes = [np.concatenate([n_O, [float(np.min(V @ n_O))]]) for n_O in ups]
    return np.unique(np.round(np.array(planes), PLANE_DECIMALS), axis=0)


def placeable(p_O: np.ndarray, planes: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """`(B,)` bool: some plane has every sample of row b of `p_O (B, ns, 3)` at least
    `margin` [m] above it (one plane for all the samples of a row)."""
    heights = p_O @ planes[:, :3].T - planes[:, 3]  # (B, ns, P)
    return np.any(heights.min(axis=1) >= margin, axis=1)


def placeable_postures(p_Os: list[np.ndarray], planes: np.ndarray, margin: float = 0.0) -> bool:
    """Whether one plane has every sample of every posture `p_Os[k] (ns_k, 3)` above it
    (the closed grasp and its release, which happen at the same place)."""
    return bool(placeable(np.concatenate(p_Os)[None], planes, margin)[0])
