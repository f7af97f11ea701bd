"""URDF of an arm (config/robots/*.yaml, DH table) with a gripper (config/grippers/*.yaml).

Arm link i's frame is DH frame i-1 turned by theta_i about its z axis, so the URDF joint i
has origin Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1}) Rz(theta_offset_i) in link i-1 and turns
about +/-z (theta_sign). A fixed joint places the gripper's palm link `<gripper>_palm`
(whose frame IS the palm frame G) at Tz(d_n) Tx(a_n) Rx(alpha_n) X_nG in the last arm link.
Finger links and joints come verbatim from the gripper description. Every link carries
visual, collision and inertial elements (uniform density over its primitives), as PyBullet
needs inertials. Nothing here depends on which arm or gripper is described.

    python -m handoff_core.robot_description config/robots/jaco.yaml \
        config/grippers/kg3.yaml -o config/robots/jaco_kg3.urdf
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from handoff_core.description_fields import FieldReader, read_yaml_mapping
from handoff_core.errors import RobotError
from handoff_core.gripper import GripperModel, load_gripper
from handoff_core.gripper_description import Shape
from handoff_core.transforms import make_pose, matrix_to_rpy, pose_from_xyz_rpy


@dataclass(frozen=True)
class DhJoint:
    """One classic DH row and the limits of its joint [m, rad, rad/s, rad/s^2, N m]."""

    name: str
    alpha: float
    a: float
    d: float
    theta_sign: float
    theta_offset: float
    lower: float
    upper: float
    velocity: float
    acceleration: float
    effort: float


@dataclass(frozen=True)
class ArmLink:
    name: str
    mass: float
    shapes: list[Shape]


@dataclass(frozen=True)
class ArmDescription:
    """An arm description file: DH joints, links (base first) and the gripper mount X_nG."""

    name: str
    source: Path
    joints: list[DhJoint]
    links: list[ArmLink]
    X_nG: np.ndarray

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity for j in self.joints])

    @property
    def acceleration_limits(self) -> np.ndarray:
        return np.array([j.acceleration for j in self.joints])


def _rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def dh_fixed(j: DhJoint) -> np.ndarray:
    """The constant part Tz(d) Tx(a) Rx(alpha) of a classic DH row, (4, 4)."""
    return make_pose(_rot_x(j.alpha), np.array([0.0, 0.0, j.d]) + j.a * np.array([1.0, 0, 0]))


def dh_joint_origins(arm: ArmDescription) -> list[np.ndarray]:
    """URDF origin of each arm joint in its parent link frame, (4, 4) each."""
    out, prev = [], np.eye(4)
    for j in arm.joints:
        out.append(prev @ make_pose(_rot_z(j.theta_offset), np.zeros(3)))
        prev = dh_fixed(j)
    return out


def dh_forward(arm: ArmDescription, q: np.ndarray) -> np.ndarray:
    """X_B,n: the last DH frame in the base frame for joint angles q (n,) [rad] (reference)."""
    X = np.eye(4)
    for j, qi in zip(arm.joints, np.asarray(q, dtype=float), strict=True):
        X = X @ make_pose(_rot_z(j.theta_sign * qi + j.theta_offset), np.zeros(3)) @ dh_fixed(j)
    return X


def load_arm_description(path: str | Path) -> ArmDescription:
    """Parse and validate an arm description file; RobotError names the file and field."""
    path = Path(path)
    return _ArmParser(path).build(read_yaml_mapping(path, RobotError, "arm description"))


def build_urdf(arm_yaml: str | Path, gripper_yaml: str | Path) -> str:
    """URDF text of the arm with the gripper mounted (deterministic)."""
    arm = load_arm_description(arm_yaml)
    gripper = load_gripper(gripper_yaml)
    return _urdf_text(arm, gripper, Path(arm_yaml).name, Path(gripper_yaml).name)


def write_urdf(arm_yaml: str | Path, gripper_yaml: str | Path, out_path: str | Path) -> Path:
    """Write `build_urdf(...)` to out_path and return the path."""
    out = Path(out_path)
    out.write_text(build_urdf(arm_yaml, gripper_yaml))
    return out


# --------------------------------------------------------------------------- URDF text


def _f(x: float) -> str:
    x = float(x)
    if abs(x) < 5e-13:
        x = 0.0
    return f"{x:.12g}"


def _vec(v: np.ndarray) -> str:
    return " ".join(_f(x) for x in v)


def _origin(X: np.ndarray) -> str:
    return f'<origin xyz="{_vec(X[:3, 3])}" rpy="{_vec(matrix_to_rpy(X[:3, :3]))}"/>'


def _geometry(s: Shape) -> str:
    if s.kind == "box":
        return f'<box size="{_vec(s.size)}"/>'
    if s.kind == "mesh":  # a URDF-backed gripper's link mesh: its file, as it was given
        if s.mesh_file is None:
            raise RobotError(f"mesh shape of link {s.link!r} has no file to reference")
        return f'<mesh filename="{s.mesh_file}" scale="{_vec(s.mesh_scale)}"/>'
    return f'<cylinder radius="{_f(s.size[0])}" length="{_f(s.size[1])}"/>'


def _shape_volume_inertia(s: Shape) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume [m^3], unit-mass inertia about the shape's centroid in the shape frame, and
    that centroid in the shape frame [m]."""
    if s.kind == "box":
        x, y, z = s.size
        unit = np.diag([y * y + z * z, x * x + z * z, x * x + y * y]) / 12.0
        return x * y * z, unit, np.zeros(3)
    if s.kind == "mesh":
        volume = float(s.mesh.volume)
        return volume, np.asarray(s.mesh.moment_inertia) / volume, np.asarray(s.mesh.center_mass)
    r, h = s.size
    side = (3 * r * r + h * h) / 12.0
    return math.pi * r * r * h, np.diag([side, side, r * r / 2.0]), np.zeros(3)


