"""Thesis Figs 5.1-5.3: the annealing's best cost against its iterations, and the plan
time of Algorithm 1 against n and against K (§5.1, §5.2, eq 5.1).

Measurement (functions that run the planner and return plain records):

- `measure_trace(TraceSpec)`: the hander's annealing (Algorithm 1 step 1: the cost C_h
  of eq 3.1 with its terms of eqs 3.2-3.5, the gripper's collision test and the IK
  avoid list of §3.2.2; the pair terms of eqs 3.6-3.8 and the hull penalty H_q belong
  to the receiver's search) for one object and seed; the best cost found so far
  against the number of cost evaluations (`AnnealResult.history_best`, taken with
  `annealing.recording()`), sampled every `step` iterations. Fig 5.1 is the mean of
  three seeds per object.
- `measure_time(TimingSpec)`: all of Algorithm 1 (hander, then the K receiver runs,
  the `handoff plan --pairs` path) in this process, one thread of planning (no receiver
  workers), with n_h = n_r = n and K_h = K_r = K; the wall time [s] and this process's
  CPU time [s], and the yardstick of the machine measured just before.
  Fig 5.2 is the time against n for K = 3, Fig 5.3 against K for n = 20,000; eq 5.1,
  T_e = (n_h + K n_r) t_i, is fitted to them (`fit_line`).

Records are appended to `DIR/planning.jsonl` (`PlanningStore`), one line per
measurement, flushed as it ends; a run started again on the same directory skips what
is there (`run`). Analysis (`cost_curves`, `timing_fits`) and the report's section and
PNGs (`markdown`, `figures`) use the saved records alone.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from handoff_core.evaluation.spec import EvaluationError
from handoff_core.evaluation.store import ResultStore
from handoff_core.objects import KNOWN_OBJECT_IDS, GraspObject
from handoff_core.scene import DEFAULT_SCENE

PLANNING = "planning.jsonl"
"""The measurements' file in the results directory."""
TRACE_STEP = 500
"""Iterations between two saved points of a best-cost trace."""
DROP_AT = (40_000, 70_000)
"""Iterations at which the thesis reports the cost's drop (§5.1)."""
THESIS = {"drop": {40_000: 71.8, 70_000: 95.7}, "lowest_after": 138_000, "t_i": 0.00083}
"""§5.1-5.2: the drop [%] of the cost by 40,000 and 70,000 iterations, the iteration of
the lowest value of its runs, and t_i [s] of eq 5.1 (Intel i7-4700HQ, one thread)."""
REFERENCE_YARDSTICK = 0.25
"""s: the yardstick `total` the issue's figures are stated for (t_i is scaled to it)."""
FIGURES = {
    "5.1": "planning_cost_vs_iterations.png",
    "5.2": "planning_time_vs_n.png",
    "5.3": "planning_time_vs_k.png",
}
"""Figure -> PNG file name under figures/."""
DEFAULT_TRACE_ITERATIONS = 140_000
DEFAULT_N_GRID = (10_000, 20_000, 30_000, 40_000, 50_000, 60_000, 70_000)
DEFAULT_K_GRID = (1, 2, 3, 4, 5, 6)
DEFAULT_K_FIXED = 3
DEFAULT_N_FIXED = 20_000
WARM_UP = 200
"""n of the untimed plan before the first timed one (imports, caches)."""
MAX_GRID = 50
"""Most points a grid may have (a range 10000-70000 would ask for 60,001)."""


@dataclass(frozen=True)
class TraceSpec:
    """One best-cost trace: the hander's annealing of `object` with `seed`, budget
    `n_iterations` (n_h), saved every `step` iterations, in `scene`."""

    object: str
    seed: int
    n_iterations: int = DEFAULT_TRACE_ITERATIONS
    step: int = TRACE_STEP
    scene: str = DEFAULT_SCENE
    kind: str = "cost_trace"

    @property
    def key(self) -> tuple:
        return (self.kind, self.object, self.seed, self.n_iterations, self.step, self.scene)


