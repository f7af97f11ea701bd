"""Which mesh files a node may open on a requester's behalf, and how big a mesh may be.

A request that names a mesh file makes the node read a file of its own file system, so a
node only reads regular files whose real path (symlinks and ``..`` resolved) lies under
one of its `roots` directories, and at most `max_file_bytes` long; any other path is
refused with the reason (outside the roots, through a symlink or a ``..`` escape, not a
regular file, too large). Relative paths are looked up under each root in turn. Inline
meshes are limited to `max_faces` triangles and `max_vertices` vertices before any
processing; a mesh read from a file to `max_faces` triangles once read, before any
repair (`objects.load_object(..., max_faces=)`). The default roots are the configuration
directory (`paths.config_dir`) and the user's data directory,
``$XDG_DATA_HOME/handoff`` or ``~/.local/share/handoff``.

The `handoff` CLI opens the files its own user names and applies no policy.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from handoff_core import objects
from handoff_core.errors import HandoffError, ObjectError
from handoff_core.paths import config_dir

DEFAULT_MAX_FILE_BYTES = 64 * 1024 * 1024
"""Largest mesh file a node reads [bytes] (64 MiB: ~1.3 million binary STL triangles)."""
DEFAULT_MAX_FACES = objects.DEFAULT_MAX_FACES
"""Largest mesh, inline or read from a file, in triangles (the heuristics' hash grid stays
below ~1 s to build; a repair stays within seconds)."""
DEFAULT_MAX_VERTICES = 200_000
"""Largest inline mesh, in vertices."""


def user_data_dir() -> Path:
    """The user's data directory for meshes: $XDG_DATA_HOME/handoff or ~/.local/share/handoff."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "handoff"


def default_roots() -> list[str]:
    """The default mesh roots: the configuration directory, then the user's data directory."""
    roots = []
    with contextlib.suppress(HandoffError):  # no config tree: only the user's directory
        roots.append(str(config_dir()))
    roots.append(str(user_data_dir()))
    return roots


@dataclass(frozen=True)
class MeshPolicy:
    """Mesh roots and size limits of a node (see the module docstring)."""

    roots: tuple[str, ...]
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES
    max_faces: int = DEFAULT_MAX_FACES
    max_vertices: int = DEFAULT_MAX_VERTICES

    @classmethod
    def default(cls) -> MeshPolicy:
        return cls(tuple(default_roots()))

    @classmethod
    def of(
        cls,
        roots: Sequence[str],
        max_file_bytes: int = DEFAULT_MAX_FILE_BYTES,
        max_faces: int = DEFAULT_MAX_FACES,
        max_vertices: int = DEFAULT_MAX_VERTICES,
    ) -> MeshPolicy:
        """A policy of `roots` (empty: `default_roots()`) and the limits."""
        return cls(tuple(roots) or tuple(default_roots()), max_file_bytes, max_faces, max_vertices)

    def _real_roots(self) -> list[Path]:
        return [Path(os.path.realpath(r)) for r in self.roots if r]

    def resolve(self, path: str) -> Path:
        """The real path of mesh file `path` if the policy allows reading it, else ObjectError."""
        if not path or "\x00" in path:
            raise ObjectError("object.mesh_path is empty or has a NUL character")
        given = Path(path)
        roots = self._real_roots()
        if not roots:
            raise ObjectError("no mesh_roots configured: this node reads no mesh files")
        candidates = [given] if given.is_absolute() else [root / given for root in roots]
        candidate = next((c for c in candidates if os.path.lexists(c)), candidates[0])
        real = Path(os.path.realpath(candidate))
        if not any(real.is_relative_to(root) for root in roots):
            how = (
                " through a symlink"
                if any(p.is_symlink() for p in [candidate, *candidate.parents])
                else " through '..'"
                if ".." in given.parts
                else ""
            )
            raise ObjectError(
                f"object mesh file {path} resolves to {real}{how}, outside the node's "
                f"mesh_roots ({', '.join(map(str, roots))}): refused"
            )
        if not real.exists():
            raise ObjectError(
                f"object mesh file not found: {path}"
                + ("" if given.is_absolute() else f" (looked under {', '.join(map(str, roots))})")
            )
        try:
            info = real.stat()
        except OSError as exc:
            raise ObjectError(f"object mesh file {path}: {exc.strerror}") from exc
        if not stat.S_ISREG(info.st_mode):
            raise ObjectError(f"object mesh file {path} is not a regular file")
        if info.st_size > self.max_file_bytes:
            raise ObjectError(
                f"object mesh file {path} has {info.st_size} bytes, more than the node's "
                f"limit max_mesh_file_bytes = {self.max_file_bytes}"
            )
        return real

    def check_inline(self, n_vertices: int, n_faces: int) -> None:
        """ObjectError if an inline mesh of `n_vertices` and `n_faces` exceeds the limits."""
        if n_faces > self.max_faces:
            raise ObjectError(
                f"inline mesh has {n_faces} faces, more than the node's limit "
                f"max_mesh_faces = {self.max_faces}"
            )
        if n_vertices > self.max_vertices:
            raise ObjectError(
                f"inline mesh has {n_vertices} vertices, more than the node's limit "
                f"max_mesh_vertices = {self.max_vertices}"
            )
