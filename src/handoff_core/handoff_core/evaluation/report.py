"""The evaluation report, generated from `DIR/results.jsonl` alone (never hand-edited).

`tables(records)` computes the Chapter 5 tables from the trial records, `markdown`
formats them, `figures` draws the PNG plots with matplotlib (Agg backend, offscreen),
`write_report(store, docs)` writes it all: DIR/report.md and DIR/figures/, or with
`docs` DOCS/evaluation.md and DOCS/figures/ (what `make evaluate` commits).

Tables: what was run; success per object and method (Table 5.3); success by rank with
Wilson 95 % intervals (Table 5.4, Fig 5.5); the methods compared (Table 5.6); the
failure codes per method (the thesis' four reasons and ours) and per object and rank;
Spearman's rho between the ranking and the success per object (Table 5.2: rho of the
rank order K+1-k against the success rate of rank k over the seeds, +1 when success
falls strictly with rank); the hander phase alone (Table 5.8's measure); the wall time
of each phase. Renders of the planned pairs for rank 1 and the worst rank of each object
(`render.render_plan_file`) when the plan files are there. With `DIR/planning.jsonl`
(`handoff evaluate-planning`), the planning figures 5.1-5.3 and their tables
(`planning_figures.markdown`, `planning_figures.figures`), also without any trial.
"""

from __future__ import annotations

import math
import re
import statistics
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from handoff_core.evaluation.spec import TrialSpec
from handoff_core.evaluation.stats import spearman_rho, wilson_interval
from handoff_core.evaluation.store import ResultStore
from handoff_core.execution.codes import PHASES, HandoffFailure

THESIS = {
    "by_object": {
        "large_box": 83.3,
        "sphere": 72.2,
        "small_box": 59.3,
        "small_cylinder": 77.8,
        "cube": 79.6,
        "large_cylinder": 98.1,
    },
    "by_rank": [98.15, 83.33, 79.63, 75.93, 74.07, 59.26],
    "overall": 78.4,
    "baseline": 44.4,
}
"""The thesis' rated figures [%] (Tables 5.3, 5.4, 5.6), printed beside ours."""

FAILURES = [f.name for f in HandoffFailure if f is not HandoffFailure.NONE] + ["ERROR"]
"""Failure codes in report order (HandoffFailure, then harness errors)."""


@dataclass(frozen=True)
class Rate:
    """k successes of n trials, with the Wilson 95 % interval."""

    k: int
    n: int

    @property
    def value(self) -> float:
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n)

    def cell(self, ci: bool = True) -> str:
        if not self.n:
            return "-"
        text = f"{self.k}/{self.n} ({100 * self.value:.1f} %)"
        if ci:
            lo, hi = self.interval
            text += f" [{100 * lo:.0f}, {100 * hi:.0f}]"
        return text


def _rate(records: list[dict], key: str = "success") -> Rate:
    return Rate(sum(bool(r[key]) for r in records), len(records))


def _ordered(values) -> list:
    return list(dict.fromkeys(values))


@dataclass
class Tables:
    """The report's numbers, computed from the trial records."""

    records: list[dict]
    methods: list[str]
    objects: list[str]
    seeds: list[int]
    ranks: list[int]
    left_out: int = 0  # trials in the results of seeds the report leaves out

    def select(self, **where) -> list[dict]:
        return [r for r in self.records if all(r[k] == v for k, v in where.items())]

    def success(self, **where) -> Rate:
        return _rate(self.select(**where))

    def hander_success(self, **where) -> Rate:
        return _rate(self.select(**where), "hander_success")

    def failures(self, **where) -> Counter:
        return Counter(r["failure"] for r in self.select(**where) if not r["success"])

    def reasons(self, method: str) -> list[tuple[tuple[str, str], int]]:
        """(code, reason) of the method's failed trials, most frequent first: the message
        up to its first colon or parenthesis, numbers replaced by #."""
        counts = Counter(
            (r["failure"], re.sub(r"\d+(\.\d+)?", "#", re.split(r"[:(]", r["message"])[0]).strip())
            for r in self.select(method=method)
            if not r["success"]
        )
        return counts.most_common()

    def rho(self, method: str, obj: str | None = None) -> float:
        """Spearman's rho of the rank order K+1-k against the success rate of rank k."""
        where = {"method": method} if obj is None else {"method": method, "object": obj}
        rates = [self.success(rank=k, **where).value for k in self.ranks]
        pairs = [
            (len(self.ranks) + 1 - k, v) for k, v in zip(self.ranks, rates, strict=True) if v == v
        ]
        if len(pairs) < 2:
            return math.nan
        return spearman_rho([p[0] for p in pairs], [p[1] for p in pairs])

    def worst_rank(self, method: str, obj: str) -> int:
        """The rank with the lowest success rate for (method, obj) (the highest on ties)."""
        rates = {k: self.success(method=method, object=obj, rank=k) for k in self.ranks}
        ranked = [k for k in self.ranks if rates[k].n]
        return min(reversed(ranked), key=lambda k: rates[k].value) if ranked else self.ranks[-1]


