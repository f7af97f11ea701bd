"""Batched forward kinematics of a gripper's finger tree as constant tables.

A revolute joint transform is affine in (1, sin q, cos q): X_PC(q) = C0 + sin(q) C1 +
cos(q) C2 with constant 4x4 C_k (Rodrigues' formula, R = I + sin q K + (1 - cos q) K^2);
a prismatic one is affine in (1, q): X_PC(q) = C0 + q C3, C3 the translation along
its axis. The pose of a link at depth D is therefore a fixed linear combination of
the monomials (at most 3^D) built from the (1, sin, cos, q) of the joints on its
chain. All constants (link
poses, virtual contact points and normals, surface samples) are folded into small
matrices at load time, so a batch evaluation is one outer product and one BLAS matrix
product. This is thesis §3.2.1's "virtual contact points" machinery (Ciocarlie et al.)
evaluated for N grasps at once. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import numpy as np

from handoff_core.gripper_description import JointSpec, LinkSpec, Shape
from handoff_core.primitive_samples import primitive_surface_samples


def _skew(a: np.ndarray) -> np.ndarray:
    """The cross-product matrix [a]_x of a 3-vector."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class KinematicsTables:
    """Constant tables of the monomial forward kinematics (see the module docstring).

    The table U of one configuration is [1, sin q_0 .. sin q_{nj-1}, cos q_0 .. cos q_{nj-1},
    q_0 .. q_{nj-1}] (the last block for prismatic joints).
    A monomial is a product of D entries of U (index 0 pads shallow chains); every link
    pose, contact and surface sample is a constant linear map of the unique monomials.
    """

    def __init__(
        self,
        links: list[LinkSpec],
        joints: list[JointSpec],
        shapes: list[Shape],
        contact_link: np.ndarray,
        p_LC: np.ndarray,
        n_LC: np.ndarray,
        spacing: list[float],
    ) -> None:
        nj, nl = len(joints), len(links)
        self.nj = nj
        link_index = {link.name: i for i, link in enumerate(links)}
        chains = []
        for link in links:
            chain, j = [], link.parent_joint
            while j is not None:
                chain.append(j)
                j = links[link_index[joints[j].parent]].parent_joint
            chains.append(chain[::-1])
        depth = max(1, max(len(c) for c in chains))

        # Factors of joint j as (U column, matrix): 1 (column 0), sin (1 + j), cos
        # (1 + nj + j) for a revolute joint; 1 and q (1 + 2 nj + j) for a prismatic one.
        factors: list[list[tuple[int, np.ndarray]]] = []
        for j, jt in enumerate(joints):
            if jt.kind == "prismatic":
                slide = np.zeros((4, 4))
                slide[:3, 3] = jt.axis
                factors.append([(0, jt.X_PJ), (1 + 2 * nj + j, jt.X_PJ @ slide)])
                continue
            K = _skew(jt.axis)
            E = np.zeros((3, 4, 4))
            E[0, :3, :3] = np.eye(3) + K @ K
            E[0, 3, 3] = 1.0
            E[1, :3, :3] = K
            E[2, :3, :3] = -K @ K
            columns = (0, 1 + j, 1 + nj + j)
            factors.append([(columns[m], jt.X_PJ @ E[m]) for m in range(3)])
        mono: dict[tuple[int, ...], int] = {}
        terms: list[list[tuple[int, np.ndarray]]] = []
        for chain in chains:
            acc: list[tuple[tuple[int, ...], np.ndarray]] = [((), np.eye(4))]
            for j in chain:
                acc = [((*key, col), X @ F) for key, X in acc for col, F in factors[j]]
            link_terms = []
            for key, X in acc:
                cols = tuple(sorted(c for c in key if c)) or (0,)
                cols = cols + (0,) * (depth - len(cols))
                link_terms.append((mono.setdefault(cols, len(mono)), X))
            terms.append(link_terms)
        self.mono_cols = np.array(sorted(mono, key=mono.get), dtype=np.intp).reshape(-1, depth)
        nmono = len(mono)
        coef = np.zeros((nl, nmono, 4, 4))  # X_GL = sum_k monomial_k * coef[l, k]
        for i, link_terms in enumerate(terms):
            for k, X in link_terms:
                coef[i, k] += X
        self.W_pose = coef[:, :, :3, :].transpose(1, 0, 2, 3).reshape(nmono, nl * 12)

        # Contacts: [p_GC (nc*3) | n_GC (nc*3)] columns, only the monomials they need.
        nc = len(contact_link)
        hom = np.c_[p_LC, np.ones(nc)]
        Wp = np.einsum("ckij,cj->kci", coef[contact_link, :, :3, :], hom)
        Wn = np.einsum("ckij,cj->kci", coef[contact_link, :, :3, :3], n_LC)
        W = np.concatenate([Wp.reshape(nmono, -1), Wn.reshape(nmono, -1)], axis=1)
        keep = np.flatnonzero(np.abs(W).max(axis=1) > 0.0)
        self.contact_cols = self.mono_cols[keep]
        self.W_contact = W[keep]

        # Surface samples, grouped by link so `link_surface_points` is a column slice.
        per_link: list[list[np.ndarray]] = [[] for _ in range(nl)]
        for s, sh in enumerate(shapes):
            P_S = primitive_surface_samples(sh.kind, sh.size, spacing[s], sh.mesh)
            per_link[link_index[sh.link]].append(P_S @ sh.X_LS[:3, :3].T + sh.X_LS[:3, 3])
        blocks = [np.concatenate(b) if b else np.zeros((0, 3)) for b in per_link]
        counts = np.array([len(b) for b in blocks])
        starts = np.r_[0, np.cumsum(counts)]
        self.surface_slices = [(int(starts[i]), int(starts[i + 1])) for i in range(nl)]
        self.surface_link = np.repeat(np.arange(nl), counts).astype(np.intp)
        P = np.concatenate(blocks)
        Ws = np.einsum("pkij,pj->kpi", coef[self.surface_link, :, :3, :], np.c_[P, np.ones(len(P))])
        self.W_surface = Ws.reshape(nmono, -1)
        # The same samples in their link frames, with each link's bounding sphere of them
        # (centre p_LB, radius): the compiled collision tests place a link's samples by its
        # pose X_GL, and skip a link whose sphere is clear of the object and the table.
        self.surface_starts = starts.astype(np.intp)
        self.surface_p_L = P
        self.surface_p_LB = np.zeros((nl, 3))
        self.surface_radius = np.zeros(nl)
        for i, b in enumerate(blocks):
            if len(b):
                self.surface_p_LB[i] = 0.5 * (b.min(axis=0) + b.max(axis=0))
                self.surface_radius[i] = np.linalg.norm(b - self.surface_p_LB[i], axis=1).max()

    def monomials(self, q: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        """Monomials of the (1, sin, cos, q) table for a batch q `(N, nj)`: `(N, n_mono)`."""
        n, nj = q.shape[0], self.nj
        U = np.empty((n, 3 * nj + 1))
        U[:, 0] = 1.0
        np.sin(q, out=U[:, 1 : nj + 1])
        np.cos(q, out=U[:, nj + 1 : 2 * nj + 1])
        U[:, 2 * nj + 1 :] = q
        cols = self.mono_cols if cols is None else cols
        B = U.take(cols[:, 0], axis=1)
        for d in range(1, cols.shape[1]):
            B *= U.take(cols[:, d], axis=1)
        return B
