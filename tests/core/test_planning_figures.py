"""handoff_core.evaluation.planning_figures: thesis Figs 5.1-5.3.

The best-cost trace of the hander's annealing is non-increasing and ends at the plan's
best cost; a tiny grid writes planning.jsonl (resumed, not repeated) and the three PNGs
at their sizes; eq 5.1's fit is exact on synthetic times; the report's numbers are the
data's. About 10 s of CPU: one arm-less hander plan of 1000 iterations, one trace of
1000 and three timed plans of at most 600 iterations (K <= 2) plus a warm-up plan of 200.
"""

from __future__ import annotations

import itertools
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from handoff_core.annealing import anneal, recording
from handoff_core.cli import main
from handoff_core.evaluation import planning_figures as pf
from handoff_core.evaluation.report import write_report
from handoff_core.evaluation.spec import EvaluationError
from handoff_core.evaluation.store import ResultStore
from handoff_core.hander_planner import HanderPlanner


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


def _row(markdown: str, first_cell: str) -> list[str]:
    """The cells of the markdown table row whose first cell is `first_cell`."""
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first_cell:
            return cells
    raise AssertionError(f"no row {first_cell!r}")


def test_trace_non_increasing_and_ends_at_the_plans_best_cost() -> None:
    setup = pf.PlannerSetup(pf.DEFAULT_SCENE)
    full = setup.hander
    # Without an arm there is no IK avoid list: the plan's best candidate is the best state
    # the annealer ever saw, so its cost is where the trace ends.
    setup.hander = HanderPlanner(full.gripper, None, full.table, full.X_WB)
    record = pf.measure_trace(pf.TraceSpec("cube", 1, n_iterations=1000, step=250), setup)
    assert record["iterations"] == [32, 250, 500, 750, 1000]
    best = record["best"]
    assert all(b is not None for b in best)
    assert all(later <= earlier for earlier, later in itertools.pairwise(best))
    assert best[0] > best[-1]  # the annealing improved on its random start
    assert best[-1] == record["plan_best_cost"]


def test_recording_collects_every_run_and_only_inside_the_context() -> None:
    def cost(s: np.ndarray) -> np.ndarray:
        return np.sum((s - 0.3) ** 2, axis=1)

    with recording() as outer:
        first = anneal(cost, 3, n_iterations=400, seed=1)
        with recording() as inner:
            second = anneal(cost, 3, n_iterations=300, seed=2, stage="receiver annealing")
    anneal(cost, 3, n_iterations=200, seed=3)  # nobody records
    assert [(s, id(r)) for s, r in outer] == [("annealing", id(first))]  # not the inner run
    assert [(s, id(r)) for s, r in inner] == [("receiver annealing", id(second))]
    assert np.all(np.diff(first.history_best) <= 0)
    assert first.history_evaluations[-1] == 400
    assert first.history_best[-1] == first.costs[0]  # no avoid list: the best kept state


