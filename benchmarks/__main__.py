"""`python -m benchmarks [section ...]`: print the benchmark figures of each section."""

from __future__ import annotations

import argparse
import importlib
import sys
import time

SECTIONS = (
    "startup",
    "hander",
    "ik",
    "receiver",
    "graph",
    "idle",
    "streams",
    "motion",
    "trial",
    "driver",
    "handoff",
    "execution",
    "replan",
    "mesh",
    "scenes",
    "threads",
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("sections", nargs="*", metavar="section", help=", ".join(SECTIONS))
    args = parser.parse_args(argv)
    unknown = sorted(set(args.sections) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown sections {unknown}; choose from {', '.join(SECTIONS)}")
    for name in args.sections or SECTIONS:
        try:
            module = importlib.import_module(f"benchmarks.{name}")
        except ModuleNotFoundError as exc:
            print(f"== {name}: not available ({exc})")
            continue
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        module.main()
        print(f"   ({name}: {time.perf_counter() - start:.1f} s)\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