def inertial_from_shapes(shapes: list[Shape], mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass p_LCm (3,) [m] and inertia I_Cm (3, 3) [kg m^2] for uniform density
    (a link without shapes: a small sphere of that mass at its origin)."""
    if not shapes:
        return np.zeros(3), np.eye(3) * mass * 0.4 * 0.01**2
    vols = [_shape_volume_inertia(s) for s in shapes]
    total = sum(v for v, _, _ in vols)
    masses = [mass * v / total for v, _, _ in vols]
    centres = [
        s.X_LS[:3, :3] @ c + s.X_LS[:3, 3] for (_, _, c), s in zip(vols, shapes, strict=True)
    ]
    com = sum(m * c for m, c in zip(masses, centres, strict=True)) / mass
    inertia = np.zeros((3, 3))
    for m, (_, unit, _), s, c in zip(masses, vols, shapes, centres, strict=True):
        R = s.X_LS[:3, :3]
        d = c - com
        inertia += m * (R @ unit @ R.T) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return com, inertia


def _link_xml(name: str, mass: float, shapes: list[Shape], material: str) -> list[str]:
    com, inertia = inertial_from_shapes(shapes, mass)
    lines = [f'  <link name="{name}">', "    <inertial>"]
    lines.append(f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>')
    lines.append(f'      <mass value="{_f(mass)}"/>')
    lines.append(
        f'      <inertia ixx="{_f(inertia[0, 0])}" ixy="{_f(inertia[0, 1])}" '
        f'ixz="{_f(inertia[0, 2])}" iyy="{_f(inertia[1, 1])}" iyz="{_f(inertia[1, 2])}" '
        f'izz="{_f(inertia[2, 2])}"/>'
    )
    lines.append("    </inertial>")
    for s in shapes:
        lines += [
            "    <visual>",
            f"      {_origin(s.X_LS)}",
            f"      <geometry>{_geometry(s)}</geometry>",
            f'      <material name="{material}"/>',
            "    </visual>",
            "    <collision>",
            f"      {_origin(s.X_LS)}",
            f"      <geometry>{_geometry(s)}</geometry>",
            "    </collision>",
        ]
    lines.append("  </link>")
    return lines


def _joint_xml(
    name: str,
    kind: str,
    parent: str,
    child: str,
    X: np.ndarray,
    axis: np.ndarray | None = None,
    limits: tuple[float, float, float, float] | None = None,
) -> list[str]:
    lines = [f'  <joint name="{name}" type="{kind}">']
    lines += [f'    <parent link="{parent}"/>', f'    <child link="{child}"/>', f"    {_origin(X)}"]
    if axis is not None:
        lines.append(f'    <axis xyz="{_vec(axis)}"/>')
    if limits is not None:
        lo, hi, effort, velocity = limits
        lines.append(
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
            f'velocity="{_f(velocity)}"/>'
        )
    lines.append("  </joint>")
    return lines


def _urdf_text(arm: ArmDescription, g: GripperModel, arm_file: str, gripper_file: str) -> str:
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by handoff_core.robot_description from {arm_file} and "
        f"{gripper_file}; do not edit by hand. -->",
        f'<robot name="{arm.name}_{g.name}">',
        '  <material name="arm"><color rgba="0.25 0.27 0.3 1"/></material>',
        '  <material name="gripper"><color rgba="0.62 0.64 0.68 1"/></material>',
    ]
    lines += _link_xml(arm.links[0].name, arm.links[0].mass, arm.links[0].shapes, "arm")
    for i, (j, X) in enumerate(zip(arm.joints, dh_joint_origins(arm), strict=True)):
        parent, child = arm.links[i], arm.links[i + 1]
        lines += _joint_xml(
            j.name,
            "revolute",
            parent.name,
            child.name,
            X,
            np.array([0.0, 0.0, j.theta_sign]),
            (j.lower, j.upper, j.effort, j.velocity),
        )
        lines += _link_xml(child.name, child.mass, child.shapes, "arm")
    X_mount = dh_fixed(arm.joints[-1]) @ arm.X_nG
    lines += _joint_xml(
        f"{arm.name}_{g.name}_mount", "fixed", arm.links[-1].name, g.palm_link, X_mount
    )
    lines += _gripper_xml(g)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def build_gripper_urdf(gripper_yaml: str | Path) -> str:
    """URDF text of the gripper alone, its palm link (frame G) the root (deterministic)."""
    return gripper_urdf_text(load_gripper(gripper_yaml), Path(gripper_yaml).name)


def gripper_urdf_text(g: GripperModel, source: str | None = None) -> str:
    """URDF text of a loaded gripper alone, its palm link the root; `source` names the
    description file in the header (default: the model's)."""
    source = Path(g.source).name if source is None else source
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by handoff_core.robot_description.build_gripper_urdf from "
        f"{source}; do not edit by hand. -->",
        f'<robot name="{g.name}">',
        '  <material name="gripper"><color rgba="0.62 0.64 0.68 1"/></material>',
        *_gripper_xml(g),
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def _gripper_xml(g: GripperModel) -> list[str]:
    """The gripper's links and finger joints, its palm link first."""
    shapes_of = {link.name: [s for s in g.shapes if s.link == link.name] for link in g.links}
    lines = _link_xml(g.palm_link, g.links[0].mass, shapes_of[g.palm_link], "gripper")
    for jt in g.joints:
        child = next(link for link in g.links if link.name == jt.child)
        lines += _joint_xml(
            jt.name,
            jt.kind,
            jt.parent,
            jt.child,
            jt.X_PJ,
            jt.axis,
            (jt.lower, jt.upper, jt.effort, jt.velocity),
        )
        lines += _link_xml(child.name, child.mass, shapes_of[child.name], "gripper")
    return lines


# --------------------------------------------------------------------------- parsing


def _segment_pose(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, float]:
    """Pose of a z-axis primitive whose axis runs from p0 to p1, and its length [m]."""
    v = p1 - p0
    length = float(np.linalg.norm(v))
    z = v / length
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    return make_pose(np.column_stack([x, np.cross(z, x), z]), (p0 + p1) / 2), length


class _ArmParser(FieldReader):
    """Reads the arm YAML mapping with field-path error messages."""

    error = RobotError

    def shape(self, s: Any, link: str, where: str) -> Shape:
        kind = self.get(s, "kind", where)
        if kind == "cylinder" and "from" in s:
            r = self.number(self.get(s, "radius", where), f"{where}.radius", positive=True)
            p0 = self.vector(self.get(s, "from", where), 3, f"{where}.from")
            p1 = self.vector(self.get(s, "to", where), 3, f"{where}.to")
            if np.linalg.norm(p1 - p0) < 1e-6:
                raise self.fail(f"{where}.to", "must differ from 'from'")
            X, length = _segment_pose(p0, p1)
            return Shape(link, "cylinder", np.array([r, length]), X)
        if kind not in ("box", "cylinder"):
            raise self.fail(f"{where}.kind", f"must be 'box' or 'cylinder', got {kind!r}")
        size = self.vector(self.get(s, "size", where), 3 if kind == "box" else 2, f"{where}.size")
        if np.any(size <= 0):
            raise self.fail(f"{where}.size", "must be positive")
        xyz = self.vector(self.get(s, "xyz", where, [0, 0, 0]), 3, f"{where}.xyz")
        rpy = self.vector(self.get(s, "rpy", where, [0, 0, 0]), 3, f"{where}.rpy")
        return Shape(link, kind, size, pose_from_xyz_rpy(xyz, rpy))

    def build(self, doc: Any) -> ArmDescription:
        name = self.name(self.get(doc, "name", ""), "name")
        conv = self.get(doc, "dh_convention", "")
        if conv != "classic":
            raise self.fail("dh_convention", f"must be 'classic', got {conv!r}")
        joints = []
        for i, j in enumerate(self.seq(self.get(doc, "joints", ""), "joints")):
            w = f"joints[{i}]"
            vals = {
                k: self.number(self.get(j, k, w), f"{w}.{k}")
                for k in ("alpha", "a", "d", "theta_offset", "lower", "upper")
            }
            for k in ("velocity", "acceleration", "effort"):
                vals[k] = self.number(self.get(j, k, w), f"{w}.{k}", positive=True)
            sign = self.number(self.get(j, "theta_sign", w, 1), f"{w}.theta_sign")
            if sign not in (1.0, -1.0):
                raise self.fail(f"{w}.theta_sign", f"must be 1 or -1, got {sign}")
            if vals["upper"] <= vals["lower"]:
                raise self.fail(f"{w}.upper", f"must exceed lower ({vals['lower']})")
            joints.append(
                DhJoint(self.name(self.get(j, "name", w), f"{w}.name"), theta_sign=sign, **vals)
            )
        links = []
        for i, lk in enumerate(self.seq(self.get(doc, "links", ""), "links")):
            w = f"links[{i}]"
            lname = self.name(self.get(lk, "name", w), f"{w}.name")
            shapes = [
                self.shape(s, lname, f"{w}.shapes[{k}]")
                for k, s in enumerate(self.seq(self.get(lk, "shapes", w), f"{w}.shapes"))
            ]
            links.append(
                ArmLink(lname, self.number(self.get(lk, "mass", w), f"{w}.mass", True), shapes)
            )
        if len(links) != len(joints) + 1:
            raise self.fail(
                "links",
                f"must list the base and one link per joint ({len(joints) + 1}), got {len(links)}",
            )
        names = [j.name for j in joints] + [lk.name for lk in links]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise self.fail("joints/links", f"has duplicate names {sorted(dup)}")
        mount = self.get(doc, "gripper_mount", "")
        X_nG = pose_from_xyz_rpy(
            self.vector(self.get(mount, "xyz", "gripper_mount"), 3, "gripper_mount.xyz"),
            self.vector(self.get(mount, "rpy", "gripper_mount"), 3, "gripper_mount.rpy"),
        )
        return ArmDescription(name, self.path, joints, links, X_nG)


def main(argv: list[str] | None = None) -> int:
    """Command line: write the URDF of an arm yaml with a gripper yaml mounted."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arm_yaml")
    ap.add_argument("gripper_yaml")
    ap.add_argument("-o", "--output", required=True, help="URDF file to write")
    args = ap.parse_args(argv)
    out = write_urdf(args.arm_yaml, args.gripper_yaml, args.output)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
