"""Child processes of the bring-up: start, capture output, notice deaths, stop in order.

ROS-free. Each child runs in a session of its own, so a Ctrl-C at the terminal reaches
only the supervisor, which then stops the children one by one in reverse start order
(the recorder, started first, stops last and keeps every message the others sent):
SIGINT, then SIGTERM after `stop_timeout`, then SIGKILL. On Linux every child also gets
SIGTERM if the supervisor itself dies (PR_SET_PDEATHSIG), so no node outlives it.

A child's output (stdout and stderr) goes to `<log_dir>/<label>.log`, to an in-memory
tail of its last lines (for death reports) and, optionally, to a stream with a
`[label]` prefix.
"""

from __future__ import annotations

import collections
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

TAIL_LINES = 200
REPORT_LINES = 15
_PR_SET_PDEATHSIG = 1


class SupervisorError(RuntimeError):
    """A child cannot be started (missing executable, bad label)."""


@dataclass(frozen=True)
class ChildExit:
    """How a child ended: return code (negative: killed by that signal) and its last lines.

    `expected` is true when the supervisor had asked it to stop.
    """

    label: str
    returncode: int
    expected: bool
    last_lines: tuple[str, ...]

    def describe(self, lines: int = REPORT_LINES) -> str:
        """One paragraph: who, how, and the last `lines` lines of its output."""
        rc = self.returncode
        how = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit status {rc}"
        what = "stopped" if self.expected else "died"
        tail = self.last_lines[-lines:] if lines > 0 else ()
        text = f"{self.label} {what} ({how})"
        if tail:
            text += "; last output:\n" + "\n".join(f"    {line}" for line in tail)
        return text


def _child_setup() -> None:
    """In the child before exec: ask for SIGTERM when the parent dies (Linux only)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def child_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of the children: the caller's, with unbuffered, uncoloured logs."""
    env = dict(os.environ if base is None else base)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


class Child:
    """One running child process and the thread that copies its output."""

    def __init__(
        self,
        label: str,
        command: Sequence[str],
        log_path: Path,
        env: dict[str, str],
        cwd: Path | None,
        echo: TextIO | None,
        append: bool = False,
    ) -> None:
        self.label = label
        self.command = list(command)
        self.log_path = log_path
        self.stop_requested = False
        self._tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self._echo = echo
        self._lock = threading.Lock()
        self._listeners: list[Callable[[str, str], None]] = []
        self._log = log_path.open("a" if append else "w", encoding="utf-8")
        try:
            self.proc = subprocess.Popen(
                self.command,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                cwd=cwd,
                start_new_session=True,
                preexec_fn=_child_setup if sys.platform.startswith("linux") else None,
            )
        except OSError as exc:
            self._log.close()
            raise SupervisorError(f"cannot start {label} ({self.command[0]}): {exc}") from exc
        self._reader = threading.Thread(target=self._copy, name=f"log:{label}", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def add_listener(self, listener: Callable[[str, str], None]) -> None:
        """Call `listener(label, line)` for every further output line (from the reader thread)."""
        with self._lock:
            self._listeners.append(listener)

    def _copy(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b""):
            line = raw.decode("utf-8", errors="replace").rstrip("\n")
            with self._lock:
                self._tail.append(line)
                self._log.write(line + "\n")
                self._log.flush()
                listeners = list(self._listeners)
            if self._echo is not None:
                try:
                    self._echo.write(f"[{self.label}] {line}\n")
                    self._echo.flush()
                except (OSError, ValueError):
                    pass
            for listener in listeners:
                listener(self.label, line)
        self.proc.stdout.close()

    def tail(self, lines: int = TAIL_LINES) -> tuple[str, ...]:
        """The last `lines` output lines seen so far."""
        with self._lock:
            return tuple(self._tail)[-lines:]

    def output(self) -> str:
        """Everything the child wrote so far (from its log file)."""
        with self._lock:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def finish(self) -> ChildExit:
        """Wait for the output to be copied; the exit record (the process must have ended)."""
        rc = self.proc.wait()
        self._reader.join(timeout=5.0)
        with self._lock:
            if not self._log.closed:
                self._log.close()
        return ChildExit(self.label, rc, self.stop_requested, self.tail())

    def signal(self, sig: int) -> None:
        """Send `sig` to the child's process group (the node and anything it started)."""
        if self.proc.poll() is not None:
            return
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass
        except PermissionError:
            self.proc.send_signal(sig)


class Supervisor:
    """Starts children, reports the ones that die, stops all in reverse start order."""

    def __init__(
        self,
        log_dir: Path,
        *,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
        echo: TextIO | None = None,
        stop_timeout: float = 10.0,
    ) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = child_environment(env)
        self.cwd = cwd
        self.echo = echo
        self.stop_timeout = stop_timeout
        self.children: list[Child] = []
        self.exits: dict[str, ChildExit] = {}
        self.restarts: dict[str, int] = {}
        """How many times each child was restarted (`restart`)."""
        self._reported: set[str] = set()

    def start(self, label: str, command: Sequence[str]) -> Child:
        """Start one child (labels are unique: they name the log file)."""
        if any(c.label == label for c in self.children):
            raise SupervisorError(f"a child named {label!r} is already running")
        child = Child(label, command, self.log_dir / f"{label}.log", self.env, self.cwd, self.echo)
        self.children.append(child)
        return child

    def restart(self, label: str) -> Child:
        """Start the dead child `label` again with its command, in its place in the start
        order; its log file goes on. SupervisorError if it is still running."""
        old = self.child(label)
        if old.alive():
            raise SupervisorError(f"{label} is still running")
        self._collect()
        child = Child(label, old.command, old.log_path, self.env, self.cwd, self.echo, append=True)
        self.children[self.children.index(old)] = child
        self.exits.pop(label, None)
        self._reported.discard(label)
        self.restarts[label] = self.restarts.get(label, 0) + 1
        return child

    def child(self, label: str) -> Child:
        """The child named `label`; KeyError listing the names otherwise."""
        for c in self.children:
            if c.label == label:
                return c
        raise KeyError(f"no child {label!r}; children: {[c.label for c in self.children]}")

    def _collect(self) -> None:
        for child in self.children:
            if child.label not in self.exits and not child.alive():
                self.exits[child.label] = child.finish()

    def poll(self) -> list[ChildExit]:
        """Children that died (without being asked to stop) since the last poll."""
        self._collect()
        new = [
            e for label, e in self.exits.items() if label not in self._reported and not e.expected
        ]
        self._reported.update(e.label for e in new)
        return new

    def dead(self) -> list[ChildExit]:
        """Every child that died without being asked to stop, in start order."""
        self._collect()
        return [
            self.exits[c.label]
            for c in self.children
            if c.label in self.exits and not self.exits[c.label].expected
        ]

    def running(self) -> list[str]:
        """Labels of the children still running, in start order."""
        return [c.label for c in self.children if c.alive()]

    def stop(self, labels: Iterable[str] | None = None) -> list[ChildExit]:
        """Stop children (all by default) one by one in reverse start order; their exits.

        Each gets SIGINT, SIGTERM after `stop_timeout` s, SIGKILL after as long again.
        """
        wanted = None if labels is None else set(labels)
        for child in reversed(self.children):
            if wanted is not None and child.label not in wanted:
                continue
            if child.label in self.exits:
                continue
            if child.alive():
                child.stop_requested = True
                self._terminate(child)
            self.exits[child.label] = child.finish()
        return [self.exits[c.label] for c in self.children if c.label in self.exits]

    def _terminate(self, child: Child) -> None:
        for sig, wait in (
            (signal.SIGINT, self.stop_timeout),
            (signal.SIGTERM, self.stop_timeout),
            (signal.SIGKILL, None),
        ):
            child.signal(sig)
            try:
                child.proc.wait(timeout=wait)
                return
            except subprocess.TimeoutExpired:
                continue

    def kill(self, label: str, sig: int = signal.SIGKILL) -> None:
        """Send `sig` to one child, as a fault would (it is reported as died)."""
        self.child(label).signal(sig)


def wait_until(
    condition: Callable[[], bool],
    timeout: float,
    *,
    period: float = 0.1,
    abort: Callable[[], None] | None = None,
) -> bool:
    """Poll `condition` until it holds (True) or `timeout` s pass (False).

    `abort()` runs every period and may raise to give up early (e.g. a child died).
    """
    deadline = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if abort is not None:
            abort()
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)
