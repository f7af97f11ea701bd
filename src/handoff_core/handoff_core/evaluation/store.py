"""The results of an evaluation on disk: `DIR/results.jsonl` and `DIR/plans/`.

One JSON object per finished trial, one line each, appended and flushed to disk as the
trial ends and never rewritten: a run killed at any moment loses only the trials not
yet finished, and a run started again on the same directory skips every trial already
in the file (`done`). `DIR/runs.jsonl` gets one line per run (when, how many trials,
workers, wall time, the machine's yardstick). A line cut short by a kill (no final
newline, or closed off by the next append: no valid JSON) is ignored when reading. Plans are
written whole to a temporary file and renamed, one per (object, method, seed).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from handoff_core.evaluation.spec import EvaluationError, TrialSpec

RESULTS = "results.jsonl"
RUNS = "runs.jsonl"
PLANS = "plans"


def trial_key(record: dict) -> tuple[str, str, int, int]:
    """(object, method, seed, rank) of a stored trial record."""
    return (record["object"], record["method"], int(record["seed"]), int(record["rank"]))


class ResultStore:
    """The results directory `root` (created when missing)."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        try:
            (self.root / PLANS).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EvaluationError(
                f"cannot use {self.root} as the results directory: {exc}"
            ) from None
        self.path = self.root / RESULTS

    def records(self) -> Iterator[dict]:
        """Every complete trial record in file order; lines a kill cut short are skipped."""
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            for line in f:
                try:
                    record = json.loads(line)
                except ValueError:
                    continue  # a torn line (closed off by a later append, or the last one)
                if isinstance(record, dict) and line.endswith(b"\n"):
                    yield record

    def done(self) -> set[tuple[str, str, int, int]]:
        """The keys of the trials already recorded."""
        return {trial_key(r) for r in self.records()}

    def check_resumable(self, specs: Iterable[TrialSpec]) -> None:
        """EvaluationError when a trial of `specs` is already stored with other settings
        (budget, scene, re-plan or placement): resuming would mix two experiments."""
        wanted = {s.key: s for s in specs}
        for record in self.records():
            spec = wanted.get(trial_key(record))
            differences = [] if spec is None else spec.differences(record)
            if differences:
                o, m, seed, rank = spec.key
                raise EvaluationError(
                    f"{self.path} holds {m} {o} seed {seed} rank {rank} with "
                    f"{', '.join(differences)}: give another --out for these settings"
                )

    def append(self, record: dict) -> None:
        """Append one trial record as a line, flushed and synced to disk."""
        text = json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n"
        with self.path.open("ab") as f:
            if f.tell() > 0 and not self._ends_with_newline():
                f.write(b"\n")  # close off a line a kill cut short
            f.write(text.encode())
            f.flush()
            os.fsync(f.fileno())

    def append_run(self, run: dict) -> None:
        """Append the summary of one run (invocation) to runs.jsonl."""
        with (self.root / RUNS).open("a") as f:
            f.write(json.dumps(run, allow_nan=False) + "\n")

    def runs(self) -> list[dict]:
        """The run summaries, oldest first."""
        path = self.root / RUNS
        if not path.exists():
            return []
        lines = path.read_text().splitlines()
        return [json.loads(line) for line in lines if line.strip().endswith("}")]

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as f:
            f.seek(-1, os.SEEK_END)
            return f.read(1) == b"\n"

    def plan_path(self, spec: TrialSpec) -> Path:
        """Where the plan of spec's group is kept."""
        name = f"{spec.object}__{spec.method}__seed{spec.seed}.json"
        return self.root / PLANS / name.replace(os.sep, "_")

    def write_plan(self, spec: TrialSpec, document: dict) -> Path:
        """Write the plan document of spec's group (atomically); returns its path."""
        path = self.plan_path(spec)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(document, indent=1, allow_nan=False))
        os.replace(tmp, path)
        return path