def _known_first(values, known) -> list:
    """`values` without repeats: those in `known` in its order, then the others as seen."""
    seen = _ordered(values)
    return [v for v in known if v in seen] + [v for v in seen if v not in known]


def tables(records: list[dict]) -> Tables:
    """The Tables of `records`: methods in `METHODS` order, objects in Table 5.1 order
    (others as first seen), seeds and ranks ascending."""
    from handoff_core.evaluation.methods import METHODS
    from handoff_core.objects import KNOWN_OBJECT_IDS

    return Tables(
        records=records,
        methods=_known_first((r["method"] for r in records), list(METHODS)),
        objects=_known_first((r["object"] for r in records), KNOWN_OBJECT_IDS),
        seeds=sorted(_ordered(r["seed"] for r in records)),
        ranks=sorted(_ordered(r["rank"] for r in records)),
    )


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def _fmt_rho(value: float) -> str:
    return "n/a (constant)" if value != value else f"{value:+.2f}"


def _phase_times(t: Tables) -> list[str]:
    rows = []
    plans = {}
    for r in t.records:
        if "plan" in r.get("timing", {}):
            plans[(r["object"], r["method"], r["seed"])] = r["timing"]["plan"]
    if plans:
        v = list(plans.values())
        rows.append(["plan (Algorithm 1, once per object, method, seed)", str(len(v)),
                     f"{statistics.median(v):.1f}", f"{max(v):.1f}"])  # fmt: skip
    for phase in PHASES:
        v = [
            p["wall_time"]
            for r in t.records
            for p in r.get("phases", [])
            if p["phase"] == phase.value
        ]
        if v:
            rows.append([phase.value, str(len(v)), f"{statistics.median(v):.1f}", f"{max(v):.1f}"])
    v = [r["wall_time"] for r in t.records if r.get("wall_time")]
    if v:
        rows.append(["whole trial (execution)", str(len(v)), f"{statistics.median(v):.1f}",
                     f"{max(v):.1f}"])  # fmt: skip
    return _table(["phase", "runs", "median wall s", "max wall s"], rows)


def _settings(records: list[dict]) -> str:
    """The re-plan modes and placements the trials were executed with (a record older than
    these fields was executed with `TrialSpec`'s defaults)."""
    seen = {
        (r.get("replan", TrialSpec.replan), r.get("placement", TrialSpec.placement))
        for r in records
    }
    return " and ".join(f"--replan {a} --placement {b}" for a, b in sorted(seen))


