"""A gripper description from a URDF plus a short YAML: a new gripper needs no Python.

The YAML (a gripper description file with a `urdf` field) says which part of the URDF
is the gripper and how it closes; everything geometric comes from the URDF:

    name: jaw                        # description name
    urdf: grippers/jaw.urdf          # config-relative, relative to this file, absolute,
                                     # or package://<python package>/<path> (package data)
    palm:
      link: jaw_palm                 # the palm link; everything below it is the gripper
      X_LG: {xyz: [0, 0, 0.02], rpy: [0, 0, 0]}   # palm frame G in the palm link [m, rad]
    finger_joints: [left, right]     # every movable joint below the palm, parents first
    surface_sample_spacing: 0.02     # collision samples [m]; link_sample_spacing: per link
    pads:                            # links that carry a virtual contact (thesis §3.2.1)
      - {link: left_finger}          # optional: face (+x .. -z of the shape), along
      - {link: right_finger}
    opposition_pairs: [[left_finger, right_finger]]   # optional (default: found, below)
    q_open: {left: 0.0, right: 0.0}
    eigengrasps: {close: {left: 0.04, right: 0.04}}   # §3.5, joint-space directions
    closing: {kind: parallel_jaw, step: 0.002}        # or rigid / underactuated (below)
    physical: {friction: 0.5, grip_force: 70.0, payload: 1.0}

Links joined by fixed joints are merged into one (their shapes and masses). The palm
frame G becomes the palm link's frame (shapes and the first finger joints re-expressed
by X_LG^-1). The planners honour any X_LG; the simulator, the motion stack and the
executive take the palm link's own frame in the URDF they load as G, so a URDF that they
load as it is (pybullet's Panda) keeps X_LG = identity (`grasp_state.palm_surface`
then starts the standoffs where the palm ends); a URDF written by
`robot_description` from the description has G as its palm link frame anyway.
Collision geometry: box, cylinder and mesh (trimesh; a mesh that is not
watertight is closed by `mesh_repair` for the signed distance, its file is used as is
by the URDF writer, PyBullet and coal). Inertia comes from the shapes (uniform density,
`robot_description.inertial_from_shapes`) with the links' URDF masses.

Virtual contacts are generated, not typed: the pad face of each pad link's first shape
is the face that leads when the fingers close, the one whose outward normal best follows
the shape's motion from q_open as every eigengrasp starts to close (amplitude
`CLOSING_PROBE`; a shape that does not move looks at the other fingers' pads instead),
which is the face that looks at the opposing finger; `face` in the YAML overrides it.
The contact is that face's centre, moved along the face's axis that points from the link
origin to the tip by (`along` - 1/2) x its length (`along` = 1/2 by default), with the
face normal. A cylinder offers its two caps and the side point facing that way; a mesh
the area-weighted centroid (projected to the mesh) and mean normal of its faces within
45 degrees of it. Opposition pairs (eq 3.5), unless listed: pads on different fingers
whose normals are within 60 degrees of opposite at the reference posture (q_open plus
every eigengrasp at amplitude 1, clipped to the limits).

Closing (`gripper_description.Underactuation`):
- `parallel_jaw`: every finger joint is a one-joint finger closing on its own (a
  prismatic jaw);
- `rigid`: `fingers: [{proximal, distal (optional), coupling}]`, distal = coupling x
  proximal, stopping at the first contact;
- `underactuated`: `fingers: [{proximal, distal, free_coupling}]`, the KG-3's adaptive
  fingers.
`closing.patch_contacts` (default true for `parallel_jaw`): a pad touching over an area
gives its patch's corners as contacts (`GripperDescription.patch_contacts`).
`closing.approach_open` (default true for `parallel_jaw`): the hand approaches a receiving
grasp fully open (`GripperDescription.approach_open`).
`closing.antipodal_seeds` (default true for `parallel_jaw`; or `restarts`): a quarter of
the annealing chains start from the opposition pairs placed across the object
(`GripperDescription.antipodal_seeds`, `antipodal_restarts`).
Each finger closes in the direction its proximal joint moves in the eigengrasps.
"""

