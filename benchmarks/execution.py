"""One evaluation trial's execution: the time `handoff evaluate` spends per trial.

    python -m benchmarks.execution [--trials cube:1:2,sphere:1:2,small_box:1:1] [--runs 3]
                                   [--records out.json]

Each trial (object:seed:rank, the thesis method, `--replan on --placement optimize`, as
`make evaluate` runs it) is planned once (`evaluation.trial.plan_group`), then executed
`--runs` times (`evaluation.trial.run_trial`: the five phases in PyBullet). Prints the
outcome and the median, min and max wall time of the executions per trial, with the
machine's yardstick before and after. `--records` writes the trials' records without
their times (JSON), so that two code versions can be compared record for record
(`cmp`); `main()` returns 0 (figures, never pass/fail).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence

from benchmarks.hander import print_yardstick
from handoff_core.evaluation import trial
from handoff_core.evaluation.spec import TrialSpec
from handoff_core.execution.cli import stdout_to_stderr

DEFAULT_TRIALS = "cube:1:2,sphere:1:2,small_box:1:1"
"""A success, a failure after 72 receiver candidates, and a success on another object."""


def parse_trials(text: str) -> list[TrialSpec]:
    """'object:seed:rank,...' -> the thesis method's trial specs."""
    specs = []
    for item in text.split(","):
        obj, seed, rank = item.split(":")
        specs.append(
            TrialSpec(obj, "thesis", int(seed), int(rank), replan="on", placement="optimize")
        )
    return specs


def _timeless(record: object) -> object:
    """The record without what depends on the machine: times, host and process."""
    if isinstance(record, dict):
        return {
            k: _timeless(v)
            for k, v in record.items()
            if "time" not in k and k not in ("timing", "finished_at", "host", "pid")
        }
    if isinstance(record, list):
        return [_timeless(v) for v in record]
    return record


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.execution", description=__doc__)
    parser.add_argument("--trials", default=DEFAULT_TRIALS, help="object:seed:rank,...")
    parser.add_argument("--runs", type=int, default=3, help="executions per trial")
    parser.add_argument("--records", help="write the records without times to this JSON file")
    args = parser.parse_args([] if argv is None else argv)  # `python -m benchmarks execution`
    print_yardstick()
    records = {}
    print("| trial | outcome | runs | median s | min s | max s |")
    print("|---|---|---|---|---|---|")
    for spec in parse_trials(args.trials):
        with stdout_to_stderr():
            planned = trial.plan_group(spec)
        walls = []
        for _ in range(args.runs):
            t = time.perf_counter()
            with stdout_to_stderr():
                record = trial.run_trial(spec, planned)
            walls.append(time.perf_counter() - t)
        name = f"{spec.object} seed {spec.seed} rank {spec.rank}"
        records[name] = _timeless(record)
        print(
            f"| {name} | {record['failure']} | {args.runs} | {statistics.median(walls):.2f} | "
            f"{min(walls):.2f} | {max(walls):.2f} |",
            flush=True,
        )
    print_yardstick()
    if args.records:
        with open(args.records, "w") as f:
            json.dump(records, f, sort_keys=True, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