@dataclass(frozen=True)
class TimingSpec:
    """One timed plan: Algorithm 1 for `object` with n_h = n_r = `n` and K_h = K_r = `k`,
    planner seed `seed`, in `scene`."""

    object: str
    seed: int
    n: int
    k: int
    scene: str = DEFAULT_SCENE
    kind: str = "plan_time"

    @property
    def key(self) -> tuple:
        return (self.kind, self.object, self.seed, self.n, self.k, self.scene)


Spec = TraceSpec | TimingSpec


def record_key(record: dict) -> tuple:
    """The key of the spec a stored record measured (`TraceSpec.key`, `TimingSpec.key`)."""
    if record["kind"] == "cost_trace":
        return TraceSpec(**{k: record[k] for k in TraceSpec.__dataclass_fields__}).key
    return TimingSpec(**{k: record[k] for k in TimingSpec.__dataclass_fields__}).key


def protocol(
    objects: Sequence[str] = KNOWN_OBJECT_IDS,
    seeds: Sequence[int] = (1, 2, 3),
    trace_iterations: int = DEFAULT_TRACE_ITERATIONS,
    trace_step: int = TRACE_STEP,
    n_grid: Sequence[int] = DEFAULT_N_GRID,
    k_grid: Sequence[int] = DEFAULT_K_GRID,
    k_fixed: int = DEFAULT_K_FIXED,
    n_fixed: int = DEFAULT_N_FIXED,
    timing_object: str = "cube",
    timing_seeds: Sequence[int] = (1,),
    scene: str = DEFAULT_SCENE,
) -> list[Spec]:
    """The traces (every object x seed), then the timed plans: Fig 5.2's n grid at K =
    `k_fixed`, Fig 5.3's K grid at n = `n_fixed` (a point on both is timed once), for
    each timing seed. EvaluationError on an empty or oversized grid, a step or budget
    below 1, or a K above n."""
    for name, grid in (("n grid", n_grid), ("K grid", k_grid), ("seeds", seeds)):
        if not 0 < len(grid) <= MAX_GRID:
            raise EvaluationError(f"{name}: expected 1 to {MAX_GRID} values, got {len(grid)}")
    if trace_step < 1 or trace_iterations < trace_step:
        raise EvaluationError(
            f"trace of {trace_iterations} iterations saved every {trace_step}: both must be "
            ">= 1 and the step at most the budget"
        )
    points = [(n, k_fixed) for n in n_grid] + [(n_fixed, k) for k in k_grid]
    for n, k in points:
        if not 1 <= k <= n:
            raise EvaluationError(f"timed plan n = {n}, K = {k}: need 1 <= K <= n")
    specs: list[Spec] = [
        TraceSpec(o, s, trace_iterations, trace_step, scene) for o in objects for s in seeds
    ]
    for s in timing_seeds:
        specs += [TimingSpec(timing_object, s, n, k, scene) for n, k in dict.fromkeys(points)]
    return specs