from __future__ import annotations

import contextlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from handoff_core.errors import GripperError, HandoffError, ObjectError
from handoff_core.gripper_description import (
    Finger,
    GripperDescription,
    JointSpec,
    LinkSpec,
    Shape,
    Underactuation,
    _Parser,
)
from handoff_core.paths import config_dir, package_data_path
from handoff_core.transforms import invert_pose, make_pose, pose_from_xyz_rpy

MOVABLE = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
"""URDF joint types a finger joint may have, and the kind they become."""
FACES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0)}
FACES["-z"] = (2, -1.0)
MESH_PAD_COS = math.cos(math.radians(45.0))
"""Mesh pad faces within 45 degrees of the direction to the opposing pads."""
CLOSING_PROBE = 1e-3
"""Eigengrasp amplitude of the small closing motion that tells a pad's face (module doc)."""
OPPOSITION_COS = -math.cos(math.radians(60.0))
"""Pads whose normals' dot product is below this oppose each other (eq 3.5)."""


@dataclass
class UrdfLink:
    name: str
    mass: float
    shapes: list[Shape] = field(default_factory=list)


@dataclass
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    X_PJ: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    effort: float
    velocity: float


def resolve_urdf(spec: str, description: Path) -> Path:
    """The URDF file a description names (see the module docstring); GripperError if none."""
    if spec.startswith("package://"):
        try:
            path = package_data_path(spec)
        except HandoffError as exc:
            raise GripperError(f"{description}: field 'urdf': {exc}") from None
    else:
        given = Path(spec)
        candidates = [given] if given.is_absolute() else [description.parent / given]
        if not given.is_absolute():
            with contextlib.suppress(HandoffError):  # no config tree: beside the description
                candidates.insert(0, config_dir() / given)
        path = next((c for c in candidates if c.is_file()), candidates[-1])
    if not path.is_file():
        raise GripperError(f"{description}: field 'urdf': file {path} not found")
    return path