def test_sample_trace_takes_the_last_batch_at_or_before_each_point() -> None:
    evaluations = np.array([32, 64, 96, 128, 150])
    best = np.array([np.inf, 5.0, 4.0, 4.0, 1.0])
    grid, values = pf.sample_trace(evaluations, best, 150, 50)
    assert grid == [32, 50, 100, 150]
    assert values == [None, None, 4.0, 1.0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("planning")
    specs = pf.protocol(
        objects=["cube"], seeds=[1], trace_iterations=1000, trace_step=250,
        n_grid=[300, 600], k_grid=[1, 2], k_fixed=1, n_fixed=300,
    )  # fmt: skip
    store = pf.PlanningStore(out)
    summary = pf.run(specs, store, yardstick=lambda: 0.5, show_progress=False)
    assert (summary.ran, summary.skipped) == (len(specs), 0)
    again = pf.run(specs, store, yardstick=lambda: 0.5, show_progress=False)
    assert (again.ran, again.skipped) == (0, len(specs))  # resumed: nothing measured twice
    write_report(ResultStore(out))
    return out


def test_tiny_grid_writes_the_jsonl_and_the_pngs(tiny: Path) -> None:
    store = pf.PlanningStore(tiny)
    records = store.measurements()
    assert [r["kind"] for r in records] == ["cost_trace"] + ["plan_time"] * 3
    assert [(r["n"], r["k"]) for r in records[1:]] == [(300, 1), (600, 1), (300, 2)]
    assert len(store.runs()) == 1 and store.runs()[0]["ran"] == 4
    trace = records[0]
    assert all(b <= a for a, b in itertools.pairwise(trace["best"]))
    assert trace["best"][-1] <= trace["plan_best_cost"]  # IK may drop the very best state
    for r in records[1:]:
        assert r["wall_time"] > 0 and r["cpu_time"] > 0 and r["yardstick"] == 0.5
        assert r["nominal_iterations"] == r["n"] * (1 + r["k"])
        assert r["hander_iterations"] >= r["n"]  # restarts add to n_h
        assert r["receiver_runs"] == r["n_grasps"] <= r["k"]
    sizes = {name: _png_size(tiny / "figures" / name) for name in pf.FIGURES.values()}
    assert sizes == {
        pf.FIGURES["5.1"]: (1000, 400),
        pf.FIGURES["5.2"]: (600, 400),
        pf.FIGURES["5.3"]: (600, 400),
    }


def test_the_report_section_carries_the_datas_numbers(tiny: Path) -> None:
    report = (tiny / "report.md").read_text()
    records = pf.PlanningStore(tiny).measurements()
    for r in records[1:]:
        cells = next(
            c
            for line in report.splitlines()
            if line.startswith("|")
            and (c := [x.strip() for x in line.strip("|").split("|")])[1:3]
            == [str(r["n"]), str(r["k"])]
        )
        assert cells[5] == f"{r['wall_time']:.2f}" and cells[6] == f"{r['cpu_time']:.2f}"
        assert cells[8] == f"{1e3 * r['wall_time'] / r['nominal_iterations']:.3f}"
    timed = records[1:]
    N = [r["nominal_iterations"] for r in timed]
    t_i = sum(n * r["wall_time"] for n, r in zip(N, timed, strict=True)) / sum(n * n for n in N)
    assert _row(report, "all points")[2] == f"{1e3 * t_i:.3f}"
    trace = records[0]
    pairs = zip(trace["iterations"], trace["best"], strict=True)
    at, c_0 = next((i, b) for i, b in pairs if b is not None)
    cube = _row(report, "cube")
    assert (cube[2], cube[5], cube[9]) == (f"{c_0:.4g}", f"{trace['best'][-1]:.4g}", str(at))


def test_eq_5_1_fit_is_exact_on_synthetic_times() -> None:
    N = [40_000, 80_000, 120_000, 280_000]
    fit = pf.fit_line(N, [0.00083 * n for n in N])
    assert fit.t_i == pytest.approx(0.00083, rel=1e-12)
    assert fit.slope == pytest.approx(0.00083, rel=1e-9)
    assert fit.intercept == pytest.approx(0.0, abs=1e-9)
    offset = pf.fit_line(N, [2.5 + 0.0005 * n for n in N])
    assert offset.slope == pytest.approx(0.0005, rel=1e-9)
    assert offset.intercept == pytest.approx(2.5, rel=1e-9)
    single = pf.fit_line([1000], [2.0])
    assert (single.t_i, single.slope, single.intercept) == (0.002, 0.002, 0.0)
    assert math.isnan(pf.fit_line([], []).t_i)


def _trace(obj: str, seed: int, best: list[float]) -> dict:
    grid = [0, 20_000, 40_000, 60_000, 70_000, 100_000, 140_000]
    return {"kind": "cost_trace", "object": obj, "seed": seed, "n_iterations": 140_000,
            "step": 500, "scene": pf.DEFAULT_SCENE, "iterations": grid, "best": best,
            "plan_best_cost": best[-1], "n_grasps": 6, "wall_time": 1.0}  # fmt: skip


def _timed(n: int, k: int, wall: float, cpu: float) -> dict:
    return {"kind": "plan_time", "object": "cube", "seed": 1, "n": n, "k": k,
            "scene": pf.DEFAULT_SCENE, "wall_time": wall, "cpu_time": cpu, "yardstick": 0.5,
            "timing": {}, "nominal_iterations": n * (1 + k), "hander_iterations": n,
            "receiver_iterations": k * n, "receiver_runs": k, "n_grasps": k}  # fmt: skip


def test_synthetic_data_gives_the_hand_computed_report() -> None:
    # cube: seed mean 10, 7, 3.5, 2.2, 2.2, 2.2, 2 -> normalized by (c - 2) / 8;
    # sphere: mean 5, 4, 3, 2, 1, 1, 1 -> (c - 1) / 4.
    records = [
        _trace("cube", 1, [12, 8, 4, 2.4, 2.4, 2.4, 2]),
        _trace("cube", 2, [8, 6, 3, 2.0, 2.0, 2.0, 2]),
        _trace("sphere", 1, [5, 4, 3, 2, 1, 1, 1]),
        *(_timed(n, 3, 1.0 + 0.0004 * 4 * n, 0.0002 * 4 * n) for n in (10_000, 20_000, 40_000)),
        *(_timed(20_000, k, 1.0 + 0.0004 * (1 + k) * 20_000, 0.0002 * (1 + k) * 20_000)
          for k in (1, 2, 4)),
    ]  # fmt: skip
    curves = pf.cost_curves(records)
    assert list(curves.mean) == ["cube", "sphere"]
    assert curves.mean["cube"].tolist() == pytest.approx([10, 7, 3.5, 2.2, 2.2, 2.2, 2])
    cube_40k = 100 * (1 - (3.5 - 2) / 8)
    sphere_40k = 100 * (1 - (3 - 1) / 4)
    average_70k = 100 * (1 - ((2.2 - 2) / 8 + 0) / 2)
    text = "\n".join(pf.markdown(records, []))
    cube, sphere, average = (
        _row(text, "cube"),
        _row(text, "sphere"),
        _row(text, "average (normalized)"),
    )
    assert cube[6] == f"{cube_40k:.1f} %" and sphere[6] == f"{sphere_40k:.1f} %"
    assert average[6] == f"{(cube_40k + sphere_40k) / 2:.1f} %"
    assert average[7] == f"{average_70k:.1f} %"
    assert (cube[8], sphere[8], average[8]) == ("140000", "70000", "140000")  # settled at
    assert cube[9] == sphere[9] == "0"  # c_0 at the first point
    assert _row(text, "thesis (§5.1)")[6:8] == ["71.8 %", "95.7 %"]
    by_n, by_k = _row(text, "Fig 5.2 (K = 3)"), _row(text, "Fig 5.3 (n = 20000)")
    assert by_n[3] == by_k[3] == "0.400"  # slope b of the wall time [ms per iteration]
    assert by_n[4] == by_k[4] == "1.00"  # the fixed cost a [s]
    assert by_n[5] == by_k[5] == _row(text, "all points")[5] == "0.200"  # t_i of CPU times
    assert _row(text, "thesis (§5.2.1)")[2] == "0.830"


def test_bad_grids_are_refused(tmp_path: Path, capsys) -> None:
    with pytest.raises(EvaluationError, match="1 <= K <= n"):
        pf.protocol(n_grid=[100], k_fixed=200)
    with pytest.raises(EvaluationError, match="n grid"):
        pf.protocol(n_grid=list(range(1, 100)))
    code = main(["evaluate-planning", "--n-grid", "10000-70000", "--out", str(tmp_path)])
    assert code == 2 and "n grid" in capsys.readouterr().err
    code = main(["evaluate-planning", "--objects", "no_such_thing", "--out", str(tmp_path)])
    assert code == 2
    argv = ["evaluate-planning", "--trace-iterations", "10", "--trace-step", "5"]
    assert main([*argv, "--out", str(tmp_path)]) == 2  # fewer iterations than chains
    assert "n_chains" in capsys.readouterr().err
    assert not (tmp_path / pf.PLANNING).exists()