class PlanningStore(ResultStore):
    """`DIR/planning.jsonl`: the measurements, appended and flushed one line each, never
    rewritten (lines a kill cut short are skipped, as in `ResultStore`); run summaries
    are lines of kind "run"."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EvaluationError(
                f"cannot use {self.root} as the results directory: {exc}"
            ) from None
        self.path = self.root / PLANNING

    def measurements(self) -> list[dict]:
        """Every complete measurement record (not the run lines), in file order."""
        return [r for r in self.records() if r.get("kind") in ("cost_trace", "plan_time")]

    def done(self) -> set[tuple]:
        """The keys of the measurements already stored."""
        return {record_key(r) for r in self.measurements()}

    def runs(self) -> list[dict]:
        """The run summaries, oldest first."""
        return [r for r in self.records() if r.get("kind") == "run"]


@dataclass
class PlannerSetup:
    """The planners of a scene and the objects placed on its table, built once a run."""

    scene: str
    objects: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        from handoff_core.hander_planner import HanderPlanner
        from handoff_core.receiver_planner import ReceiverPlanner
        from handoff_core.scene import load_scene

        self._scene = load_scene(self.scene)
        self.hander = HanderPlanner.from_scene(self._scene, "hander")
        self.receiver = ReceiverPlanner.from_scene(self._scene, "receiver")
        self.target_angle = self._scene.target_angle()

    def place(self, spec: str) -> tuple[GraspObject, np.ndarray]:
        """(object, X_BO (4, 4)): the object resting on the table, in the hander's base
        frame B (loaded once per spec)."""
        from handoff_core.objects import load_object
        from handoff_core.transforms import invert_pose

        if spec not in self.objects:
            obj = load_object(spec)
            X_WO = self._scene.object_pose_on_table(obj.vertices)
            self.objects[spec] = (obj, invert_pose(self._scene.arm("hander").X_WB) @ X_WO)
        return self.objects[spec]


def sample_trace(
    evaluations: np.ndarray, best: np.ndarray, n_iterations: int, step: int
) -> tuple[list[int], list[float | None]]:
    """The best cost after every `step` iterations (and after the first batch).

    `evaluations` (H,) ascending, `best` (H,) the best cost after each batch (the
    annealer's history); the value at iteration i is the best after the last batch that
    ended at or before i. Non-finite costs (no feasible state yet) become None.
    """
    grid = [int(evaluations[0])] + [i for i in range(step, n_iterations + 1, step)]
    if grid[-1] != n_iterations:
        grid.append(n_iterations)
    grid = sorted(set(grid))
    at = np.searchsorted(evaluations, grid, side="right") - 1
    values = [float(best[j]) if np.isfinite(best[j]) else None for j in at]
    return grid, values


def measure_trace(spec: TraceSpec, setup: PlannerSetup | None = None) -> dict:
    """Plan the hander's grasps (Algorithm 1 steps 1-2) and record the first annealing
    run's best cost against its iterations (see `sample_trace`)."""
    from handoff_core.annealing import recording
    from handoff_core.params import HanderParams

    setup = setup or PlannerSetup(spec.scene)
    obj, X_BO = setup.place(spec.object)
    start = time.perf_counter()
    with recording() as runs:
        plan = setup.hander.plan(
            obj, X_BO, HanderParams(n_iterations=spec.n_iterations, seed=spec.seed)
        )
    first = next(r for stage, r in runs if stage == "annealing")
    iterations, best = sample_trace(
        first.history_evaluations, first.history_best, spec.n_iterations, spec.step
    )
    return {
        **asdict(spec),
        "iterations": iterations,
        "best": best,
        "plan_best_cost": plan.stats["best_cost"],
        "n_grasps": len(plan.grasps),
        "wall_time": time.perf_counter() - start,
    }


def measure_time(
    spec: TimingSpec,
    setup: PlannerSetup | None = None,
    yardstick: Callable[[], float | None] | None = None,
) -> dict:
    """Time all of Algorithm 1 once in this process (see the module docstring).

    `timing` is the plan's own breakdown [s]; `hander_iterations` / `receiver_iterations`
    count the cost evaluations actually made (restarts add to n_h, a hander plan short
    of K grasps has fewer receiver runs), `nominal_iterations` is n_h + K n_r of eq 5.1.
    """
    from handoff_core.algorithm1 import plan_handoff
    from handoff_core.annealing import recording
    from handoff_core.params import HanderParams, ReceiverParams

    setup = setup or PlannerSetup(spec.scene)
    obj, X_BO = setup.place(spec.object)
    hander = HanderParams(n_iterations=spec.n, k=spec.k, seed=spec.seed)
    receiver = ReceiverParams(
        n_iterations=spec.n, k=spec.k, seed=spec.seed, target_angle=setup.target_angle
    )
    ys = yardstick() if yardstick is not None else None
    wall, cpu = time.perf_counter(), time.process_time()
    with recording() as runs:
        plan = plan_handoff(setup.hander, setup.receiver, obj, X_BO, hander, receiver, None, 1)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {
        **asdict(spec),
        "wall_time": wall,
        "cpu_time": cpu,
        "yardstick": ys,
        "timing": dict(plan.timing),
        "nominal_iterations": spec.n + spec.k * spec.n,
        "hander_iterations": sum(r.n_evaluations for s, r in runs if not s.startswith("receiver")),
        "receiver_iterations": sum(r.n_evaluations for s, r in runs if s.startswith("receiver")),
        "receiver_runs": sum(s.startswith("receiver") for s, _ in runs),
        "n_grasps": len(plan.grasps),
    }


@dataclass
class RunSummary:
    """What `run` did: measurements asked for, already stored, made; wall time [s]."""

    requested: int
    skipped: int
    ran: int
    wall_time: float


def run(
    specs: Sequence[Spec],
    store: PlanningStore,
    on_record: Callable[[dict], None] | None = None,
    yardstick: Callable[[], float | None] | None = None,
    show_progress: bool = True,
) -> RunSummary:
    """Measure the specs not yet in `store`, in order, one at a time in this process (the
    timed plans must not share the CPU with other measurements), appending each record
    as it ends and a run line at the end. A warm-up plan (not stored) precedes the first
    timed one, so imports and caches are not timed. `yardstick()` [s] (default: the
    machine's, `evaluation.yardstick`) is measured before each timed plan and around the
    run."""
    from tqdm import tqdm

    if yardstick is None:
        from handoff_core.evaluation.yardstick import yardstick
    done = store.done()
    todo = [s for s in specs if s.key not in done]
    started, t0 = time.time(), time.perf_counter()
    y_before = yardstick() if todo else None
    setups: dict[str, PlannerSetup] = {}
    warmed: set[str] = set()
    for spec in tqdm(todo, desc="planning figures", unit="plan", disable=not show_progress):
        if spec.scene not in setups:
            setups[spec.scene] = PlannerSetup(spec.scene)
        setup = setups[spec.scene]
        if isinstance(spec, TraceSpec):
            record = measure_trace(spec, setup)
        else:
            if spec.scene not in warmed:
                measure_time(TimingSpec(spec.object, spec.seed, WARM_UP, 1, spec.scene), setup)
                warmed.add(spec.scene)
            record = measure_time(spec, setup, yardstick)
        store.append(record)
        if on_record is not None:
            on_record(record)
    summary = RunSummary(len(specs), len(specs) - len(todo), len(todo), time.perf_counter() - t0)
    if todo:
        store.append(
            {
                "kind": "run",
                "started": started,
                "requested": summary.requested,
                "skipped": summary.skipped,
                "ran": summary.ran,
                "wall_time": round(summary.wall_time, 1),
                "yardstick_before": y_before,
                "yardstick_after": yardstick(),
                "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            }
        )
    return summary


# --- analysis: from the saved records alone --------------------------------------------


@dataclass
class CostCurves:
    """Fig 5.1: the traces of the longest budget, per object the mean over its seeds.

    `iterations` (P,) the common grid; `mean[o]` (P,) the mean best cost (nan where a
    seed had no feasible state yet); `normalized[o]` (mean - final) / (first - final),
    1 at the first finite point, 0 at the end; `average` the mean of the normalized
    curves over the objects (over those with a value at that point). `drop(curve, i)`
    = 100 (1 - normalized at i) [%]: the share of the whole decrease reached by
    iteration i, the thesis' "dropped 71.8 %".
    """

    n_iterations: int
    iterations: np.ndarray
    seeds: dict[str, list[int]]
    mean: dict[str, np.ndarray]
    normalized: dict[str, np.ndarray]
    average: np.ndarray

    def at(self, curve: np.ndarray, iteration: int) -> float:
        """The curve's value at `iteration` (the last saved point at or before it)."""
        j = int(np.searchsorted(self.iterations, iteration, side="right")) - 1
        return float(curve[j]) if j >= 0 else math.nan

    def drop(self, curve: np.ndarray, iteration: int) -> float:
        """100 (1 - normalized at `iteration`) [%]; nan beyond the traces."""
        if iteration > self.n_iterations:
            return math.nan
        return 100.0 * (1.0 - self.at(curve, iteration))

    def settled(self, curve: np.ndarray) -> int:
        """The first saved iteration from which `curve` stays at its final value."""
        moving = np.flatnonzero(~(curve == curve[-1]))
        return int(self.iterations[moving[-1] + 1]) if moving.size else int(self.iterations[0])


def normalize(curve: np.ndarray) -> np.ndarray:
    """(curve - final) / (first finite - final); nan where undefined (a flat curve)."""
    finite = np.flatnonzero(np.isfinite(curve))
    if not finite.size or curve[finite[0]] == curve[-1]:
        return np.full_like(curve, math.nan)
    return (curve - curve[-1]) / (curve[finite[0]] - curve[-1])


def cost_curves(records: Iterable[dict]) -> CostCurves | None:
    """Fig 5.1's curves from the cost_trace records of the longest budget (None if none)."""
    traces = [r for r in records if r.get("kind") == "cost_trace"]
    if not traces:
        return None
    n = max(r["n_iterations"] for r in traces)
    traces = [r for r in traces if r["n_iterations"] == n]
    grid = traces[0]["iterations"]
    traces = [r for r in traces if r["iterations"] == grid]  # one step size
    seen = list(dict.fromkeys(r["object"] for r in traces))
    objects = [o for o in KNOWN_OBJECT_IDS if o in seen] + [
        o for o in seen if o not in KNOWN_OBJECT_IDS
    ]
    seeds, mean, normalized = {}, {}, {}
    for o in objects:
        mine = [r for r in traces if r["object"] == o]
        values = np.array([[math.nan if v is None else v for v in r["best"]] for r in mine])
        seeds[o] = [r["seed"] for r in mine]
        mean[o] = values.mean(axis=0)
        normalized[o] = normalize(mean[o])
    stacked = np.array([normalized[o] for o in objects])
    with np.errstate(invalid="ignore"):  # objects with no feasible state yet are left out
        counts = np.isfinite(stacked).sum(axis=0)
        average = np.where(counts > 0, np.nansum(stacked, axis=0) / np.maximum(counts, 1), np.nan)
    return CostCurves(n, np.array(grid), seeds, mean, normalized, average)


@dataclass(frozen=True)
class LineFit:
    """T = intercept + slope N by least squares, and t_i of eq 5.1 (T = t_i N, the line
    through the origin: t_i = sum(N T) / sum(N^2)); N iterations, T [s]."""

    slope: float
    intercept: float
    t_i: float
    points: int


def fit_line(N: Sequence[float], T: Sequence[float]) -> LineFit:
    """Fit eq 5.1 to times T [s] of N = n_h + K n_r iterations (see `LineFit`); a single
    point (or one N) gives the slope of the line through the origin and no intercept."""
    x, y = np.asarray(N, dtype=float), np.asarray(T, dtype=float)
    if x.size == 0:
        return LineFit(math.nan, math.nan, math.nan, 0)
    t_i = float(x @ y / (x @ x))
    if np.unique(x).size < 2:
        return LineFit(t_i, 0.0, t_i, int(x.size))
    slope, intercept = np.polyfit(x, y, 1)
    return LineFit(float(slope), float(intercept), t_i, int(x.size))


@dataclass
class TimingPoint:
    """The timed plans of one (n, K): medians over the seeds."""

    n: int
    k: int
    nominal: int
    wall: float
    cpu: float
    yardstick: float
    seeds: int


def timing_points(records: Iterable[dict]) -> dict[tuple[int, int], TimingPoint]:
    """(n, K) -> the median wall and CPU time [s] and yardstick [s] of its timed plans."""
    out: dict[tuple[int, int], list[dict]] = {}
    for r in records:
        if r.get("kind") == "plan_time":
            out.setdefault((r["n"], r["k"]), []).append(r)

    def median(rs: list[dict], key: str) -> float:
        values = [r[key] for r in rs if r.get(key) is not None]
        return statistics.median(values) if values else math.nan

    return {
        nk: TimingPoint(nk[0], nk[1], rs[0]["nominal_iterations"], median(rs, "wall_time"),
                        median(rs, "cpu_time"), median(rs, "yardstick"), len(rs))
        for nk, rs in sorted(out.items())
    }  # fmt: skip


def figure_points(
    points: dict[tuple[int, int], TimingPoint],
) -> tuple[list[TimingPoint], list[TimingPoint], int, int]:
    """(Fig 5.2's points: n varies at the K most often timed; Fig 5.3's: K varies at the n
    most often timed; that K; that n)."""
    if not points:
        return [], [], 0, 0
    k_counts = statistics.multimode([k for _, k in points])
    n_counts = statistics.multimode([n for n, _ in points])
    k_fixed = DEFAULT_K_FIXED if DEFAULT_K_FIXED in k_counts else k_counts[0]
    n_fixed = DEFAULT_N_FIXED if DEFAULT_N_FIXED in n_counts else n_counts[0]
    by_n = [p for (n, k), p in points.items() if k == k_fixed]
    by_k = [p for (n, k), p in points.items() if n == n_fixed]
    return by_n, by_k, k_fixed, n_fixed


def timing_fits(points: Sequence[TimingPoint], what: str = "wall") -> LineFit:
    """Eq 5.1 fitted to the points' median `what` time ("wall" or "cpu")."""
    return fit_line([p.nominal for p in points], [getattr(p, what) for p in points])


# --- the report's section and figures --------------------------------------------------


def _ms(value: float) -> str:
    return "-" if value != value else f"{1e3 * value:.3f}"


def _pct(value: float) -> str:
    return "-" if value != value else f"{value:.1f} %"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def markdown(records: list[dict], runs: list[dict]) -> list[str]:
    """The report's section on Figs 5.1-5.3 (markdown lines; empty without records)."""
    curves = cost_curves(records)
    points = timing_points(records)
    if curves is None and not points:
        return []
    out = ["## Planning: cost against iterations, plan time against n and K (Figs 5.1-5.3)",
           "", "Generated by `handoff evaluate-planning` from `planning.jsonl`.", ""]  # fmt: skip
    for r in runs:
        y0, y1 = r.get("yardstick_before"), r.get("yardstick_after")
        ys = "yardstick n/a" if y0 is None else f"yardstick {y0:.3f} s before"
        if y1 is not None:
            ys += f", {y1:.3f} s after"
        load = r.get("load_average")
        la = "" if not load else f", load average {load[0]:.1f} at the end"
        out.append(
            f"- Run started {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(r['started']))}: "
            f"{r['ran']} of the {r['requested']} measurements asked for in "
            f"{r['wall_time'] / 60:.1f} min in one process ({ys}{la}; {r['skipped']} already "
            "done)."
        )
    out.append("")
    if curves is not None:
        out += _cost_section(curves)
    if points:
        out += _timing_section(points)
    while out[-1] == "":
        out.pop()
    return out


def _cost_section(c: CostCurves) -> list[str]:
    objects = list(c.mean)
    seeds = sorted({s for v in c.seeds.values() for s in v})
    text = (
        "The hander's annealing (Algorithm 1 step 1: C_h of eq 3.1, terms eqs 3.2-3.5, the "
        f"collision test and the IK avoid list of §3.2.2) of n_h = {c.n_iterations} "
        f"iterations on each object, seeds {', '.join(map(str, seeds))}: the best cost so "
        "far, mean of the seeds. Drop at i = 100 (c_0 - c_i) / (c_0 - c_end) %, c_0 the "
        "first saved value at which every seed had a collision-free state (c_0 at: after "
        "the first batch of chains, or later when a seed's first batch all collided), "
        "c_end the final value; the average row is the "
        "mean of the objects' normalized curves; settled at: the first saved iteration "
        "from which the curve stays at c_end. Our temperature schedule is scaled to the "
        "budget (eq 3.11 with Ingber's c), so a run of n_h = 70000 cools sooner than "
        f"these {c.n_iterations}-iteration runs pass 70,000."
    )
    out = ["### Fig 5.1: the lowest cost found against the iterations", "", text, ""]
    header = ["object", "runs", "c_0", *(f"c at {i}" for i in DROP_AT), "c_end",
              *(f"drop by {i}" for i in DROP_AT), "settled at", "c_0 at"]  # fmt: skip
    rows = []
    for o in objects:
        m = c.mean[o]
        finite = np.flatnonzero(np.isfinite(m))
        first, first_at = (m[finite[0]], str(c.iterations[finite[0]])) if finite.size else (
            math.nan, "-")  # fmt: skip
        rows.append([o, str(len(c.seeds[o])), f"{first:.4g}",
                     *(f"{c.at(m, i):.4g}" if i <= c.n_iterations else "-" for i in DROP_AT),
                     f"{m[-1]:.4g}", *(_pct(c.drop(c.normalized[o], i)) for i in DROP_AT),
                     str(c.settled(m)), first_at])  # fmt: skip
    rows.append(["average (normalized)", str(sum(len(v) for v in c.seeds.values())), "1",
                 *(f"{c.at(c.average, i):.3f}" if i <= c.n_iterations else "-" for i in DROP_AT),
                 "0", *(_pct(c.drop(c.average, i)) for i in DROP_AT),
                 str(c.settled(c.average)), str(c.iterations[0])])  # fmt: skip
    rows.append(["thesis (§5.1)", "3 per object", "-", "-", "-", "-",
                 *(_pct(THESIS["drop"][i]) for i in DROP_AT),
                 f"after {THESIS['lowest_after']}", "-"])  # fmt: skip
    out += _table(header, rows)
    return [*out, "", f"![Fig 5.1](figures/{FIGURES['5.1']})", ""]


def _timing_section(points: dict[tuple[int, int], TimingPoint]) -> list[str]:
    by_n, by_k, k_fixed, n_fixed = figure_points(points)
    everything = list(points.values())
    yardsticks = [p.yardstick for p in everything if p.yardstick == p.yardstick]
    ys = statistics.median(yardsticks) if yardsticks else math.nan
    out = ["### Figs 5.2 and 5.3: the time of Algorithm 1 against n and against K", "",
           "All of Algorithm 1 (the hander's plan, then one receiver run per hander grasp: "
           "the `handoff plan --pairs` path) in one process without receiver workers, "
           "n_h = n_r = n, K_h = K_r = K (K sets the receiver runs of eq 5.1 and also "
           "the receivers each run closes, scores and hull-tests, so Fig 5.3's fixed cost "
           "grows with K too); wall time and the process's CPU time, median of "
           "the seeds timed. Times depend on the machine and on its load: each plan's "
           "yardstick (`shared/tools/yardstick.py`, total) was measured just before it, and "
           f"t_i is also given scaled to a yardstick of {REFERENCE_YARDSTICK} s "
           "(t_i x 0.25 / yardstick). The thesis timed one thread on an Intel i7-4700HQ "
           "at 2.4 GHz.", ""]  # fmt: skip

    def figure(p: TimingPoint) -> str:
        return ", ".join(f for f, pts in (("5.2", by_n), ("5.3", by_k)) if p in pts) or "-"

    rows = [[figure(p), str(p.n),
             str(p.k), str(p.nominal), str(p.seeds), f"{p.wall:.2f}", f"{p.cpu:.2f}",
             f"{p.yardstick:.3f}", _ms(p.wall / p.nominal), _ms(p.cpu / p.nominal)]
            for p in everything]  # fmt: skip
    out += _table(["figure", "n", "K", "N = n_h + K n_r", "seeds", "wall s", "CPU s",
                   "yardstick s", "wall / N ms", "CPU / N ms"], rows)  # fmt: skip
    out += ["", "Eq 5.1, T_e = (n_h + K n_r) t_i, fitted: t_i through the origin (eq 5.1) and "
            "the least-squares line T = a + b N (a: the fixed cost of a plan: closing, GWS, "
            "IK).", ""]  # fmt: skip
    rows = []
    for label, pts in (
        (f"Fig 5.2 (K = {k_fixed})", by_n),
        (f"Fig 5.3 (n = {n_fixed})", by_k),
        ("all points", everything),
    ):
        wall, cpu = timing_fits(pts, "wall"), timing_fits(pts, "cpu")
        y = [p.yardstick for p in pts if p.yardstick == p.yardstick]
        scale = REFERENCE_YARDSTICK / statistics.median(y) if y else math.nan
        rows.append([label, str(wall.points), _ms(wall.t_i), _ms(wall.slope),
                     f"{wall.intercept:.2f}", _ms(cpu.t_i), _ms(cpu.slope),
                     f"{cpu.intercept:.2f}", _ms(wall.t_i * scale)])  # fmt: skip
    rows.append(["thesis (§5.2.1)", "-", _ms(THESIS["t_i"]), "-", "-", "-", "-", "-", "-"])
    out += _table(["data", "points", "t_i wall ms", "slope b wall ms", "a wall s", "t_i CPU ms",
                   "slope b CPU ms", "a CPU s",
                   f"t_i wall at yardstick {REFERENCE_YARDSTICK} s ms"], rows)  # fmt: skip
    out += ["", _load_note(everything, ys), ""]
    out.append(f"![Fig 5.2](figures/{FIGURES['5.2']}) ![Fig 5.3](figures/{FIGURES['5.3']})")
    return [*out, ""]


def _load_note(points: Sequence[TimingPoint], yardstick: float) -> str:
    """What the wall / CPU ratio of the timed plans says about the machine's load."""
    ratios = [p.wall / p.cpu for p in points if p.cpu > 0]
    ys = "n/a" if yardstick != yardstick else f"{yardstick:.3f} s"
    if not ratios:
        return f"Median yardstick of the timed plans: {ys}."
    ratio = statistics.median(ratios)
    text = (
        f"Median yardstick of the timed plans: {ys} (reference {REFERENCE_YARDSTICK} s); "
        f"median wall / CPU time: {ratio:.1f}."
    )
    if ratio > 1.5:
        text += (
            " The planner did not have a core to itself (the machine was shared), so the "
            "wall times measure its load as much as the planner; t_i CPU is this "
            "implementation's cost per iteration on one core."
        )
    return text


def figures(records: list[dict], directory: Path) -> list[Path]:
    """Figs 5.1-5.3 as PNGs in `directory` (those with data): the mean best cost per
    object and the normalized curves (1000 x 400 px), the time against n and against K
    with the fitted lines (600 x 400 px each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    curves = cost_curves(records)
    if curves is not None:
        fig, (raw, norm) = plt.subplots(1, 2, figsize=(10, 4))
        x = curves.iterations / 1000
        for o, m in curves.mean.items():
            raw.plot(x, m, label=o)
            norm.plot(x, curves.normalized[o], lw=0.8, alpha=0.7)
        norm.plot(x, curves.average, "k", lw=2, label="mean of the objects")
        drops = [i for i in DROP_AT if i <= curves.n_iterations]
        norm.plot([i / 1000 for i in drops], [1 - THESIS["drop"][i] / 100 for i in drops],
                  "rs", label="thesis §5.1")  # fmt: skip
        for i in drops:
            norm.axvline(i / 1000, color="grey", ls=":", lw=0.8)
        raw.set(xlabel="iterations [thousands]", ylabel="lowest cost found (mean of seeds)",
                title="Best cost of the hander's annealing")  # fmt: skip
        norm.set(xlabel="iterations [thousands]", ylabel="(c - c_end) / (c_0 - c_end)",
                 ylim=(-0.02, 1.02), title="Normalized (Fig 5.1)")  # fmt: skip
        raw.legend(fontsize=7)
        norm.legend(fontsize=7)
        fig.tight_layout()
        paths.append(directory / FIGURES["5.1"])
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    by_n, by_k, k_fixed, n_fixed = figure_points(timing_points(records))
    for number, pts, attr, label in (
        ("5.2", by_n, "n", f"iterations per run n (K = {k_fixed})"),
        ("5.3", by_k, "k", f"K (n = {n_fixed})"),
    ):
        if not pts:
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        xs = np.array([getattr(p, attr) for p in pts], dtype=float)
        nominal = np.array([p.nominal for p in pts], dtype=float)
        for what, marker, color in (("wall", "o", "C0"), ("cpu", "s", "C2")):
            fit = timing_fits(pts, what)
            ys = [getattr(p, what) for p in pts]
            ax.plot(xs, ys, marker, color=color, label=f"{what} (t_i = {_ms(fit.t_i)} ms)")
            ax.plot(xs, fit.intercept + fit.slope * nominal, "--", color=color, lw=0.8)
        ax.plot(xs, THESIS["t_i"] * nominal, "k:", label="thesis eq 5.1, t_i = 0.83 ms")
        ax.set(xlabel=label, ylabel="time of Algorithm 1 [s] (log)", yscale="log",
               title=f"Fig {number}: plan time on this machine")  # fmt: skip
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(directory / FIGURES[number])
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths
