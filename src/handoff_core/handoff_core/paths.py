"""Where the configuration tree (robots, grippers, objects, scenes, parameters) is found.

Order: the HANDOFF_CONFIG_DIR environment variable; the repository's config/ when
running from a source checkout (a ``config`` directory next to a parent of this file);
``share/handoff_core/config`` of the install prefix this package was installed into
(a parent of this file: ``<prefix>/lib/pythonX.Y/site-packages/handoff_core``), which
is where colcon (isolated or merged) and pip put the config tree. No ROS environment
variable is read: the package finds its own prefix.
"""

from __future__ import annotations

import os
from pathlib import Path

from handoff_core.errors import HandoffError

_MARKER = Path("scenes") / "handoff.yaml"
_INSTALLED = Path("share") / "handoff_core" / "config"


def config_dir() -> Path:
    """The configuration directory, or HandoffError saying where it was looked for."""
    env = os.environ.get("HANDOFF_CONFIG_DIR")
    if env:
        path = Path(env)
        if (path / _MARKER).is_file():
            return path
        raise HandoffError(f"HANDOFF_CONFIG_DIR={env} does not contain {_MARKER}")
    parents = Path(__file__).resolve().parents
    searched = [parent / "config" for parent in parents]
    searched += [parent / _INSTALLED for parent in parents]
    for candidate in searched:
        if (candidate / _MARKER).is_file():
            return candidate
    raise HandoffError(
        "configuration directory not found (set HANDOFF_CONFIG_DIR); looked in "
        + ", ".join(str(p) for p in searched)
    )


def config_path(relative: str | os.PathLike[str]) -> Path:
    """Resolve a path given relative to the configuration directory; absolute paths pass."""
    path = Path(relative)
    if path.is_absolute() or path.exists():
        return path
    return config_dir() / path
