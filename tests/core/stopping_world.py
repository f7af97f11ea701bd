"""A test world that ends an executed handoff with an error as a given phase begins."""

from __future__ import annotations

from handoff_core.errors import HandoffError


class StopsAtPhase:
    """The in-process world (`SimWorldPort`), raising HandoffError(`message`) when phase
    `phase` begins, as a driver that died or a cancel would; everything else passes
    through to the wrapped world."""

    def __init__(self, world, phase: str, message: str) -> None:
        self._world, self._phase, self._message = world, phase, message

    def __getattr__(self, name):
        return getattr(self._world, name)

    @property
    def time(self) -> float:
        return self._world.time

    def begin_phase(self, name: str) -> None:
        self._world.begin_phase(name)
        if name == self._phase:
            raise HandoffError(self._message)
