"""Reading description files (gripper, arm YAML) with errors that name the file and field."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from handoff_core.errors import HandoffError
from handoff_core.transforms import pose_from_xyz_rpy


def read_yaml_mapping(path: Path, error: type[HandoffError], what: str) -> dict:
    """The top-level mapping of the YAML description file `path`.

    Raises `error` naming the file when it is missing, not YAML, or not a mapping;
    `what` names the kind of file ("gripper description", "arm description").
    """
    if not path.is_file():
        raise error(f"{what} {path} does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise error(f"{path}: top level must be a mapping")
    return doc


class FieldReader:
    """Typed access to a parsed YAML document; raises `error` naming `path` and the field."""

    error: type[HandoffError] = HandoffError

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, msg: str) -> HandoffError:
        return self.error(f"{self.path}: field '{where}' {msg}")

    def get(self, d: Any, key: str, where: str, default: Any = ...) -> Any:
        if not isinstance(d, dict):
            raise self.fail(where or "<top level>", "must be a mapping")
        if key not in d:
            if default is ...:
                raise self.fail(f"{where}.{key}" if where else key, "is missing")
            return default
        return d[key]

    def number(self, v: Any, where: str, positive: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(where, f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(where, f"must be > 0, got {v!r}")
        return float(v)

    def flag(self, v: Any, where: str) -> bool:
        if not isinstance(v, bool):
            raise self.fail(where, f"must be true or false, got {v!r}")
        return v

    def vector(self, v: Any, n: int, where: str, positive: bool = False) -> np.ndarray:
        if not isinstance(v, list | tuple) or len(v) != n:
            raise self.fail(where, f"must be a list of {n} numbers, got {v!r}")
        return np.array([self.number(x, f"{where}[{i}]", positive) for i, x in enumerate(v)])

    def name(self, v: Any, where: str) -> str:
        if not isinstance(v, str) or not v.strip():
            raise self.fail(where, f"must be a non-empty string, got {v!r}")
        return v

    def seq(self, v: Any, where: str) -> list:
        if not isinstance(v, list) or not v:
            raise self.fail(where, "must be a non-empty list")
        return v

    def pose(self, d: Any, where: str) -> np.ndarray:
        """{xyz: [m], rpy: [rad]} (URDF convention, both optional) as a 4x4 pose."""
        xyz = self.vector(self.get(d, "xyz", where, [0.0, 0.0, 0.0]), 3, f"{where}.xyz")
        rpy = self.vector(self.get(d, "rpy", where, [0.0, 0.0, 0.0]), 3, f"{where}.rpy")
        return pose_from_xyz_rpy(xyz, rpy)
