"""handoff_core.evaluation: the smoke evaluation (two objects, one seed, ranks 1-2, small n,
thesis and baseline), its files and tables, resumption after a SIGKILL, a render, the
statistics against values computed by hand, bad input, and a run on a local Dask cluster.

The smoke evaluation runs once for the module (`smoke`): `handoff evaluate` is started
as its own process group, killed with SIGKILL once some trials are stored, and started
again on the same directory, which must complete it without losing or repeating a trial.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from handoff_core.cli import main
from handoff_core.errors import PlanningError
from handoff_core.evaluation import runner, trial
from handoff_core.evaluation.methods import METHODS, method
from handoff_core.evaluation.report import tables
from handoff_core.evaluation.spec import EvaluationError, TrialSpec, parse_ints, protocol
from handoff_core.evaluation.stats import spearman_rho, wilson_interval
from handoff_core.evaluation.store import ResultStore, trial_key
from handoff_core.execution import ExecutionParams
from handoff_core.params import HanderParams, ParameterError, ReceiverParams
from handoff_core.scene import DEFAULT_SCENE

OBJECTS, SEEDS, RANKS, METHOD_NAMES = ["cube", "sphere"], [1], [1, 2], ["thesis", "baseline"]
BUDGET = {
    "n_hander": 2000, "k_hander": 6, "n_receiver": 2000, "k_receiver": 3,
    "replan": "on", "placement": "optimize",
}  # fmt: skip
"""A small budget whose plans still give handoffs executed to the end, executed with the
CLI's default settings (those of `handoff execute`)."""
ARGS = [
    "--objects", ",".join(OBJECTS), "--seeds", "1", "--ranks", "1-2",
    "--methods", ",".join(METHOD_NAMES), "--n-hander", "2000", "--k-hander", "6",
    "--n-receiver", "2000", "--k-receiver", "3", "--workers", "2",
]  # fmt: skip


def _cli(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "handoff_core.cli", "evaluate", *ARGS, "--out", str(out), *extra]


def _complete_lines(path: Path) -> int:
    if not path.exists():
        return 0
    return path.read_bytes().count(b"\n")