def _run_lines(t: Tables, runs: list[dict]) -> list[str]:
    r0 = t.records[0]
    lines = [
        f"- Trials: {len(t.records)} "
        f"({', '.join(f'{m} {len(t.select(method=m))}' for m in t.methods)});"
        f" objects {', '.join(t.objects)}; seeds {', '.join(map(str, t.seeds))}; ranks "
        f"{', '.join(map(str, t.ranks))}.",
        f"- Budget: n_h = {r0['n_hander']}, K_h = {r0['k_hander']}, n_r = {r0['n_receiver']}, "
        f"K_r = {r0['k_receiver']}; scene {r0['scene']}. Each (object, method, seed) is "
        "planned once; rank k executes the k-th hander grasp of that plan.",
        f"- Executive: {_settings(t.records)}, for every method.",
    ]
    if t.left_out:
        lines.append(
            f"- Restricted to seeds {', '.join(map(str, t.seeds))}: {t.left_out} more trials "
            "of other seeds are in the results (a run stopped before their grid was complete)."
        )
    expected = len(t.methods) * len(t.objects) * len(t.seeds) * len(t.ranks)
    if expected != len(t.records):
        lines.append(
            f"- Incomplete grid: {len(t.records)} of the {expected} (method, object, seed, rank) "
            "trials are in the results; the tables count what is there."
        )
    for run in runs:
        y0, y1 = run.get("yardstick_before"), run.get("yardstick_after")
        where = (
            f"{run['workers']} local workers" if run.get("workers") else f"cluster {run['cluster']}"
        )
        ys = "yardstick n/a" if y0 is None else f"yardstick {y0:.3f} s before"
        if y1 is not None:
            ys += f", {y1:.3f} s after"
        lines.append(
            f"- Run started {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(run['started']))}: "
            f"{run['ran']} of the {run['requested']} trials asked for in "
            f"{run['wall_time'] / 60:.1f} min on {where} ({ys}; {run['skipped']} already done"
            + (f"; code {run['code']}" if run.get("code") else "")
            + ")."
            + (f" {run['note']}." if run.get("note") else "")
        )
    return lines


def _targets(t: Tables) -> list[str]:
    """The issue's targets for the thesis method against the baseline: measured, met?"""
    if "thesis" not in t.methods:
        return []
    ours, first = t.success(method="thesis"), t.success(method="thesis", rank=1)
    rho = t.rho("thesis")
    rows = [
        ["full-handoff success above the thesis' rated 78.4 %", ours.cell(),
         _met(ours.value > THESIS["overall"] / 100)],
        ["rank 1 at 95 % or more", first.cell(), _met(first.value >= 0.95)],
        ["success falling with rank: rho(ranking, success) > 0.8", _fmt_rho(rho),
         _met(rho > 0.8)],
    ]  # fmt: skip
    if "baseline" in t.methods:
        base = t.success(method="baseline")
        gap = 100 * (ours.value - base.value)
        rows.append(["the baseline at least 20 points below", f"{base.cell()}: {gap:+.1f} points",
                     _met(gap >= 20)])  # fmt: skip
    return ["## Targets (issue 13)", "",
            *_table(["target", "measured (thesis method)", "met"], rows)]  # fmt: skip


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"


