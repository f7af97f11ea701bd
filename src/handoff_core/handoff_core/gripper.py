"""The gripper model: a description file (`config/grippers/*.yaml`) with fast kinematics.

`load_gripper` reads a description (`gripper_description.py`) and builds a
`GripperModel`: the description's fields plus batched finger forward kinematics
(`gripper_kinematics.py`: link poses, virtual contacts of §3.2.1, surface samples
for N configurations at once), eigengrasp postures (§3.5) and the geometry of its
primitives (`gripper_geometry.py`: signed distance, hull vertices). The palm frame
G: origin at the centre of the palm surface, +z out of the palm along the approach,
+x from the thumb side towards the opposing fingers. Lengths in metres, angles in
radians.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from handoff_core.errors import GripperError
from handoff_core.gripper_description import GripperDescription, read_gripper_description
from handoff_core.gripper_geometry import Primitives
from handoff_core.gripper_kinematics import KinematicsTables


@dataclass(eq=False)
class GripperModel(GripperDescription):
    """A gripper description with its batched kinematics and geometry (palm frame G [m, rad]).

    Build it with `load_gripper` (or `from_description`). Equality is identity, so a
    model can key caches (`hull.gripper_hull`).
    """

    _k: KinematicsTables = field(init=False, repr=False)
    primitives: Primitives = field(init=False, repr=False)

    def __post_init__(self) -> None:
        link_names = self.link_names
        contact_link = np.array([link_names.index(lk) for lk in self.contact_links], dtype=np.intp)
        self._k = KinematicsTables(
            self.links,
            self.joints,
            self.shapes,
            contact_link,
            self.p_LC,
            self.n_LC,
            self.shape_sample_spacing,
        )
        self.primitives = Primitives(self.shapes, link_names)

    @classmethod
    def from_description(cls, description: GripperDescription) -> GripperModel:
        """The model of a parsed description (its fields are shared, not copied)."""
        return cls(**{f.name: getattr(description, f.name) for f in fields(GripperDescription)})

    @property
    def palm_link(self) -> str:
        """Name of the palm link, whose frame is G."""
        return self.links[0].name

    @property
    def link_names(self) -> list[str]:
        """All link names, palm first, in the order of `link_poses`."""
        return [link.name for link in self.links]

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_contacts(self) -> int:
        return len(self.contact_names)

    @property
    def reach(self) -> float:
        """How wide an object the gripper can take [m]: the largest distance between the two
        virtual contacts of an opposition pair (eq 3.5) in the open posture q_open."""
        p, _ = self.virtual_contacts(self.q_open)
        a, b = self.opposition_pairs[:, 0], self.opposition_pairs[:, 1]
        return float(np.linalg.norm(p[a] - p[b], axis=1).max())

    def curled(self, q: np.ndarray, angle: float) -> np.ndarray:
        """The posture q (nj,) with every under-actuated finger's distal joint `angle`
        [rad] further towards its closing direction, within its limits; other joints as
        they are. Where such a finger ends when the object it holds gives way: its
        proximal phalanx stays blocked and the distal one closes on (`Underactuation`)."""
        out = np.array(q, dtype=float)
        ua = self.underactuation
        for f, d in enumerate(ua.distal):
            if d >= 0 and ua.adaptive[f]:
                out[d] = np.clip(
                    out[d] + ua.direction[f] * angle, self.joint_lower[d], self.joint_upper[d]
                )
        return out

    def more_open(self, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
        """Per finger joint, the more open of two postures [rad or m].

        A joint opens towards the limit its q_open lies nearer: the KG-3's towards its
        lower limit (-q, open at 0), the Franka hand's towards its upper one (+q, open
        at 0.04 m); there the more open is the minimum or the maximum. A joint whose
        q_open is mid-range takes the value nearer q_open. "No joint closes further"
        is taken this way, never as a bare minimum.
        """
        q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
        sense = np.sign(self.q_open - 0.5 * (self.joint_lower + self.joint_upper))
        nearer_a = np.abs(q_a - self.q_open) <= np.abs(q_b - self.q_open)
        return np.where(
            sense < 0,
            np.minimum(q_a, q_b),
            np.where(sense > 0, np.maximum(q_a, q_b), np.where(nearer_a, q_a, q_b)),
        )

    def joint_positions(self, amplitudes: np.ndarray) -> np.ndarray:
        """Eigengrasp amplitudes `(N, ne)` or `(ne,)` in [0, 1] to joint positions [rad] (§3.5).

        q = clip(q_open + a @ eigengrasps, lower, upper).
        """
        a = np.asarray(amplitudes, dtype=float)
        q = self.q_open + a @ self.eigengrasps
        return np.clip(q, self.joint_lower, self.joint_upper)

    def link_poses(self, q: np.ndarray) -> np.ndarray:
        """Link poses X_GL: q `(N, nj)` -> `(N, n_links, 4, 4)`; q `(nj,)` -> `(n_links, 4, 4)`."""
        q2, single = self._batch(q)
        n = q2.shape[0]
        flat = self._k.monomials(q2) @ self._k.W_pose  # (N, nl*12)
        X = np.zeros((n, len(self.links), 4, 4))
        X[:, :, :3, :] = flat.reshape(n, len(self.links), 3, 4)
        X[:, :, 3, 3] = 1.0
        return X[0] if single else X

    def virtual_contacts(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Virtual contact points and unit normals in G (§3.2.1).

        q `(N, nj)` [rad] -> `p_GC (N, nc, 3)` [m], `n_GC (N, nc, 3)`; normals point out of the
        finger pad (towards the object). q `(nj,)` gives `(nc, 3)` arrays.
        """
        q2, single = self._batch(q)
        out = (self._k.monomials(q2, self._k.contact_cols) @ self._k.W_contact).reshape(
            q2.shape[0], 2, -1, 3
        )
        p, nrm = out[:, 0], out[:, 1]
        return (p[0], nrm[0]) if single else (p, nrm)

    def surface_points(self, q: np.ndarray) -> np.ndarray:
        """Collision samples on the surfaces of the palm and all links: `(N, ns, 3)` in G [m]."""
        q2, single = self._batch(q)
        p = (self._k.monomials(q2) @ self._k.W_surface).reshape(q2.shape[0], -1, 3)
        return p[0] if single else p

    def link_surface_points(self, q: np.ndarray, link: str) -> np.ndarray:
        """Surface samples of one link: `(N, m, 3)` in G [m] (q `(nj,)` -> `(m, 3)`)."""
        try:
            i = self.link_names.index(link)
        except ValueError:
            raise GripperError(
                f"{self.source}: unknown link {link!r}; links are {self.link_names}"
            ) from None
        q2, single = self._batch(q)
        lo, hi = self._k.surface_slices[i]
        p = (self._k.monomials(q2) @ self._k.W_surface[:, 3 * lo : 3 * hi]).reshape(
            q2.shape[0], -1, 3
        )
        return p[0] if single else p

    @property
    def surface_point_links(self) -> np.ndarray:
        """Index into `link_names` of each surface sample, `(ns,)`."""
        return self._k.surface_link

    def shape_poses(self, q: np.ndarray) -> np.ndarray:
        """X_GS of every shape for one configuration q `(nj,)` -> `(n_shapes, 4, 4)`."""
        X_GL = self.link_poses(np.asarray(q, dtype=float).reshape(-1))
        return X_GL[self.primitives.shape_link] @ self.primitives.X_LS

    def placed_shape_poses(self, X_OG: np.ndarray, q: np.ndarray) -> np.ndarray:
        """X_OS of every shape of B grippers: `X_OG (B, 4, 4)`, `q (B, nj)` -> `(B, S, 4, 4)`."""
        X_GL = self.link_poses(np.asarray(q, dtype=float).reshape(X_OG.shape[0], -1))
        return X_OG[:, None] @ X_GL[:, self.primitives.shape_link] @ self.primitives.X_LS

    def signed_distance(self, q: np.ndarray, p_GQ: np.ndarray) -> np.ndarray:
        """Signed distance [m] of points p_GQ `(M, 3)` to the gripper at q `(nj,)`; < 0 inside.

        Exact for the union of the box/cylinder primitives (minimum over shapes).
        """
        return self.primitives.signed_distance(self.shape_poses(q), p_GQ)

    def convex_hull_points(self, q: np.ndarray) -> np.ndarray:
        """Vertices of all primitives (cylinders as 16-gon rims) in G at q `(nj,)`: `(K, 3)` [m]."""
        return self.primitives.hull_points(self.shape_poses(q))

    def _batch(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.n_joints or q.ndim not in (1, 2):
            raise GripperError(
                f"{self.name}: expected joint positions of shape (N, {self.n_joints}) or "
                f"({self.n_joints},), got {q.shape}"
            )
        return (q[None, :], True) if q.ndim == 1 else (q, False)


def load_gripper(path: str | Path) -> GripperModel:
    """Load and validate a gripper description file (see `config/grippers/kg3.yaml`).

    Raises GripperError naming the file and the offending field.
    """
    return GripperModel.from_description(read_gripper_description(path))


@functools.lru_cache(maxsize=32)
def _reach(path: Path) -> tuple[str, float]:
    gripper = load_gripper(path)
    return gripper.name, gripper.reach


def reaches_of(grippers: Mapping[str, str | Path]) -> dict[str, float]:
    """`GripperModel.reach` [m] of gripper description files by label ("<label> <name>"
    -> reach), for `objects.check_reach`; each file is read once per process."""
    out = {}
    for label, path in grippers.items():
        name, reach = _reach(Path(path).resolve())
        out[f"{label} {name}"] = reach
    return out
