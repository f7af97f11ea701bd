"""Antipodal starting states for the annealer: a gripper's opposition pairs placed across
the object (`GripperDescription.antipodal_seeds`).

A parallel jaw holds a box only when its two pads straddle it: the jaw opened between the
box's width and its stroke, the palm centred within a few millimetres. That basin is so
thin in the annealing state space that VFSR (eqs 3.11-3.13) seldom enters it, and settles
on corner grasps across an edge (pads on perpendicular faces, no force closure) that eq 3.1
ranks far worse (on the small box: 6.1-6.9 against 2.5 for the straddle). So some chains
start from straddles instead of random states:

1. surface points p1 with outward normals n1 are sampled; a ray from p1 into the object
   along -n1 leaves it at p2 (the object's mesh, `ray_kernels.first_hits`); a pair whose exit
   normal n2 opposes n1 within `MAX_OPPOSITION_ANGLE`, and whose width |p2 - p1| some
   opening of the gripper spans, is antipodal;
2. for opposition pair (i, j) of the gripper's virtual contacts (eq 3.5) the eigengrasp
   amplitude is the one whose contacts lie `CLEARANCE` wider than the object there, and
   the palm pose X_OG maps the contacts' segment onto p1 -> p2 (midpoints together), with
   a random roll about that axis;
3. the feasible ones (the cost model's collision test) are ranked by their cost (eq 3.1)
   and the best ones pairwise farther apart than `grasp_search.DISTINCT_RADIUS`
   (normalized state distance: the same pre-grasp for the search) returned as states
   (`GraspStateSpace.from_grasps`).

Everything is drawn from the given generator, so a seed gives the same states. Frames: O
object, G palm. Lengths in metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from handoff_core.annealing import near_states
from handoff_core.cost_models import HanderCostModel
from handoff_core.grasp_search import DISTINCT_RADIUS
from handoff_core.ray_kernels import first_hits, triangle_arrays
from handoff_core.transforms import rotvec_to_matrix

MAX_OPPOSITION_ANGLE = np.radians(20.0)
"""Largest angle [rad] between n1 and -n2 of an antipodal surface pair."""
CLEARANCE = 0.002
"""How much wider [m] than the object the opposing contacts start (each side: half)."""
CANDIDATES = 256
"""Surface points tried per call."""
ROLLS = 4
"""Random rolls about the pair's axis tried per antipodal pair."""
STREAM = 0x5EED
"""Second entropy word of the seeds' generator (`initial_states`: seeded with the run's
seed), so their draws are not the annealer's own stream."""
SHARE = 4
"""One chain in SHARE starts from an antipodal state."""