def markdown(
    t: Tables,
    runs: list[dict],
    renders: dict[str, list[tuple[str, str]]],
    planning: list[str] = (),
) -> str:
    """The report as markdown (figures under figures/, renders listed per object);
    `planning`: the lines of the Figs 5.1-5.3 section, after the wall times."""
    out = ["# Evaluation: the handoff executed in physics (Chapter 5 redone)", "",
           "Generated by `handoff evaluate` / `handoff report` from `results.jsonl`; do not edit.",
           "Success = the whole handoff executed in PyBullet (hander grasp, carry, receiver "
           "grasp, release and retreat, place within 2 cm and 15 deg, arms never touching). "
           "Brackets: Wilson 95 % intervals [%].", "", "## What was run", "",
           *_run_lines(t, runs), ""]  # fmt: skip

    out += ["## Methods compared (Table 5.6)", ""]
    rows = []
    for m in t.methods:
        rows.append([m, t.success(method=m).cell(), t.hander_success(method=m).cell(),
                     _fmt_rho(t.rho(m))])  # fmt: skip
    rows.append(["thesis (rated, §5.3.3-5.3.4)", f"{THESIS['overall']} %", "-", "-"])
    rows.append(["baseline (rated, §5.3.4)", f"{THESIS['baseline']} %", "-", "-"])
    out += _table(["method", "full handoff", "hander phase alone", "rho(ranking, success)"], rows)

    out += ["", *_targets(t)]

    out += ["", "## Success per object (Table 5.3)", ""]
    rows = [[o, *(t.success(method=m, object=o).cell() for m in t.methods),
             f"{THESIS['by_object'][o]} %" if o in THESIS["by_object"] else "-"]
            for o in t.objects]  # fmt: skip
    out += _table(["object", *t.methods, "thesis (rated)"], rows)

    out += ["", "## Success by rank (Table 5.4, Fig 5.5)", ""]
    rows = [[str(k), *(t.success(method=m, rank=k).cell() for m in t.methods),
             f"{THESIS['by_rank'][k - 1]} %" if k <= len(THESIS["by_rank"]) else "-"]
            for k in t.ranks]  # fmt: skip
    out += _table(["rank", *t.methods, "thesis (rated)"], rows)
    out += ["", "![success by rank](figures/evaluation_success_by_rank.png)", ""]

    out += ["## Spearman's rho between the ranking and the success, per object (Table 5.2)", ""]
    rows = [[o, *(_fmt_rho(t.rho(m, o)) for m in t.methods)] for o in t.objects]
    out += _table(["object", *t.methods], rows)

    out += ["", "## Failure codes per method", ""]
    codes = [c for c in FAILURES if any(t.failures(method=m)[c] for m in t.methods)]
    rows = [[c, *(str(t.failures(method=m)[c]) for m in t.methods)] for c in codes]
    rows.append(["success", *(str(t.success(method=m).k) for m in t.methods)])
    rows.append(["trials", *(str(t.success(method=m).n) for m in t.methods)])
    out += _table(["code", *t.methods], rows)
    out += ["", "![failure codes](figures/evaluation_failure_codes.png)", ""]

    out += ["## Failure reasons (the messages, numbers elided)", ""]
    rows = [[m, c, str(n), text] for m in t.methods for (c, text), n in t.reasons(m)[:8]]
    out += [*_table(["method", "code", "trials", "reason"], rows), ""]

    out += ["## Failure codes per object and rank", "",
            "Per cell: successes / trials, then the failure codes of the rest.", ""]  # fmt: skip
    for m in t.methods:
        out += [f"### {m}", ""]
        rows = []
        for o in t.objects:
            row = [o]
            for k in t.ranks:
                s, f = t.success(method=m, object=o, rank=k), t.failures(method=m, object=o, rank=k)
                codes = ", ".join(f"{c} {n}" for c, n in sorted(f.items()))
                row.append(f"{s.k}/{s.n}" + (f": {codes}" if codes else ""))
            rows.append(row)
        out += [*_table(["object", *(f"rank {k}" for k in t.ranks)], rows), ""]

    out += ["## The hander phase alone (Table 5.8's measure)", "",
            "The hander grasped and lifted the object (the first phase).", ""]  # fmt: skip
    rows = [[o, *(t.hander_success(method=m, object=o).cell() for m in t.methods)]
            for o in t.objects]  # fmt: skip
    out += _table(["object", *t.methods], rows)

    out += ["", "## Wall time per phase", "", *_phase_times(t)]
    if planning:
        out += ["", *planning]

    if renders:
        out += ["", "## The planned pairs (what the thesis' raters looked at)", "",
                f"Method {t.methods[0]}, seed {t.seeds[0]}: the object with the hander "
                "(blue) and its best planned receiver (orange), two viewpoints, for rank 1 "
                "and the rank with the lowest success.", ""]  # fmt: skip
        for o, images in renders.items():
            out.append(" ".join(f"![{o} {label}](figures/{name})" for label, name in images))
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def figures(t: Tables, directory: Path) -> list[Path]:
    """Success by rank per method with Wilson bars, failure codes as stacked bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, m in enumerate(t.methods):
        rates = [t.success(method=m, rank=k) for k in t.ranks]
        shift = 0.08 * (i - (len(t.methods) - 1) / 2)  # the methods' bars side by side
        y = [100 * r.value for r in rates]
        lo = [max(0.0, 100 * (r.value - r.interval[0])) if r.n else 0 for r in rates]
        hi = [max(0.0, 100 * (r.interval[1] - r.value)) if r.n else 0 for r in rates]
        x = [k + shift for k in t.ranks]
        ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, label=m)
    ax.plot(range(1, 7), THESIS["by_rank"], "k--", label="thesis (rated)")
    ax.set(xlabel="position on the rank", ylabel="success rate [%]", ylim=(0, 105),
           title="Full-handoff success by rank (Wilson 95 %)")  # fmt: skip
    ax.legend()
    fig.tight_layout()
    paths.append(directory / "evaluation_success_by_rank.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(t.methods) * len(t.ranks) / 2), 4))
    labels = [f"{m}\nr{k}" for m in t.methods for k in t.ranks]
    bottom = [0] * len(labels)
    for code in ["success", *FAILURES]:
        counts = [
            t.success(method=m, rank=k).k
            if code == "success"
            else t.failures(method=m, rank=k)[code]
            for m in t.methods
            for k in t.ranks
        ]
        if any(counts):
            ax.bar(range(len(labels)), counts, bottom=bottom, label=code)
            bottom = [b + c for b, c in zip(bottom, counts, strict=True)]
    ax.set_xticks(range(len(labels)), labels, fontsize=7)
    ax.set(ylabel="trials", title="Outcome of every trial by method and rank")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    paths.append(directory / "evaluation_failure_codes.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def renders(t: Tables, store: ResultStore, directory: Path) -> dict[str, list[tuple[str, str]]]:
    """Rank 1 and the worst rank of every object (first method, first seed) as PNGs; an
    object's other renders in `directory` (an earlier run's worst rank) are removed, those
    of objects without a plan file kept."""
    from handoff_core.evaluation.render import render_plan_file
    from handoff_core.evaluation.spec import EvaluationError

    out: dict[str, list[tuple[str, str]]] = {}
    if not t.methods:
        return out
    m, seed = t.methods[0], t.seeds[0]
    for o in t.objects:
        r = next(
            (r for r in t.records if (r["method"], r["object"], r["seed"]) == (m, o, seed)), None
        )
        if r is None:
            continue
        plan = store.plan_path(TrialSpec(object=o, method=m, seed=seed, rank=1))
        if not plan.exists():
            continue
        images = []
        for label, rank in (("rank 1", 1), ("worst rank", t.worst_rank(m, o))):
            if label == "worst rank" and rank == 1:
                continue
            name = f"evaluation_pair_{Path(o).stem}_rank{rank}.png"
            try:
                render_plan_file(plan, directory / name, ranks=[rank])
            except EvaluationError:  # the plan has no grasp of that rank: nothing to draw
                continue
            images.append((f"{label} ({rank})" if label != "rank 1" else label, name))
        drawn = {name for _, name in images}
        for stale in directory.glob(f"evaluation_pair_{Path(o).stem}_rank*.png"):
            if stale.name not in drawn:  # an earlier run's worst rank, no longer embedded
                stale.unlink()
        if images:
            out[o] = images
    return out


def write_report(
    store: ResultStore,
    docs: str | Path | None = None,
    with_renders: bool = True,
    seeds: list[int] | None = None,
) -> Path:
    """Write the report of everything in `store` (of `seeds` only, if given); returns the
    markdown's path.

    Into the results directory (report.md, figures/) or, with `docs`, DOCS/evaluation.md
    and DOCS/figures/. The planning section comes from DIR/planning.jsonl, if there
    (`seeds` do not restrict it); a directory with no trials at all gets a report of
    that section alone. EvaluationError when there is nothing to report, or no trial of
    `seeds`.
    """
    from handoff_core.evaluation import planning_figures
    from handoff_core.evaluation.spec import EvaluationError

    everything = list(store.records())
    records = [r for r in everything if seeds is None or r["seed"] in seeds]
    planned = planning_figures.PlanningStore(store.root)
    measured = planned.measurements()
    if not records and (everything or not measured):  # a planning-only directory is fine
        raise EvaluationError(f"no trials in {store.path}: nothing to report")
    root = store.root if docs is None else Path(docs)
    figs = root / "figures"
    path = root / ("report.md" if docs is None else "evaluation.md")
    planning = planning_figures.markdown(measured, planned.runs())
    if measured:
        planning_figures.figures(measured, figs)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not records:  # planning figures only
        text = "\n".join(["# Evaluation: planning (Figs 5.1-5.3)", "", *planning])
        path.write_text(text.rstrip() + "\n")
        return path
    t = tables(records)
    t.left_out = len(everything) - len(records)
    figures(t, figs)
    pictures = renders(t, store, figs) if with_renders else {}
    path.write_text(markdown(t, store.runs(), pictures, planning))
    return path
