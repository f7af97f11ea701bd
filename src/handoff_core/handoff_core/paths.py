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
    """Resolve a path given relative to the configuration directory; absolute paths pass.

    `package://<python package>/<path>` names a file that an installed Python package
    ships (package data, e.g. pybullet_data's robots), found at run time.
    """
    text = os.fspath(relative)
    if isinstance(text, str) and text.startswith("package://"):
        return package_data_path(text)
    path = Path(relative)
    if path.is_absolute() or path.exists():
        return path
    return config_dir() / path


def package_data_path(url: str) -> Path:
    """The file `package://<python package>/<path>` inside that installed package;
    HandoffError when the package is not installed."""
    import importlib.util

    package, _, rest = url[len("package://") :].partition("/")
    spec = importlib.util.find_spec(package) if package.isidentifier() else None
    if spec is None or not spec.submodule_search_locations:
        raise HandoffError(f"{url}: Python package {package!r} is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / rest
