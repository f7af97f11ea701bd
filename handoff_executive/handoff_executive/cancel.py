"""Cancelling an executed handoff: every port call checks the goal's cancel flag first."""

from __future__ import annotations

import threading
from typing import Any

from handoff_ros.calls import CallCancelledError


class HandoffCancelledError(CallCancelledError):
    """The goal was cancelled: the handoff stops at the next port call."""


class Cancellable:
    """A port (world or motion) whose every method raises HandoffCancelledError once
    `cancel` is set, before and after the call (an arm motion cancelled meanwhile ends
    early: the call returns, then this raises)."""

    def __init__(self, port: Any, cancel: threading.Event) -> None:
        self._port = port
        self._cancel = cancel

    def _check(self) -> None:
        if self._cancel.is_set():
            raise HandoffCancelledError("the goal was cancelled")

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._port, name)
        if not callable(attr):
            self._check()
            return attr

        def call(*args, **kwargs):
            self._check()
            try:
                out = attr(*args, **kwargs)
            except CallCancelledError as exc:
                raise HandoffCancelledError(str(exc)) from None
            self._check()
            return out

        return call
