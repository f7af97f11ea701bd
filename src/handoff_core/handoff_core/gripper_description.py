"""Gripper description files (`config/grippers/*.yaml`): parsed and validated, nothing computed.

A description names a fixed palm (whose frame IS the palm frame G: origin at the
centre of the palm surface, +z out of the palm along the approach, +x from the thumb
side towards the opposing fingers) and fingers made of revolute or prismatic joints;
every link carries box/cylinder primitives (and, from a URDF, meshes). A description
either lists all of this itself (`config/grippers/kg3.yaml`) or names a URDF and says
which of its links and joints make the gripper (`gripper_urdf.py`: the virtual contacts
are then generated from the pad links' geometry). It also gives the virtual contacts (§3.2.1), the
opposition pairs (eq 3.5), the open posture and the eigengrasps (§3.5), the
under-actuated closing behaviour and physical figures. `read_gripper_description`
raises GripperError naming the file and the offending field; `gripper.load_gripper`
turns the description into a `GripperModel` with fast kinematics. Lengths in metres,
angles in radians, masses in kg, forces in N.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from handoff_core.description_fields import FieldReader, read_yaml_mapping
from handoff_core.errors import GripperError

SHAPE_KINDS = ("box", "cylinder")
"""Primitive kinds a description file may type in."""
JOINT_KINDS = ("revolute", "prismatic")


@dataclass(frozen=True)
class Finger:
    """A finger: its joints (indices into `GripperModel.joint_names`) and links, base to tip."""

    name: str
    joint_indices: list[int]
    link_names: list[str]


@dataclass(frozen=True)
class Shape:
    """A collision/visual primitive rigidly attached to a link.

    `size` is `(sx, sy, sz)` full side lengths [m] for a box and `(radius, length)` [m]
    for a cylinder (axis along the shape's z, centred, URDF convention). `X_LS` (4, 4)
    is the pose of the shape frame S in the link frame L. A "mesh" shape (from a URDF)
    has `mesh`, a closed trimesh in S [m] (scaled), `size` its bounding-box extents, and
    the file it came from with the scale applied to it.
    """

    link: str
    kind: str
    size: np.ndarray
    X_LS: np.ndarray
    mesh: Any = None
    mesh_file: str | None = None  # the mesh's file (absolute) and its URDF scale (3,)
    mesh_scale: np.ndarray | None = None


@dataclass(frozen=True)
class JointSpec:
    """A revolute or prismatic finger joint: `X_PJ` is its pose in the parent link frame at
    q = 0; q turns about `axis` [rad] (revolute) or slides along it [m] (prismatic)."""

    name: str
    parent: str
    child: str
    X_PJ: np.ndarray
    axis: np.ndarray  # unit vector in the joint frame
    lower: float  # [rad] or [m]
    upper: float  # [rad] or [m]
    velocity: float  # [rad/s] or [m/s]
    effort: float  # [N m] or [N]
    kind: str = "revolute"


@dataclass(frozen=True)
class LinkSpec:
    """A gripper link: mass [kg] and its parent joint index (None for the palm)."""

    name: str
    parent_joint: int | None
    mass: float


@dataclass(frozen=True)
class Underactuation:
    """How each finger closes (for `closing.py` / simulation): one motor per finger.

    The motor drives `proximal[f]` towards `direction[f]` (+1: increasing q, -1:
    decreasing); `distal[f]` (-1: none, a one-joint finger such as a parallel jaw's)
    moves `free_coupling[f]` per unit of proximal travel. Under-actuated fingers
    (`adaptive[f]`, the KG-3's) keep closing the distal joint at the motor rate once the
    proximal link is stopped by a contact, until it is stopped too or at its limit; rigid
    ones stop at the first contact. `step` [rad or m] is the proximal increment of one
    simulated closing step.
    """

    step: float
    proximal: np.ndarray
    distal: np.ndarray
    free_coupling: np.ndarray
    adaptive: np.ndarray | None = None
    direction: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.proximal)
        if self.adaptive is None:
            object.__setattr__(self, "adaptive", np.asarray(self.distal) >= 0)
        if self.direction is None:
            object.__setattr__(self, "direction", np.ones(n))


@dataclass(eq=False)
class GripperDescription:
    """The content of a gripper description file; all geometry in the palm frame G [m, rad].

    - kinematic tree: `links` (palm first), `joints`, `fingers`, `shapes` and the
      spacing [m] of each shape's collision samples, `shape_sample_spacing`;
    - finger joints: `joint_names` with limits `joint_lower`, `joint_upper` and the
      open posture `q_open` (nj,);
    - eigengrasps (§3.5): `eigengrasp_names` and `eigengrasps` (ne, nj), joint deltas;
    - virtual contacts (§3.2.1): `contact_names` on `contact_links` at `p_LC` (nc, 3)
      with pad normals `n_LC` (nc, 3) in their link frames, and the `opposition_pairs`
      (P, 2) of eq 3.5;
    - `underactuation`, and the physical figures `friction` [-], `grip_force` [N],
      `payload` [kg];
    - `patch_contacts`: a link touching the object over an area (a parallel jaw's flat
      pad on a flat face) gives the corners of that patch as contacts instead of one
      point (`closing.FingerCloser.contacts`), as two point contacts alone can never
      be in force closure;
    - `approach_open`: the hand approaches a receiving grasp fully open (q_open) and
      closes only there, instead of in the grasp's pre-shape (a parallel jaw: its
      pre-shape, the search's amplitudes, can clear the held object by a millimetre,
      which the object's sway in the hander's fingers takes up);
    - `antipodal_seeds`: a quarter of the annealing chains start from the opposition
      pairs placed across the object (`antipodal_seeds`), not at random (a parallel jaw:
      its straddling grasps fill too thin a basin for the annealer to find);
      `antipodal_restarts`: only the restarts that follow a first run short of K do
      (`grasp_search.search_until_k`; the KG-3: its first run anneals from random
      states as the thesis did). The description's top-level `antipodal_seeds: true`
      (both), `restarts` or `false` (neither, the default); in the URDF form
      `closing.antipodal_seeds`, default true for a parallel jaw.
    """

    name: str
    source: Path
    joint_names: list[str]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    q_open: np.ndarray
    eigengrasp_names: list[str]
    eigengrasps: np.ndarray
    fingers: list[Finger]
    links: list[LinkSpec]
    joints: list[JointSpec]
    shapes: list[Shape]
    shape_sample_spacing: list[float]
    contact_names: list[str]
    contact_links: list[str]
    p_LC: np.ndarray
    n_LC: np.ndarray
    opposition_pairs: np.ndarray
    underactuation: Underactuation
    friction: float
    grip_force: float
    payload: float
    patch_contacts: bool = False
    approach_open: bool = False
    antipodal_seeds: bool = False
    antipodal_restarts: bool = False


def read_gripper_description(path: str | Path) -> GripperDescription:
    """Read and validate a gripper description file (see `config/grippers/kg3.yaml`; one
    with a `urdf` field is read by `gripper_urdf.read_urdf_gripper`).

    Raises GripperError naming the file and the offending field.
    """
    path = Path(path)
    doc = read_yaml_mapping(path, GripperError, "gripper description")
    if "urdf" in doc:
        from handoff_core.gripper_urdf import read_urdf_gripper

        return read_urdf_gripper(path, doc)
    return _Parser(path).build(doc)


class _Parser(FieldReader):
    """Reads the gripper YAML mapping with field-path error messages."""

    error = GripperError

    def build(self, doc: dict) -> GripperDescription:
        name = self.name(self.get(doc, "name", ""), "name")
        tree = self.tree(doc, name)
        joint_names = tree["joint_names"]
        link_names = [link.name for link in tree["links"]]
        contacts = self.contacts(doc, link_names)
        postures = self.postures(doc, joint_names, tree["joint_lower"], tree["joint_upper"])
        pairs = self.opposition_pairs(doc, contacts["contact_names"])
        return GripperDescription(
            name=name,
            source=self.path,
            **tree,
            **contacts,
            **postures,
            opposition_pairs=pairs,
            underactuation=self.underactuation(doc, joint_names),
            **self.physical(doc),
            **self.antipodal(self.get(doc, "antipodal_seeds", "", False), "antipodal_seeds"),
        )

    def antipodal(self, value: Any, where: str) -> dict[str, bool]:
        """The fields `antipodal_seeds` and `antipodal_restarts` of a description's
        `antipodal_seeds` value: true (every annealing run), "restarts" (the restarts
        only) or false (none)."""
        if value == "restarts":
            return {"antipodal_seeds": False, "antipodal_restarts": True}
        if not isinstance(value, bool):
            raise self.fail(where, f"must be true, false or 'restarts', got {value!r}")
        return {"antipodal_seeds": value, "antipodal_restarts": value}

    def shapes(self, d: Any, link: str, where: str, default_spacing: float):
        out, spacing = [], []
        for i, s in enumerate(self.seq(self.get(d, "shapes", where), f"{where}.shapes")):
            w = f"{where}.shapes[{i}]"
            kind = self.get(s, "kind", w)
            if kind not in SHAPE_KINDS:
                raise self.fail(f"{w}.kind", f"must be one of {SHAPE_KINDS}, got {kind!r}")
            size = self.vector(
                self.get(s, "size", w), 3 if kind == "box" else 2, f"{w}.size", positive=True
            )
            out.append(Shape(link, kind, size, self.pose(s, w)))
            spacing.append(
                self.number(
                    self.get(s, "sample_spacing", w, default_spacing), f"{w}.sample_spacing", True
                )
            )
        return out, spacing

    def joint(self, jt: Any, jw: str, parent: str, child: str, X_PJ: np.ndarray) -> JointSpec:
        axis = self.vector(self.get(jt, "axis", jw), 3, f"{jw}.axis")
        if np.linalg.norm(axis) < 1e-9:
            raise self.fail(f"{jw}.axis", "must be a non-zero vector")
        lower = self.number(self.get(jt, "lower", jw), f"{jw}.lower")
        upper = self.number(self.get(jt, "upper", jw), f"{jw}.upper")
        if upper <= lower:
            raise self.fail(f"{jw}.upper", f"must exceed lower ({lower}), got {upper}")
        return JointSpec(
            self.name(self.get(jt, "name", jw), f"{jw}.name"),
            parent,
            child,
            X_PJ,
            axis / np.linalg.norm(axis),
            lower,
            upper,
            self.number(self.get(jt, "velocity", jw), f"{jw}.velocity", True),
            self.number(self.get(jt, "effort", jw), f"{jw}.effort", True),
        )

    def tree(self, doc: dict, name: str) -> dict[str, Any]:
        """Palm, fingers, links, joints and shapes, with the finger joint names and limits."""
        spacing0 = self.number(
            self.get(doc, "surface_sample_spacing", "", 0.02), "surface_sample_spacing", True
        )
        palm = self.get(doc, "palm", "")
        palm_name = f"{name}_palm"
        links = [
            LinkSpec(
                palm_name, None, self.number(self.get(palm, "mass", "palm"), "palm.mass", True)
            )
        ]
        shapes, spacing = self.shapes(palm, palm_name, "palm", spacing0)
        joints: list[JointSpec] = []
        fingers: list[Finger] = []
        for fi, f in enumerate(self.seq(self.get(doc, "fingers", ""), "fingers")):
            fw = f"fingers[{fi}]"
            fname = self.name(self.get(f, "name", fw), f"{fw}.name")
            parent, X_PJ = palm_name, self.pose(self.get(f, "base", fw), f"{fw}.base")
            jidx, lnames = [], []
            for li, lk in enumerate(self.seq(self.get(f, "links", fw), f"{fw}.links")):
                lw = f"{fw}.links[{li}]"
                lname = self.name(self.get(lk, "name", lw), f"{lw}.name")
                if li > 0:
                    X_PJ = self.pose(self.get(lk, "origin", lw), f"{lw}.origin")
                joints.append(
                    self.joint(self.get(lk, "joint", lw), f"{lw}.joint", parent, lname, X_PJ)
                )
                mass = self.number(self.get(lk, "mass", lw), f"{lw}.mass", True)
                links.append(LinkSpec(lname, len(joints) - 1, mass))
                s, sp = self.shapes(lk, lname, lw, spacing0)
                shapes += s
                spacing += sp
                jidx.append(len(joints) - 1)
                lnames.append(lname)
                parent = lname
            fingers.append(Finger(fname, jidx, lnames))
        self.unique([lk.name for lk in links], "links")
        return {
            "joint_names": self.unique([j.name for j in joints], "joints"),
            "joint_lower": np.array([j.lower for j in joints]),
            "joint_upper": np.array([j.upper for j in joints]),
            "fingers": fingers,
            "links": links,
            "joints": joints,
            "shapes": shapes,
            "shape_sample_spacing": spacing,
        }

    def contacts(self, doc: dict, link_names: list[str]) -> dict[str, Any]:
        """The virtual contacts: names, links, positions p_LC and unit pad normals n_LC."""
        contacts = self.seq(self.get(doc, "virtual_contacts", ""), "virtual_contacts")
        c_names, c_links, p_LC, n_LC = [], [], [], []
        for i, c in enumerate(contacts):
            w = f"virtual_contacts[{i}]"
            c_names.append(self.name(self.get(c, "name", w), f"{w}.name"))
            lk = self.get(c, "link", w)
            if lk not in link_names:
                raise self.fail(f"{w}.link", f"must name a link {link_names}, got {lk!r}")
            c_links.append(lk)
            p_LC.append(self.vector(self.get(c, "position", w), 3, f"{w}.position"))
            nrm = self.vector(self.get(c, "normal", w), 3, f"{w}.normal")
            if np.linalg.norm(nrm) < 1e-9:
                raise self.fail(f"{w}.normal", "must be a non-zero vector")
            n_LC.append(nrm / np.linalg.norm(nrm))
        self.unique(c_names, "virtual_contacts")
        return {
            "contact_names": c_names,
            "contact_links": c_links,
            "p_LC": np.array(p_LC),
            "n_LC": np.array(n_LC),
        }

    def postures(
        self, doc: dict, joint_names: list[str], lower: np.ndarray, upper: np.ndarray
    ) -> dict[str, Any]:
        """The open posture q_open and the eigengrasps (§3.5)."""
        q_open = self.joint_vector(self.get(doc, "q_open", ""), joint_names, "q_open")
        if np.any(q_open < lower - 1e-12) or np.any(q_open > upper + 1e-12):
            raise self.fail("q_open", "must lie within the joint limits")
        eg = self.get(doc, "eigengrasps", "")
        if not isinstance(eg, dict) or not eg:
            raise self.fail("eigengrasps", "must be a non-empty mapping name -> {joint: delta}")
        eg_names = [self.name(k, "eigengrasps") for k in eg]
        E = np.array([self.joint_vector(eg[k], joint_names, f"eigengrasps.{k}") for k in eg_names])
        return {"q_open": q_open, "eigengrasp_names": eg_names, "eigengrasps": E}

    def opposition_pairs(self, doc: dict, c_names: list[str]) -> np.ndarray:
        """The (P, 2) virtual contact index pairs of eq 3.5."""
        pairs = []
        for i, pr in enumerate(self.seq(self.get(doc, "opposition_pairs", ""), "opposition_pairs")):
            w = f"opposition_pairs[{i}]"
            if not isinstance(pr, list) or len(pr) != 2:
                raise self.fail(
                    w, f"must be a pair of virtual contact names or indices, got {pr!r}"
                )
            pairs.append([self.contact_index(x, c_names, f"{w}") for x in pr])
        return np.array(pairs, dtype=np.intp).reshape(-1, 2)

    def underactuation(self, doc: dict, joint_names: list[str]) -> Underactuation:
        ua = self.get(doc, "underactuation", "")
        prox, dist, coup = [], [], []
        for i, fa in enumerate(
            self.seq(self.get(ua, "fingers", "underactuation"), "underactuation.fingers")
        ):
            w = f"underactuation.fingers[{i}]"
            prox.append(self.joint_index(self.get(fa, "proximal", w), joint_names, f"{w}.proximal"))
            dist.append(self.joint_index(self.get(fa, "distal", w), joint_names, f"{w}.distal"))
            coup.append(self.number(self.get(fa, "free_coupling", w), f"{w}.free_coupling"))
        return Underactuation(
            self.number(self.get(ua, "step", "underactuation"), "underactuation.step", True),
            np.array(prox, dtype=np.intp),
            np.array(dist, dtype=np.intp),
            np.array(coup),
        )

    def physical(self, doc: dict) -> dict[str, float]:
        """friction [-], grip_force [N] and payload [kg], each > 0."""
        phys = self.get(doc, "physical", "")
        return {
            key: self.number(self.get(phys, key, "physical"), f"physical.{key}", True)
            for key in ("friction", "grip_force", "payload")
        }

    def unique(self, names: list[str], where: str) -> list[str]:
        seen = set()
        for n in names:
            if n in seen:
                raise self.fail(where, f"has the duplicate name {n!r}")
            seen.add(n)
        return names

    def joint_index(self, v: Any, joint_names: list[str], where: str) -> int:
        if v not in joint_names:
            raise self.fail(where, f"must name a finger joint {joint_names}, got {v!r}")
        return joint_names.index(v)

    def joint_vector(self, d: Any, joint_names: list[str], where: str) -> np.ndarray:
        """A {joint_name: value} mapping (missing joints are 0) or a full list in joint order."""
        if isinstance(d, list):
            return self.vector(d, len(joint_names), where)
        if not isinstance(d, dict):
            raise self.fail(where, "must be a mapping joint name -> value or a list")
        out = np.zeros(len(joint_names))
        for k, v in d.items():
            out[self.joint_index(k, joint_names, where)] = self.number(v, f"{where}.{k}")
        return out

    def contact_index(self, v: Any, names: list[str], where: str) -> int:
        if isinstance(v, int) and not isinstance(v, bool) and 0 <= v < len(names):
            return v
        if isinstance(v, str) and v in names:
            return names.index(v)
        raise self.fail(where, f"must name a virtual contact {names} (or index), got {v!r}")
