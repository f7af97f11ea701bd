"""Declare a node's parameters from one table of (name, default, description, range).

The grasp planners' tunables take their ranges from `handoff_core.params.RANGES`
(`search_specs`, `weight_specs`), so a value a node accepts is one the core accepts;
`ros_name` maps a core field onto the node's parameter name (n_iterations ->
n_hander / n_receiver, k -> k_hander / k_receiver) and `in_ros_names` names a
refused field in the node's terms.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node

from handoff_core.errors import PlanningError
from handoff_core.heuristics import HeuristicWeights
from handoff_core.mesh_policy import (
    DEFAULT_MAX_FACES,
    DEFAULT_MAX_FILE_BYTES,
    DEFAULT_MAX_VERTICES,
    MeshPolicy,
    default_roots,
)
from handoff_core.params import RANGES, ParameterError, SearchParams


@dataclass(frozen=True)
class ParameterSpec:
    """A declared parameter: default value, description, optional inclusive range, optional
    `choices` (the values a string parameter may take), `read_only` for one that only
    counts at start (a set at run time is then refused, not silently ignored), and
    `nan_allowed` for a float whose NaN means "not set" (e.g. "from the scene") and whose
    other values must lie in the range."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    nan_allowed: bool = False


def start_only(specs: Sequence[ParameterSpec], live: Collection[str] = ()) -> list[ParameterSpec]:
    """`specs` made read-only, except those named in `live`: the parameters of a node that
    reads them once, at start (a set at run time is refused with rclpy's reason)."""
    return [spec if spec.name in live else replace(spec, read_only=True) for spec in specs]


def refused_value(spec: ParameterSpec, value: Any) -> str:
    """Why `value` is refused for a parameter with choices or a NaN-allowed range ("": it
    is not)."""
    if spec.choices and value not in spec.choices:
        return f"{spec.name} must be one of {list(spec.choices)}, got {value!r}"
    in_range = isinstance(value, float) and (math.isnan(value) or spec.low <= value <= spec.high)
    if spec.nan_allowed and not in_range:
        return f"{spec.name} must be NaN or in [{spec.low:g}, {spec.high:g}], got {value!r}"
    return ""


def check_values(params: list, specs: Mapping[str, ParameterSpec]) -> SetParametersResult:
    """A set-parameters callback refusing the values `refused_value` refuses."""
    for param in params:
        spec = specs.get(param.name)
        reason = refused_value(spec, param.value) if spec is not None else ""
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    return SetParametersResult(successful=True)


def declare(node: Node, specs: list[ParameterSpec]) -> None:
    """Declare every parameter with its description and range, and refuse out-of-range sets
    (ranges by the descriptors; choices and NaN-allowed ranges by a set-parameters callback,
    which checks the start values too; read-only ones by rclpy)."""
    checked = {spec.name: spec for spec in specs if spec.choices or spec.nan_allowed}
    if checked:
        node.add_on_set_parameters_callback(lambda ps: check_values(ps, checked))
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.choices:
            descriptor.additional_constraints = f"one of {list(spec.choices)}"
        if spec.nan_allowed:
            descriptor.additional_constraints = f"NaN or in [{spec.low:g}, {spec.high:g}]"
        elif spec.low is not None and spec.high is not None:
            if isinstance(spec.default, bool):
                pass
            elif isinstance(spec.default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)
                ]
            elif isinstance(spec.default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))
                ]
        node.declare_parameter(spec.name, spec.default, descriptor)


def values(node: Node, specs: list[ParameterSpec]) -> dict[str, Any]:
    """Current values of the declared parameters, by name."""
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}


def declared_values(node: Node, specs: list[ParameterSpec]) -> dict[str, Any]:
    """`declare` the parameters, then their `values` (a node's first lines)."""
    declare(node, specs)
    return values(node, specs)


def accept_all(_params: list) -> SetParametersResult:
    """A set-parameters callback that accepts (ranges are enforced by the descriptors)."""
    return SetParametersResult(successful=True)


def declared_value(
    node: Node, name: str, default: Any, description: str, read_only: bool = False
) -> Any:
    """Declare one parameter with a description and return its value (None if unset)."""
    node.declare_parameter(
        name, default, ParameterDescriptor(description=description, read_only=read_only)
    )
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


