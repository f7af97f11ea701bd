"""The install prefixes of the sourced ROS workspace (``AMENT_PREFIX_PATH``).

The ROS side reads the environment here and hands the prefixes to the ROS-free core
(e.g. :class:`handoff_core.bag.writer.BagWriter`'s message-definition search), which
never reads ROS environment variables itself.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path


def ament_prefixes(environ: Mapping[str, str] | None = None) -> list[Path]:
    """The prefixes of ``AMENT_PREFIX_PATH``, in order (empty entries skipped)."""
    env = os.environ if environ is None else environ
    return [Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def ros_distro(environ: Mapping[str, str] | None = None) -> str | None:
    """``ROS_DISTRO`` of the sourced installation, None if unset."""
    env = os.environ if environ is None else environ
    return env.get("ROS_DISTRO") or None
