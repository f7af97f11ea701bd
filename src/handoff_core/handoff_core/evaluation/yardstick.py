"""The machine's yardstick (`shared/tools/yardstick.py` beside the repository), if present.

Figures measured on one machine are compared with another's by dividing by the
yardstick `total` [s] of the same run (the issue's targets are stated for 0.25 s).
The tool lives outside the repository: it is looked for in `shared/tools/` of the
current directory and of every parent of it and of this package; None when absent.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

RELATIVE = Path("shared") / "tools" / "yardstick.py"
REFERENCE_YARDSTICK = 0.25
"""s: the yardstick of the machine the issue's 60-minute target is stated for."""


def find_tool() -> Path | None:
    """The yardstick script, or None."""
    for start in (Path.cwd(), Path(__file__).resolve()):
        for d in (start, *start.parents):
            if (d / RELATIVE).is_file():
                return d / RELATIVE
    return None


def yardstick() -> float | None:
    """The yardstick `total` [s] measured now, or None without the tool."""
    path = find_tool()
    if path is None:
        return None
    spec = importlib.util.spec_from_file_location("yardstick", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return float(module.yardstick()["total"])
