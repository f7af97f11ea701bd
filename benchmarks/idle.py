"""The graph at rest: CPU per process while nothing is asked of it (issue 14).

Issue 14's target: the simulator at rest under 5 % of a core, joint states still at
their rate. For the whole handoff graph (`HANDOFF_NODES`: the planners, the executive,
jaco_sim_driver publishing both arms' joint states at 100 Hz and the object's pose at
50 Hz), without and with the recorder (which takes every message of those streams):

1. The graph up and ready, then `WARM_UP` s left alone (the nodes' start-up work ends).
2. `WINDOWS` windows of `WINDOW` s each: the CPU time (user + system, the process and
   its children) each process used in the window over the window's wall time.
3. Prints each process' median in % of one core and the graph's total, and the
   yardstick before and after. Every bag written goes to a temporary directory.

First, what the recorder does once a second at rest: one rewrite of a metadata.yaml
(`metadata_rewrite`).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import psutil

from benchmarks.hander import print_yardstick

WARM_UP, WINDOW, WINDOWS = 20.0, 15.0, 3
TARGET_SIMULATOR = 5.0  # issue 14: % of a core at rest
SIMULATOR = "jaco_sim_driver"


def _cpu_seconds(process: psutil.Process) -> float:
    """User + system CPU time [s] of `process` and its live children."""
    total = 0.0
    for p in (process, *process.children(recursive=True)):
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def measure(record: bool) -> dict[str, float]:
    """{process label: median % of a core at rest} for the handoff graph."""
    from handoff_bringup.lifecycle import Graph
    from handoff_bringup.specs import GraphOptions
    from handoff_ros.graph import HANDOFF_NODES

    with tempfile.TemporaryDirectory(prefix="idle-benchmark-") as tmp:
        options = replace(GraphOptions(), nodes=HANDOFF_NODES, record=record, bag_dir=Path(tmp))
        graph = Graph(options)
        try:
            graph.start()
            graph.wait_ready()
            time.sleep(WARM_UP)
            processes = {
                spec.label: psutil.Process(graph.supervisor.child(spec.label).pid)
                for spec in graph.specs
            }
            shares: dict[str, list[float]] = {label: [] for label in processes}
            for _ in range(WINDOWS):
                before = {label: _cpu_seconds(p) for label, p in processes.items()}
                start = time.monotonic()
                time.sleep(WINDOW)
                wall = time.monotonic() - start
                for label, p in processes.items():
                    shares[label].append(100.0 * (_cpu_seconds(p) - before[label]) / wall)
        finally:
            graph.stop()
    return {label: statistics.median(v) for label, v in shares.items()}


def metadata_rewrite(n_topics: int = 30, runs: int = 20) -> None:
    """One rewrite of the recorder's metadata.yaml text: `MetadataText` against one whole
    dump, for `n_topics` topics (the graph records about 30), median of `runs`."""
    from handoff_core.bag.writer import BagWriter, qos_profile, qos_profiles_to_yaml
    from handoff_core.bag.yaml_text import ROOT, MetadataText, dump_yaml

    with tempfile.TemporaryDirectory(prefix="idle-benchmark-") as tmp:
        bag = BagWriter(Path(tmp) / "bag")
        try:
            qos = qos_profiles_to_yaml([qos_profile()])
            for i in range(n_topics):
                bag.add_topic(f"/handoff/topic_{i}", "sensor_msgs/msg/JointState", qos)
                bag.write(f"/handoff/topic_{i}", "sensor_msgs/msg/JointState", b"x" * 100, i)
            bag.flush()
            info = bag._metadata(final=False)
        finally:
            bag.close()
    text = MetadataText()
    text.dump(info)  # its first dump keeps the topics' text
    for name, dump in (
        ("one whole dump", lambda: dump_yaml({ROOT: info})),
        ("MetadataText", lambda: text.dump(info)),
    ):
        times = []
        for _ in range(runs):
            start = time.perf_counter()
            dump()
            times.append(time.perf_counter() - start)
        print(
            f"  metadata.yaml of {n_topics} topics, {name}: {1e3 * statistics.median(times):.1f} ms"
        )


def main() -> None:
    print_yardstick()
    metadata_rewrite()
    print(
        f"the handoff graph at rest, {WARM_UP:.0f} s after it was ready: median of {WINDOWS} "
        f"windows of {WINDOW:.0f} s, % of one core; target: {SIMULATOR} under "
        f"{TARGET_SIMULATOR:.0f} %"
    )
    for record in (False, True):
        shares = measure(record)
        print(f"  {'with' if record else 'without'} the recorder:")
        for label, share in shares.items():
            print(f"  {label:>28} {share:6.2f} %")
        print(f"  {'total':>28} {sum(shares.values()):6.2f} %")
    print_yardstick()


if __name__ == "__main__":
    main()