def _floats(text: str | None, n: int, default: list[float], where: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise GripperError(f"{where}: not {n} numbers: {text!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise GripperError(f"{where}: not {n} finite numbers: {text!r}")
    return np.array(values)


def _origin(el: ET.Element | None, where: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, [0.0, 0.0, 0.0], f"{where} origin xyz")
    rpy = _floats(el.get("rpy"), 3, [0.0, 0.0, 0.0], f"{where} origin rpy")
    return pose_from_xyz_rpy(xyz, rpy)


def _mesh_file(filename: str, urdf: Path) -> Path:
    if filename.startswith("package://"):  # ROS package paths: look beside the URDF
        full = filename[len("package://") :]
        rests = [full, full.split("/", 1)[-1]]  # with and without the package name
        for base in (urdf.parent, *urdf.parents):
            for rest in rests:
                if (base / rest).is_file():
                    return base / rest
        return urdf.parent / full
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    path = Path(filename)
    return path if path.is_absolute() else urdf.parent / path


def _shape(link: str, geometry: ET.Element, X_LS: np.ndarray, urdf: Path, where: str) -> Shape:
    box, cyl, mesh = geometry.find("box"), geometry.find("cylinder"), geometry.find("mesh")
    if box is not None:
        size = _floats(box.get("size"), 3, [], f"{where} box size")
        if np.any(size <= 0):
            raise GripperError(f"{where}: box size must be > 0, got {size.tolist()}")
        return Shape(link, "box", size, X_LS)
    if cyl is not None:
        r = _floats(cyl.get("radius"), 1, [], f"{where} cylinder radius")[0]
        length = _floats(cyl.get("length"), 1, [], f"{where} cylinder length")[0]
        if r <= 0 or length <= 0:
            raise GripperError(f"{where}: cylinder radius and length must be > 0")
        return Shape(link, "cylinder", np.array([r, length]), X_LS)
    if mesh is not None:
        path = _mesh_file(mesh.get("filename", ""), urdf)
        scale = _floats(mesh.get("scale"), 3, [1.0, 1.0, 1.0], f"{where} mesh scale")
        try:
            loaded = trimesh.load(path, force="mesh", process=True)
        except Exception as exc:
            raise GripperError(f"{where}: cannot read mesh {path}: {exc}") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise GripperError(f"{where}: mesh {path} holds no triangles")
        loaded.apply_scale(scale)
        closed = _closed(loaded, f"{where} mesh {path}")
        return Shape(
            link,
            "mesh",
            np.asarray(closed.extents, dtype=float),
            X_LS,
            mesh=closed,
            mesh_file=str(path),
            mesh_scale=scale,
        )
    kinds = [c.tag for c in geometry]
    raise GripperError(f"{where}: geometry {kinds} is not supported (box, cylinder, mesh)")


def _closed(mesh: trimesh.Trimesh, where: str) -> trimesh.Trimesh:
    """A link mesh as a closed solid for the signed distance (`mesh_repair`)."""
    from handoff_core.mesh_repair import fix_normals, is_solid, repair_mesh

    if mesh.is_watertight:
        fix_normals(mesh)
    if is_solid(mesh):
        return mesh
    try:
        return repair_mesh(mesh)[0]
    except ObjectError as exc:
        raise GripperError(f"{where} cannot be closed: {exc}") from None


def read_urdf(path: Path, below: str | None = None) -> tuple[dict[str, UrdfLink], list[UrdfJoint]]:
    """The links (collision shapes, else visual ones; masses) and joints of a URDF; with
    `below`, the shapes of that link and its descendants only (an arm's links are not
    read for its hand)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise GripperError(f"URDF {path}: cannot parse: {exc}") from None
    joints = _joints(root, path)
    wanted = None
    if below is not None:
        wanted, stack = {below}, [below]
        while stack:
            parent = stack.pop()
            for j in joints:
                if j.parent == parent and j.child not in wanted:
                    wanted.add(j.child)
                    stack.append(j.child)
    links: dict[str, UrdfLink] = {}
    for el in root.findall("link"):
        name = el.get("name", "")
        mass_el = el.find("inertial/mass")
        mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
        link = UrdfLink(name, mass if math.isfinite(mass) and mass > 0 else 0.0)
        elements = el.findall("collision") or el.findall("visual")
        for i, c in enumerate(elements if wanted is None or name in wanted else []):
            geometry = c.find("geometry")
            if geometry is None:
                continue
            where = f"URDF {path}: link {name!r} {c.tag}[{i}]"
            link.shapes.append(
                _shape(name, geometry, _origin(c.find("origin"), where), path, where)
            )
        links[name] = link
    return links, joints


def _joints(root: ET.Element, path: Path) -> list[UrdfJoint]:
    joints = []
    for el in root.findall("joint"):
        name, kind = el.get("name", ""), el.get("type", "")
        where = f"URDF {path}: joint {name!r}"
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise GripperError(f"{where}: needs a parent and a child link")
        axis_el = el.find("axis")
        axis = _floats(
            None if axis_el is None else axis_el.get("xyz"), 3, [1.0, 0.0, 0.0], f"{where} axis"
        )
        limit = {} if el.find("limit") is None else el.find("limit").attrib
        values = {}
        for key in ("lower", "upper", "effort", "velocity"):
            values[key] = _floats(limit.get(key), 1, [0.0], f"{where} limit {key}")[0]
        if kind == "continuous":
            values["lower"], values["upper"] = -math.pi, math.pi
        joints.append(
            UrdfJoint(
                name,
                kind,
                parent.get("link", ""),
                child.get("link", ""),
                _origin(el.find("origin"), where),
                axis,
                values["lower"],
                values["upper"],
                values["effort"],
                values["velocity"],
            )
        )
    return joints


class _UrdfParser(_Parser):
    """Builds a GripperDescription from a URDF and its short YAML."""

    def build_urdf(self, doc: dict) -> GripperDescription:
        name = self.name(self.get(doc, "name", ""), "name")
        urdf = resolve_urdf(self.name(self.get(doc, "urdf", ""), "urdf"), self.path)
        palm = self.get(doc, "palm", "")
        palm_link = self.name(self.get(palm, "link", "palm"), "palm.link")
        links, joints = read_urdf(urdf, below=palm_link)
        spacing = self.number(
            self.get(doc, "surface_sample_spacing", "", 0.02), "surface_sample_spacing", True
        )
        if palm_link not in links:
            raise self.fail("palm.link", f"names no link of {urdf}: {sorted(links)}")
        X_GL = invert_pose(self.pose(self.get(palm, "X_LG", "palm", {}), "palm.X_LG"))
        tree = self.tree_from_urdf(doc, urdf, links, joints, palm_link, X_GL, spacing)
        joint_names = tree["joint_names"]
        postures = self.postures(doc, joint_names, tree["joint_lower"], tree["joint_upper"])
        desc_links = [lk.name for lk in tree["links"]]
        contacts = self.pad_contacts(doc, tree, postures, desc_links)
        pairs = self.pairs_of(doc, tree, contacts, postures)
        return GripperDescription(
            name=name,
            source=self.path,
            **tree,
            **contacts,
            **postures,
            opposition_pairs=pairs,
            underactuation=self.closing(doc, joint_names, tree["joints"], postures),
            **self.physical(doc),
            patch_contacts=self.jaw_flag(doc, "patch_contacts"),
            approach_open=self.jaw_flag(doc, "approach_open"),
            **self.antipodal(self.jaw_value(doc, "antipodal_seeds"), "closing.antipodal_seeds"),
        )

    def jaw_flag(self, doc: dict, key: str) -> bool:
        """`closing.<key>`, true or false (default: true for a parallel jaw)."""
        return self.flag(self.jaw_value(doc, key), f"closing.{key}")

    def jaw_value(self, doc: dict, key: str):
        """`closing.<key>` as written (default: true for a parallel jaw)."""
        c = self.get(doc, "closing", "")
        return self.get(c, key, "closing", self.get(c, "kind", "closing") == "parallel_jaw")

    # ------------------------------------------------------------------ the tree
    def tree_from_urdf(self, doc, urdf, links, joints, palm_link, X_GL, spacing):
        finger_joints = [
            self.name(j, f"finger_joints[{i}]")
            for i, j in enumerate(self.seq(self.get(doc, "finger_joints", ""), "finger_joints"))
        ]
        self.unique(finger_joints, "finger_joints")
        by_parent: dict[str, list[UrdfJoint]] = {}
        for j in joints:
            by_parent.setdefault(j.parent, []).append(j)
        # Merge fixed-joint children into their movable ancestor: owner[link] = (body, X_BL).
        owner = {palm_link: (palm_link, np.eye(4))}
        movable: dict[str, UrdfJoint] = {}
        stack = [palm_link]
        while stack:
            parent = stack.pop()
            for j in by_parent.get(parent, []):
                if j.child not in links:
                    raise GripperError(f"URDF {urdf}: joint {j.name!r} names no link {j.child!r}")
                if j.kind == "fixed":
                    body, X_BP = owner[parent]
                    owner[j.child] = (body, X_BP @ j.X_PJ)
                elif j.kind in MOVABLE:
                    movable[j.name] = j
                    owner[j.child] = (j.child, np.eye(4))
                else:
                    raise GripperError(
                        f"URDF {urdf}: joint {j.name!r} of type {j.kind!r} below the palm is "
                        "not supported (revolute, continuous, prismatic, fixed)"
                    )
                stack.append(j.child)
        missing = [n for n in finger_joints if n not in movable]
        if missing:
            raise self.fail(
                "finger_joints", f"names joints not movable below {palm_link!r}: {missing}"
            )
        unlisted = sorted(set(movable) - set(finger_joints))
        if unlisted:
            raise self.fail("finger_joints", f"must list every movable joint, missing {unlisted}")
        bodies: dict[str, list[Shape]] = {}
        masses: dict[str, float] = {}
        for link, (body, X_BL) in owner.items():
            X = X_GL @ X_BL if body == palm_link else X_BL
            for s in links[link].shapes:
                bodies.setdefault(body, []).append(_moved(s, body, X))
            masses[body] = masses.get(body, 0.0) + links[link].mass
        out_links = [LinkSpec(palm_link, None, masses.get(palm_link, 0.0))]
        out_joints: list[JointSpec] = []
        fingers: list[Finger] = []
        index: dict[str, int] = {}
        for name in finger_joints:
            j = movable[name]
            body, X_BP = owner[j.parent]
            if body != palm_link and body not in [lk.name for lk in out_links]:
                raise self.fail("finger_joints", f"lists {name!r} before its parent joint")
            X_PJ = (X_GL if body == palm_link else np.eye(4)) @ X_BP @ j.X_PJ
            if np.linalg.norm(j.axis) < 1e-9 or not j.upper > j.lower:
                raise GripperError(f"URDF {urdf}: joint {name!r} needs an axis and lower < upper")
            out_joints.append(
                JointSpec(
                    name,
                    body,
                    j.child,
                    X_PJ,
                    j.axis / np.linalg.norm(j.axis),
                    j.lower,
                    j.upper,
                    j.velocity or 1.0,
                    j.effort or 1.0,
                    MOVABLE[j.kind],
                )
            )
            index[name] = len(out_joints) - 1
            out_links.append(LinkSpec(j.child, index[name], masses.get(j.child, 0.0) or 1e-3))
            if body == palm_link:
                fingers.append(Finger(j.child, [index[name]], [j.child]))
            else:
                finger = next(f for f in fingers if body in f.link_names)
                finger.joint_indices.append(index[name])
                finger.link_names.append(j.child)
        shapes = [s for lk in out_links for s in bodies.get(lk.name, [])]
        per_link = self.get(doc, "link_sample_spacing", "", {})
        if not isinstance(per_link, dict):
            raise self.fail("link_sample_spacing", "must be a mapping link -> spacing [m]")
        for lk, v in per_link.items():
            if lk not in [x.name for x in out_links]:
                raise self.fail("link_sample_spacing", f"names no gripper link: {lk!r}")
            self.number(v, f"link_sample_spacing.{lk}", True)
        if out_links[0].mass <= 0:
            out_links[0] = LinkSpec(palm_link, None, 1e-3)
        return {
            "joint_names": finger_joints,
            "joint_lower": np.array([j.lower for j in out_joints]),
            "joint_upper": np.array([j.upper for j in out_joints]),
            "fingers": fingers,
            "links": out_links,
            "joints": out_joints,
            "shapes": shapes,
            "shape_sample_spacing": [float(per_link.get(s.link, spacing)) for s in shapes],
        }

    # ------------------------------------------------------------------ contacts
    def reference_poses(self, tree, postures, amplitude: float = 1.0) -> dict[str, np.ndarray]:
        """Link poses X_GL at q_open plus every eigengrasp at `amplitude` (clipped)."""
        q = np.clip(
            postures["q_open"] + amplitude * postures["eigengrasps"].sum(axis=0),
            tree["joint_lower"],
            tree["joint_upper"],
        )
        X = {tree["links"][0].name: np.eye(4)}
        for j, jt in enumerate(tree["joints"]):  # parents come first
            X[jt.child] = X[jt.parent] @ jt.X_PJ @ joint_motion(jt, q[j])
        return X

    def pad_contacts(self, doc, tree, postures, link_names) -> dict[str, Any]:
        pads = self.seq(self.get(doc, "pads", ""), "pads")
        X_GL = self.reference_poses(tree, postures, 0.0)  # open
        X_moved = self.reference_poses(tree, postures, CLOSING_PROBE)
        finger_of = {ln: f.name for f in tree["fingers"] for ln in f.link_names}
        specs = []
        for i, pad in enumerate(pads):
            w = f"pads[{i}]"
            link = self.get(pad, "link", w)
            if link not in link_names or link == link_names[0]:
                raise self.fail(f"{w}.link", f"must name a finger link {link_names[1:]}")
            shapes = [s for s in tree["shapes"] if s.link == link]
            if not shapes:
                raise self.fail(f"{w}.link", f"link {link!r} has no geometry to put a pad on")
            face = self.get(pad, "face", w, None)
            if face is not None and face not in FACES:
                raise self.fail(f"{w}.face", f"must be one of {sorted(FACES)}, got {face!r}")
            along = self.number(self.get(pad, "along", w, 0.5), f"{w}.along")
            specs.append((link, shapes[0], face, along))
        self.unique([s[0] for s in specs], "pads")
        names, links, p_LC, n_LC = [], [], [], []
        for link, shape, face, along in specs:
            others = [
                (X_GL[ln] @ s.X_LS)[:3, 3]
                for ln, s, _, _ in specs
                if finger_of[ln] != finger_of[link]
            ]
            X_GS = X_GL[link] @ shape.X_LS
            # the way the shape moves when the fingers close; if it does not move, towards
            # the other fingers' pads (a lone finger: towards the palm)
            target = (X_moved[link] @ shape.X_LS)[:3, 3] - X_GS[:3, 3]
            if np.linalg.norm(target) < 1e-12:
                target = (np.mean(others, axis=0) if others else np.zeros(3)) - X_GS[:3, 3]
            d_S = X_GS[:3, :3].T @ (target / max(np.linalg.norm(target), 1e-12))
            p_S, n_S = _pad_point(shape, d_S, face, along, shape.X_LS)
            names.append(f"{link}_pad")
            links.append(link)
            p_LC.append(shape.X_LS[:3, :3] @ p_S + shape.X_LS[:3, 3])
            n_LC.append(shape.X_LS[:3, :3] @ n_S)
        return {
            "contact_names": names,
            "contact_links": links,
            "p_LC": np.array(p_LC),
            "n_LC": np.array(n_LC),
        }

    def pairs_of(self, doc, tree, contacts, postures) -> np.ndarray:
        names = contacts["contact_names"]
        listed = self.get(doc, "opposition_pairs", "", None)
        if listed is not None:
            by_link = {lk: f"{lk}_pad" for lk in contacts["contact_links"]}
            pairs = []
            for i, pr in enumerate(self.seq(listed, "opposition_pairs")):
                w = f"opposition_pairs[{i}]"
                if not isinstance(pr, list) or len(pr) != 2:
                    raise self.fail(w, f"must be a pair of pad links, got {pr!r}")
                pairs.append([self.contact_index(by_link.get(x, x), names, w) for x in pr])
            return np.array(pairs, dtype=np.intp).reshape(-1, 2)
        X_GL = self.reference_poses(tree, postures)
        n_G = np.array(
            [
                X_GL[lk][:3, :3] @ n
                for lk, n in zip(contacts["contact_links"], contacts["n_LC"], strict=True)
            ]
        )
        finger_of = {ln: f.name for f in tree["fingers"] for ln in f.link_names}
        fo = [finger_of[lk] for lk in contacts["contact_links"]]
        pairs = [
            [a, b]
            for a in range(len(names))
            for b in range(a + 1, len(names))
            if fo[a] != fo[b] and n_G[a] @ n_G[b] < OPPOSITION_COS
        ]
        if not pairs:
            raise self.fail("pads", "no two pads on different fingers face each other")
        return np.array(pairs, dtype=np.intp)

    # ------------------------------------------------------------------ closing
    def closing(self, doc, joint_names, joints, postures) -> Underactuation:
        c = self.get(doc, "closing", "")
        kind = self.get(c, "kind", "closing")
        step = self.number(self.get(c, "step", "closing"), "closing.step", True)
        prox, dist, coup = [], [], []
        if kind == "parallel_jaw":
            prox = list(range(len(joint_names)))
            dist, coup = [-1] * len(prox), [0.0] * len(prox)
        elif kind in ("rigid", "underactuated"):
            ratio = "coupling" if kind == "rigid" else "free_coupling"
            for i, fa in enumerate(self.seq(self.get(c, "fingers", "closing"), "closing.fingers")):
                w = f"closing.fingers[{i}]"
                prox.append(
                    self.joint_index(self.get(fa, "proximal", w), joint_names, f"{w}.proximal")
                )
                d = self.get(fa, "distal", w, None if kind == "rigid" else ...)
                dist.append(-1 if d is None else self.joint_index(d, joint_names, f"{w}.distal"))
                coup.append(self.number(self.get(fa, ratio, w, 0.0), f"{w}.{ratio}"))
        else:
            raise self.fail(
                "closing.kind", f"must be parallel_jaw, rigid or underactuated, got {kind!r}"
            )
        E = postures["eigengrasps"]
        direction = np.array([-1.0 if E[:, j].sum() < 0 else 1.0 for j in prox])
        return Underactuation(
            step,
            np.array(prox, dtype=np.intp),
            np.array(dist, dtype=np.intp),
            np.array(coup, dtype=float),
            adaptive=np.array([kind == "underactuated"] * len(prox)),
            direction=direction,
        )


def joint_motion(joint: JointSpec, q: float) -> np.ndarray:
    """The joint's motion at q: a turn of q [rad] about, or a slide of q [m] along, its axis."""
    if joint.kind == "prismatic":
        return make_pose(np.eye(3), q * joint.axis)
    K = np.array(
        [
            [0.0, -joint.axis[2], joint.axis[1]],
            [joint.axis[2], 0.0, -joint.axis[0]],
            [-joint.axis[1], joint.axis[0], 0.0],
        ]
    )
    return make_pose(np.eye(3) + math.sin(q) * K + (1.0 - math.cos(q)) * K @ K, np.zeros(3))


def _moved(s: Shape, body: str, X: np.ndarray) -> Shape:
    return Shape(body, s.kind, s.size, X @ s.X_LS, s.mesh, s.mesh_file, s.mesh_scale)


def _pad_point(
    shape: Shape, d_S: np.ndarray, face: str | None, along: float, X_LS: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(p_S, n_S): the pad contact on `shape` facing direction `d_S` (unit, in S)."""
    # the direction from the link origin towards the shape: base to tip, in S
    tip_S = X_LS[:3, :3].T @ X_LS[:3, 3]
    if shape.kind == "box":
        half = shape.size / 2
        axis, sign = (
            FACES[face]
            if face
            else max(
                ((a, s) for a in range(3) for s in (1.0, -1.0)), key=lambda f: f[1] * d_S[f[0]]
            )
        )
        n = np.zeros(3)
        n[axis] = sign
        p = n * half
        inplane = [a for a in range(3) if a != axis]
        length_axis = max(inplane, key=lambda a: abs(tip_S[a]))
        if abs(tip_S[length_axis]) > 1e-12:
            p[length_axis] += (along - 0.5) * shape.size[length_axis] * np.sign(tip_S[length_axis])
        return p, n
    if shape.kind == "cylinder":
        r, length = shape.size
        radial = np.array([d_S[0], d_S[1], 0.0])
        side = radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-9 else None
        cap = (np.array([0.0, 0.0, math.copysign(1.0, d_S[2])]), abs(d_S[2]))
        if face in ("+z", "-z"):
            n = np.array([0.0, 0.0, FACES[face][1]])
            return n * length / 2, n
        if side is not None and side @ d_S >= cap[1]:
            p = side * r
            p[2] += (along - 0.5) * length * (np.sign(tip_S[2]) if abs(tip_S[2]) > 1e-12 else 0)
            return p, side
        return cap[0] * length / 2, cap[0]
    mesh = shape.mesh
    normals = np.asarray(mesh.face_normals, dtype=float)
    facing = normals @ d_S > MESH_PAD_COS
    if not facing.any():
        facing = normals @ d_S >= np.max(normals @ d_S) - 1e-9
    area = np.asarray(mesh.area_faces)[facing]
    centroid = (np.asarray(mesh.triangles_center)[facing] * area[:, None]).sum(0) / area.sum()
    n = (normals[facing] * area[:, None]).sum(0)
    n /= np.linalg.norm(n)
    from handoff_core.objects import _MeshField

    closest = _MeshField(mesh).query(centroid[None])[0][0]
    return closest, n


def read_urdf_gripper(path: Path, doc: dict) -> GripperDescription:
    """The GripperDescription of a URDF-backed description file (module docstring)."""
    return _UrdfParser(path).build_urdf(doc)