def initial_states(
    cost: HanderCostModel, n_chains: int, seed: int, restart: bool = False
) -> np.ndarray | None:
    """The annealer's `initial` states of a run with `n_chains` chains and `seed` (a
    `restart` of `grasp_search.search_until_k`, or a first run): up to n_chains / SHARE
    antipodal states when the gripper's description asks for them in such a run
    (`antipodal_seeds`, `antipodal_restarts`), else (or when none is found) None."""
    gripper = cost.gripper
    if not (gripper.antipodal_restarts if restart else gripper.antipodal_seeds):
        return None
    states = antipodal_states(
        cost, max(n_chains // SHARE, 1), np.random.default_rng([seed, STREAM])
    )
    return states if states.shape[0] else None


def antipodal_states(cost: HanderCostModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """Up to `n` feasible annealing states `(m, D)` (m <= n), best eq 3.1 cost first."""
    gripper, space, obj = cost.gripper, cost.space, cost.obj
    if n < 1 or gripper.opposition_pairs.size == 0 or space.n_eigengrasps < 1:
        return np.empty((0, space.dimension))
    p1, p2 = _antipodal_surface_pairs(obj.mesh, rng)
    if p1.shape[0] == 0:
        return np.empty((0, space.dimension))
    amplitudes = np.linspace(0.0, 1.0, 41)
    a_grid = np.repeat(amplitudes[:, None], space.n_eigengrasps, axis=1)
    p_GC, _ = gripper.virtual_contacts(gripper.joint_positions(a_grid))  # (41, nc, 3)
    width_O = np.linalg.norm(p2 - p1, axis=1)
    u_O = (p2 - p1) / width_O[:, None]
    m_O = 0.5 * (p1 + p2)
    poses, amps = [], []
    for i, j in gripper.opposition_pairs:
        seg = p_GC[:, j] - p_GC[:, i]
        width_G = np.linalg.norm(seg, axis=1)
        # per surface pair k, the most closed amplitude g whose contacts span it
        spans = width_G[None, :] >= (width_O + CLEARANCE)[:, None]  # (m, 41)
        k = np.flatnonzero(spans.any(axis=1))
        if k.size == 0:
            continue
        g = np.argmin(np.where(spans[k], width_G[None, :], np.inf), axis=1)
        u_G = seg[g] / width_G[g][:, None]
        m_G = 0.5 * (p_GC[g, i] + p_GC[g, j])
        R_align = _rotations_between(u_G, u_O[k])  # (f, 3, 3)
        rolls = rng.uniform(-np.pi, np.pi, (k.size, ROLLS))  # the loop's draws, in order
        R = rotvec_to_matrix(rolls[..., None] * u_O[k][:, None, :]) @ R_align[:, None]
        X = np.broadcast_to(np.eye(4), (k.size, ROLLS, 4, 4)).copy()
        X[..., :3, :3] = R
        X[..., :3, 3] = m_O[k][:, None, :] - np.einsum("frij,fj->fri", R, m_G)
        poses.append(X.reshape(-1, 4, 4))
        amps.append(np.repeat(a_grid[g], ROLLS, axis=0))
    if not poses:
        return np.empty((0, space.dimension))
    states = space.from_grasps(np.concatenate(poses), np.concatenate(amps))
    costs = np.where(cost.feasible(states), cost(states), np.inf)
    chosen: list[int] = []  # best first, pairwise farther apart than DISTINCT_RADIUS
    # Costs equal to 1e-9 (a symmetric object's many equal straddles) keep the order they
    # were generated in, so both cost backends (`cost_models`) pick the same seeds.
    for b in np.argsort(np.round(costs, 9), kind="stable"):
        if len(chosen) == n or not np.isfinite(costs[b]):
            break
        if (
            not chosen
            or not near_states(states[b], states[chosen], DISTINCT_RADIUS, space.periodic)[0]
        ):
            chosen.append(int(b))
    return states[chosen]


def _antipodal_surface_pairs(
    mesh: trimesh.Trimesh, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2) `(m, 3)` each: surface points and where a ray from each into the object
    along its inward normal leaves it, for the pairs whose normals oppose."""
    areas = mesh.area_faces
    faces = rng.choice(len(areas), CANDIDATES, p=areas / areas.sum())
    tri = mesh.triangles[faces]
    r = rng.random((CANDIDATES, 2))
    flip = r.sum(axis=1) > 1.0
    r[flip] = 1.0 - r[flip]
    p1 = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
    n1 = mesh.face_normals[faces]
    origins = p1 - 1e-6 * n1
    best, face = first_hits(origins, -n1, *triangle_arrays(mesh.triangles), 1e-5)
    hit = np.isfinite(best)  # the first surface the ray leaves through
    exit_point = np.where(hit[:, None], origins - best[:, None] * n1, np.nan)
    exit_normal = np.where(hit[:, None], mesh.face_normals[np.maximum(face, 0)], 0.0)
    ok = hit & (np.einsum("ij,ij->i", n1, -exit_normal) >= np.cos(MAX_OPPOSITION_ANGLE))
    return p1[ok], exit_point[ok]


def _rotations_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations `(n, 3, 3)` taking unit vectors a `(n, 3)` onto b `(n, 3)`
    (opposite vectors: a half turn about an axis normal to a)."""
    v = np.cross(a, b)
    c = np.einsum("ij,ij->i", a, b)
    s = np.linalg.norm(v, axis=1)
    turned = s >= 1e-12
    rotvec = np.zeros_like(a)
    rotvec[turned] = (np.arctan2(s, c)[turned] / s[turned])[:, None] * v[turned]
    for n in np.flatnonzero(~turned & (c < 0)):
        axis = np.cross(a[n], [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a[n], [0.0, 1.0, 0.0])
        rotvec[n] = np.pi * axis / np.linalg.norm(axis)
    return rotvec_to_matrix(rotvec)