SEARCH_DESCRIPTIONS = {
    "n_iterations": "Annealing iterations, {n}.",
    "k": "Grasps kept and re-ranked by the GWS, {k}.",
    "n_chains": "Annealing chains evaluated as one batch.",
    "seed": "Seed of the annealer (same seed, same plan).",
    "vertex_k": "Nearest vertices summed in c_v (eq 3.4).",
    "ik_check_interval": "Iterations between IK checks (§3.2.2).",
    "gws_mu": "Coulomb friction coefficient of the GWS cones.",
    "gws_cone_edges": "Edges approximating each friction cone.",
    "min_rim_margin": "Receiving grasps whose pads lie closer than this to an edge of the "
    "object's faces are refused [m] (rim margin, handoff_core.contact_margin); 0: none.",
    "sweep_clearance": "Receiving grasps whose fingers, closing from their pre-shape, or "
    "the hander's, opening to let go, come nearer than this to the other gripper are "
    "refused [m] (COLLISION_WITH_HANDER; handoff_core.finger_sweep); 0: only penetration.",
    "max_tip_fingers": "Closed grasps in which more under-actuated fingers than this touch "
    "the object with their tips alone (no contact on the proximal phalanx) are refused "
    "(TIP_GRIP; handoff_core.tip_grip); the finger count or more: none.",
}
"""Description of each core search tunable a node declares ({n}, {k}: the role's symbols)."""
ROLE_SYMBOLS = {"hander": ("n_h", "K_h"), "receiver": ("n_r", "K_r")}
WEIGHT_DESCRIPTIONS = {
    "k_d": "c_d, contact distance (eq 3.1) [1/m]",
    "k_a": "c_a, normal angle (eq 3.1) [1/rad]",
    "k_c": "c_v, vertex proximity (eq 3.1) [1/m]",
    "k_o": "c_o, opposing surfaces (eq 3.1) [1/rad]",
    "k_dg": "c_dg, gripper distance (eq 3.7) [1/m]",
    "k_ag": "c_ag, gripper angle (eq 3.8) [1/rad]",
}
WEIGHT_RANGE = (0.0, 1e6)
"""Declared range of the heuristic weights (the core requires finite values >= 0)."""


def ros_name(field: str, role: str) -> str:
    """The node parameter of core field `field` for `role` ("hander" or "receiver")."""
    return {"n_iterations": f"n_{role}", "k": f"k_{role}"}.get(field, field)


def search_specs(defaults: SearchParams, role: str, fields: Sequence[str]) -> list[ParameterSpec]:
    """ParameterSpecs of the core search `fields`, with the core defaults and `RANGES`."""
    n, k = ROLE_SYMBOLS[role]
    return [
        ParameterSpec(
            ros_name(f, role),
            getattr(defaults, f),
            SEARCH_DESCRIPTIONS[f].format(n=n, k=k),
            *RANGES[f],
        )
        for f in fields
    ]


def weight_specs(names: Sequence[str]) -> list[ParameterSpec]:
    """ParameterSpecs of the heuristic weights `names` (HeuristicWeights fields)."""
    defaults = HeuristicWeights()
    return [
        ParameterSpec(
            name, getattr(defaults, name), f"Weight of {WEIGHT_DESCRIPTIONS[name]}.", *WEIGHT_RANGE
        )
        for name in names
    ]


def search_values(p: Mapping[str, Any], role: str, fields: Sequence[str]) -> dict[str, Any]:
    """Core keyword arguments {field: value} of the declared parameters `p` of `role`."""
    return {f: p[ros_name(f, role)] for f in fields}


def weights_from(p: Mapping[str, Any], names: Sequence[str]) -> HeuristicWeights:
    """HeuristicWeights of the declared weight parameters `names` (others default)."""
    return HeuristicWeights(**{name: p[name] for name in names})


def in_ros_names(exc: ParameterError, role: str) -> PlanningError:
    """The refusal `exc` naming the node's parameter (or request field) too."""
    return PlanningError(f"parameter {ros_name(exc.name, role)}: {exc}")


def mesh_policy_specs() -> list[ParameterSpec]:
    """The parameters of a node's `handoff_core.mesh_policy.MeshPolicy`."""
    return [
        ParameterSpec(
            "mesh_roots",
            default_roots(),
            "Directories whose files a request may name as object.mesh_path (symlinks and "
            "'..' resolved); default: the config directory and ~/.local/share/handoff.",
        ),
        ParameterSpec(
            "max_mesh_file_bytes",
            DEFAULT_MAX_FILE_BYTES,
            "Largest mesh file a request may name [bytes].",
            1,
            2**40,
        ),
        ParameterSpec(
            "max_mesh_faces",
            DEFAULT_MAX_FACES,
            "Largest mesh, inline or file [triangles].",
            1,
            10**8,
        ),
        ParameterSpec(
            "max_mesh_vertices", DEFAULT_MAX_VERTICES, "Largest inline mesh [vertices].", 1, 10**8
        ),
    ]


def mesh_policy_from(p: Mapping[str, Any]) -> MeshPolicy:
    """The MeshPolicy of the declared `mesh_policy_specs` values `p`."""
    return MeshPolicy.of(
        [str(r) for r in p["mesh_roots"]],
        int(p["max_mesh_file_bytes"]),
        int(p["max_mesh_faces"]),
        int(p["max_mesh_vertices"]),
    )