@dataclass
class Smoke:
    out: Path
    killed_with: int  # complete trial lines when the first run was killed
    summary: dict  # the resumed run's --json summary
    records: list[dict]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> Smoke:
    out = tmp_path_factory.mktemp("evaluation") / "results"
    results = out / "results.jsonl"
    first = subprocess.Popen(
        _cli(out, "--quiet", "--no-report"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill takes the workers too
    )
    deadline = time.monotonic() + 400
    while _complete_lines(results) < 1 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    killed_with = _complete_lines(results)
    assert 0 < killed_with < len(OBJECTS) * len(RANKS) * len(METHOD_NAMES), (
        "the kill must come mid-run"
    )
    with results.open("ab") as f:  # what a kill during a write leaves: a torn line
        f.write(b'{"object": "cube", "method": "thes')
    done = subprocess.run(_cli(out, "--json", "--quiet"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout)
    return Smoke(out, killed_with, summary, list(ResultStore(out).records()))


def test_smoke_files_and_resumption(smoke: Smoke) -> None:
    expected = {s.key for s in protocol(OBJECTS, SEEDS, RANKS, METHOD_NAMES, **BUDGET)}
    keys = [trial_key(r) for r in smoke.records]
    assert len(keys) == len(set(keys)) == len(expected)  # none lost, none repeated
    assert set(keys) == expected
    assert smoke.summary["skipped"] == smoke.killed_with
    assert smoke.summary["ran"] == len(expected) - smoke.killed_with
    assert smoke.summary["errors"] == 0
    assert sum(smoke.summary["trials"].values()) == len(expected)
    for r in smoke.records:
        assert r["failure"] != "ERROR", r["message"]
        assert r["hander_rank"] in (0, r["rank"])  # rank k is the k-th grasp, or none
        assert r["success"] == (r["failure"] == "NONE")
        assert r["phases"] and r["phases"][0]["phase"] == "hander_grasp"
        assert r["timing"]["plan"] > 0 and r["wall_time"] > 0
    plans = sorted(p.name for p in (smoke.out / "plans").glob("*.json"))
    assert plans == sorted(f"{o}__{m}__seed1.json" for o in OBJECTS for m in METHOD_NAMES)
    doc = json.loads((smoke.out / "plans" / "cube__baseline__seed1.json").read_text())
    grasps = doc["plan"]["grasps"]
    assert [g["rank"] for g in grasps] == list(range(1, len(grasps) + 1))
    assert [g["q_h"] for g in grasps] == sorted((g["q_h"] for g in grasps), reverse=True)
    assert all(not p["hull_intersects"] or p["q_r"] >= 0 for g in grasps for p in g["receivers"])
    thesis = json.loads((smoke.out / "plans" / "cube__thesis__seed1.json").read_text())
    Q_p = [g["Q_p"] for g in thesis["plan"]["grasps"]]
    assert Q_p == sorted(Q_p, reverse=True)  # the thesis ranks by Q_p (eq 3.10)
    assert any(r["hander_success"] for r in smoke.records)  # real handoffs were executed
    assert (smoke.out / "report.md").is_file()
    for name in ("evaluation_success_by_rank.png", "evaluation_failure_codes.png"):
        assert (smoke.out / "figures" / name).stat().st_size > 1000
    runs = ResultStore(smoke.out).runs()
    assert runs[-1]["ran"] == smoke.summary["ran"] and runs[-1]["workers"] == 2
    code = runs[-1]["code"]  # the checkout's commit: this suite runs in one
    assert re.fullmatch(r"[0-9a-f]{7,40}(-dirty)?", code)
    assert f"code {code}" in (smoke.out / "report.md").read_text()


def _cells(markdown: str, title: str) -> list[list[str]]:
    """The body rows of the first table after the heading that starts with `title`."""
    lines = markdown.split(f"## {title}", 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return [[c.strip() for c in line.strip("|").split("|")] for line in lines[start + 2 : end]]


def _k_n(cell: str) -> tuple[int, int]:
    k, n = re.match(r"(\d+)/(\d+)", cell).groups()
    return int(k), int(n)


def test_report_tables_sum_to_the_trials(smoke: Smoke) -> None:
    md = (smoke.out / "report.md").read_text()
    per_method = {m: [r for r in smoke.records if r["method"] == m] for m in METHOD_NAMES}
    compared = {row[0]: row for row in _cells(md, "Methods compared")}
    by_object = _cells(md, "Success per object")
    by_rank = _cells(md, "Success by rank")
    codes = {row[0]: row[1:] for row in _cells(md, "Failure codes per method")}
    t = tables(smoke.records)
    assert t.methods == METHOD_NAMES  # the thesis first
    for i, m in enumerate(t.methods):
        ok = sum(r["success"] for r in per_method[m])
        assert _k_n(compared[m][1]) == (ok, len(per_method[m]))
        hander_ok = sum(r["hander_success"] for r in per_method[m])
        assert _k_n(compared[m][2]) == (hander_ok, len(per_method[m]))
        for rows in (by_object, by_rank):  # each splits the method's trials
            parts = [_k_n(row[1 + i]) for row in rows]
            assert (sum(k for k, _ in parts), sum(n for _, n in parts)) == (ok, len(per_method[m]))
        failed = sum(int(v[i]) for c, v in codes.items() if c not in ("success", "trials"))
        assert failed + int(codes["success"][i]) == int(codes["trials"][i]) == len(per_method[m])
        for c, v in codes.items():
            if c not in ("success", "trials"):
                assert int(v[i]) == sum(r["failure"] == c for r in per_method[m])
    for row in _cells(md, "Failure codes per object and rank"):  # the thesis' table
        o = row[0]
        for k, cell in zip(RANKS, row[1:], strict=True):
            trials = [r for r in per_method["thesis"] if (r["object"], r["rank"]) == (o, k)]
            assert _k_n(cell) == (sum(r["success"] for r in trials), len(trials))


def test_report_command_regenerates_from_the_results(smoke: Smoke, tmp_path: Path, capsys) -> None:
    docs = tmp_path / "docs"
    argv = ["report", "--results", str(smoke.out), "--docs", str(docs), "--no-renders"]
    assert main(argv) == 0
    md = (docs / "evaluation.md").read_text()
    assert (
        md == (smoke.out / "report.md").read_text().split("## The planned pairs")[0].rstrip() + "\n"
    )
    assert (docs / "figures" / "evaluation_success_by_rank.png").is_file()
    assert main([*argv, "--seeds", "1"]) == 0  # the only seed: the same report
    assert (docs / "evaluation.md").read_text() == md
    assert main([*argv, "--seeds", "2"]) == 2
    assert "no trials" in capsys.readouterr().err


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


def test_render_two_views_per_pair(smoke: Smoke, tmp_path: Path, capsys) -> None:
    plan = smoke.out / "plans" / "sphere__thesis__seed1.json"
    out = tmp_path / "pairs.png"
    assert main(["render", "--plan", str(plan), "--out", str(out), "--ranks", "1-2"]) == 0
    assert _png_size(out) == (2 * 400, 2 * 400)  # two viewpoints x two pairs
    assert "800 x 800 px" in capsys.readouterr().out
    assert main(["render", "--plan", str(plan), "--out", str(out), "--ranks", "99"]) == 2
    assert "no rank [99]" in capsys.readouterr().err
    # the report embeds a render of rank 1 (and of the worst rank when it is not 1)
    assert (smoke.out / "figures" / "evaluation_pair_cube_rank1.png").is_file()
    # an earlier run's render of a rank the report no longer embeds goes; the renders of
    # an object whose plan file is not there (another run's) stay
    figures = tmp_path / "docs" / "figures"
    figures.mkdir(parents=True)
    stale, other = (
        figures / "evaluation_pair_cube_rank9.png",
        figures / "evaluation_pair_x_rank1.png",
    )
    stale.write_bytes(b"old"), other.write_bytes(b"other")
    assert main(["report", "--results", str(smoke.out), "--docs", str(tmp_path / "docs")]) == 0
    assert not stale.exists() and other.read_bytes() == b"other"
    assert (figures / "evaluation_pair_cube_rank1.png").is_file()
    embedded = re.findall(
        r"figures/(evaluation_pair_\w+\.png)", (tmp_path / "docs" / "evaluation.md").read_text()
    )
    assert embedded and all((figures / name).is_file() for name in embedded)


def test_wilson_and_spearman_by_hand() -> None:
    # 8 of 10, z = 1.96: center (0.8 + 1.9208 / 10) / 1.38415 = 0.71674, half-width
    # 1.96 sqrt(0.016 + 3.8415 / 400) / 1.38415 = 0.22658
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.49016, abs=1e-4) and hi == pytest.approx(0.94332, abs=1e-4)
    # 0 of 5: from 0 up to 2 z^2 / (2n) / (1 + z^2 / n) = 0.76830 / 1.76830 = 0.43449
    assert wilson_interval(0, 5) == pytest.approx((0.0, 0.43449), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(EvaluationError):
        wilson_interval(3, 2)
    # ranks of y = (5, 6, 7, 8, 7) are (1, 2, 3.5, 5, 3.5): Pearson with (1..5) = 8 / sqrt(95)
    assert spearman_rho([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]) == pytest.approx(8 / math.sqrt(95))
    assert spearman_rho([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(spearman_rho([1, 2, 3], [1, 1, 1]))
    # the report's rho: rank order K+1-k against the success rate of rank k
    records = [
        {"method": "thesis", "object": "cube", "seed": s, "rank": k, "success": s <= 4 - k}
        for s in (1, 2, 3)
        for k in (1, 2, 3)
    ]  # 3/3, 2/3, 1/3: success falls strictly with rank
    assert tables(records).rho("thesis") == pytest.approx(1.0)
    assert tables(records).worst_rank("thesis", "cube") == 3


def test_execution_settings_reach_the_executive() -> None:
    spec = protocol(["cube"], [1], [2], ["baseline"], **BUDGET)[0]
    params = trial.execution_params(spec)
    assert (params.replan_receivers, params.replan_warm, params.replan_ik) == (True, True, True)
    assert (params.placement, params.rank, params.exact_rank) == ("optimize", 2, True)
    cold = trial.execution_params(replace(spec, replan="off", placement="fixed"))
    assert (cold.replan_receivers, cold.replan_warm, cold.placement) == (False, False, "fixed")
    default = ExecutionParams()  # a spec's defaults are ExecutionParams()'s
    params = trial.execution_params(TrialSpec(object="cube", method="thesis", seed=1, rank=1))
    for name in ("replan_receivers", "replan_warm", "replan_ik", "placement"):
        assert getattr(params, name) == getattr(default, name), name


def test_a_directory_of_other_settings_is_not_resumed(tmp_path: Path, capsys) -> None:
    """Trials stored with one re-plan mode are never taken for trials of another: the run
    stops with exit 2 before any work; a record older than the settings counts as cold."""
    out = tmp_path / "results"
    store = ResultStore(out)
    old = {"object": "cube", "method": "thesis", "seed": 1, "rank": 1, "success": True}
    old.update(n_hander=2000, k_hander=6, n_receiver=2000, k_receiver=3, scene=DEFAULT_SCENE)
    store.append(old)
    argv = ["evaluate", *ARGS, "--objects", "cube", "--methods", "thesis", "--out", str(out)]
    assert main([*argv, "--replan", "on"]) == 2
    err = capsys.readouterr().err
    assert "thesis cube seed 1 rank 1 with replan cold, not on" in err, err
    assert list(store.records()) == [old]  # nothing lost, nothing added
    spec = TrialSpec(object="cube", method="thesis", seed=1, rank=1, **BUDGET)
    store.check_resumable([replace(spec, replan="cold", placement="fixed")])  # the same
    with pytest.raises(EvaluationError, match="n_hander 2000, not 3000"):
        store.check_resumable([replace(spec, replan="cold", placement="fixed", n_hander=3000)])
    store.check_resumable([replace(spec, seed=2)])  # another trial: nothing to mix


def test_method_parameters_and_validation() -> None:
    base = method("baseline")
    h = base.hander_params(n_iterations=100, k=2)
    assert (h.weights.k_c, h.weights.k_o, h.rank_by) == (0.0, 0.0, "q_h")
    assert h.weights.k_d == HanderParams().weights.k_d  # c_d, c_a kept
    assert (h.hold_weight, method("no-weight-hold").hander_params().hold_weight) == (False, False)
    tips = method("tip-grip")
    assert (tips.hander_params().max_tip_fingers, tips.receiver_params().max_tip_fingers) == (
        1,
        ReceiverParams().max_tip_fingers,
    )
    r = base.receiver_params(n_iterations=100, k=2)
    assert (r.weights.k_dg, r.weights.k_ag, r.hull_penalized, r.avoid_hander) == (
        0.0,
        0.0,
        False,
        False,
    )
    assert r.place_clear is False
    assert method("thesis").hander_params() == HanderParams()  # the thesis changes nothing
    assert list(METHODS)[:2] == ["thesis", "baseline"]
    with pytest.raises(EvaluationError, match="unknown method"):
        method("nope")
    with pytest.raises(ParameterError, match="rank_by"):
        HanderParams(rank_by="Q_r").validate()
    with pytest.raises(ParameterError, match="avoid_hander"):
        ReceiverParams(avoid_hander=1).validate()
    with pytest.raises(PlanningError, match="receiver_overrides"):
        ExecutionParams(receiver_overrides={"seed": 3}).validate()  # the executive's own
    with pytest.raises(PlanningError, match="receiver_overrides"):
        ExecutionParams(receiver_overrides={"hull_penalty": 0.5}).validate()
    ExecutionParams(exact_rank=True, receiver_overrides=dict(base.receiver)).validate()
    assert parse_ints("1-3,5", "--ranks") == [1, 2, 3, 5]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--methods", "thesis,nope"], "unknown method"),
        (["evaluate", "--ranks", "0-2"], ">= 1"),
        (["evaluate", "--ranks", "1-7"], "above K_h"),
        (["evaluate", "--seeds", "1,a"], "not an integer"),
        (["evaluate", "--objects", "cube,,sphere"], "comma-separated"),
        (["evaluate", "--objects", "no_such_object"], "no_such_object"),
        (["evaluate", "--workers", "0"], "--workers"),
        (["evaluate", "--n-hander", "0"], "n_iterations"),
        (["report", "--results", "/nonexistent/dir"], "no results.jsonl"),
        (["render", "--plan", "/nonexistent/plan.json", "--out", "x.png"], "cannot read"),
    ],
)
def test_bad_input_exits_2(argv: list[str], message: str, tmp_path: Path, capsys) -> None:
    if argv[0] == "evaluate":
        argv = [*argv, "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_local_dask_cluster_runs_the_same_trial(smoke: Smoke, tmp_path: Path) -> None:
    """A local two-worker Dask cluster (processes) completes a results directory with one
    trial missing: the cheapest of the smoke run, which it must reproduce."""
    from distributed import LocalCluster

    cheapest = min(smoke.records, key=lambda r: r["wall_time"] + r["plan_time"])
    out = tmp_path / "results"
    (out / "plans").mkdir(parents=True)
    kept = [r for r in smoke.records if r is not cheapest]
    ResultStore(out).path.write_text("".join(json.dumps(r) + "\n" for r in kept))
    specs = protocol(OBJECTS, SEEDS, RANKS, METHOD_NAMES, **BUDGET)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        summary = runner.run(
            specs, ResultStore(out), cluster=cluster.scheduler_address, progress=False
        )
    assert (summary.skipped, summary.ran, summary.errors) == (len(kept), 1, 0)
    (again,) = summary.records
    assert trial_key(again) == trial_key(cheapest)
    for field in ("success", "failure", "failed_phase", "hander_rank", "planned_grasps"):
        assert again[field] == cheapest[field], field
    for field in ("Q_p", "q_h", "Q_r"):  # the same plan: same seed, same result
        if cheapest[field] is None:
            assert again[field] is None
        else:
            assert again[field] == pytest.approx(cheapest[field], abs=1e-9), field
    assert len(list(ResultStore(out).records())) == len(smoke.records)
    assert ResultStore(out).runs()[-1]["cluster"] == cluster.scheduler_address
    shutil.rmtree(out)
