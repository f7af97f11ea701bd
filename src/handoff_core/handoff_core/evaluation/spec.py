"""What one trial is (`TrialSpec`), the groups that share a plan, and the protocol.

A trial is one executed handoff: (object, method, seed, rank) with the planning budget
n_h, K_h, n_r, K_r and the scene. The trials of one (object, method, seed) form a group:
they execute ranks 1..K_h of one plan. `protocol` lists the trials of a run in a fixed
order; parsing helpers turn the CLI's lists ("1,2,3", "1-6") into values.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass

from handoff_core.errors import HandoffError
from handoff_core.execution.params import ExecutionParams
from handoff_core.scene import DEFAULT_SCENE


class EvaluationError(HandoffError):
    """Bad input to the evaluation (unknown method, empty or malformed list, bad directory)."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial: execute the hander grasp of `rank` (1 = best) of the plan of
    (object, method, seed), planned with n_hander / k_hander / n_receiver / k_receiver
    (n_h, K_h, n_r, K_r of Algorithm 1) in `scene`, by the executive with `replan`
    (`cli_defaults.REPLAN_MODES`) and `placement` ("optimize" or "fixed"). The
    defaults are `ExecutionParams()`'s: a cold re-plan at the fixed handoff pose (the
    settings of the trials recorded before these two fields existed)."""

    object: str
    method: str
    seed: int
    rank: int
    n_hander: int = ExecutionParams().n_hander
    k_hander: int = ExecutionParams().k_hander
    n_receiver: int = ExecutionParams().n_receiver
    k_receiver: int = ExecutionParams().k_receiver
    scene: str = DEFAULT_SCENE
    replan: str = "cold"
    placement: str = ExecutionParams().placement

    @property
    def key(self) -> tuple[str, str, int, int]:
        """(object, method, seed, rank): what identifies a trial in the store."""
        return (self.object, self.method, self.seed, self.rank)

    @property
    def group(self) -> tuple:
        """What the trials sharing one plan have in common (all but the rank)."""
        return (self.object, self.method, self.seed, self.n_hander, self.k_hander,
                self.n_receiver, self.k_receiver, self.scene, self.replan,
                self.placement)  # fmt: skip

    def to_dict(self) -> dict:
        return asdict(self)

    def differences(self, record: dict) -> list[str]:
        """The settings in which a stored trial `record` of the same key differs from this
        spec ("n_hander 2000, not 70000"); a field the record lacks has its default."""
        out = []
        for name, value in self.to_dict().items():
            stored = record.get(name, getattr(TrialSpec, name, None))
            if stored != value:
                out.append(f"{name} {stored}, not {value}")
        return out


def protocol(
    objects: Sequence[str],
    seeds: Sequence[int],
    ranks: Sequence[int],
    methods: Sequence[str],
    **budget,
) -> list[TrialSpec]:
    """Every (seed, method, object, rank) trial, in that order; `budget`: TrialSpec fields.

    Seed-major: a run stopped early holds whole seeds of every method and object, a
    fair comparison. Ranks above k_hander would have no grasp: EvaluationError.
    """
    k = budget.get("k_hander", ExecutionParams().k_hander)
    if max(ranks) > k:
        raise EvaluationError(f"rank {max(ranks)} above K_h = {k}: the plan has no such grasp")
    return [
        TrialSpec(object=o, method=m, seed=s, rank=r, **budget)
        for s in seeds
        for m in methods
        for o in objects
        for r in ranks
    ]


def groups(specs: Iterable[TrialSpec]) -> dict[tuple, list[TrialSpec]]:
    """The trials by `TrialSpec.group`, in first-seen order, ranks ascending."""
    out: dict[tuple, list[TrialSpec]] = {}
    for s in specs:
        out.setdefault(s.group, []).append(s)
    return {g: sorted(v, key=lambda s: s.rank) for g, v in out.items()}


def parse_list(text: str, what: str) -> list[str]:
    """Comma-separated non-empty items, or EvaluationError."""
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise EvaluationError(f"{what}: expected a comma-separated list, got {text!r}")
    if len(set(items)) != len(items):
        raise EvaluationError(f"{what}: repeated item in {text!r}")
    return items


def parse_ints(text: str, what: str, low: int = 0) -> list[int]:
    """Integers >= low from "1,2,3", "1-6" or a mix ("1-3,5"), ascending, or EvaluationError."""
    out: set[int] = set()
    for item in parse_list(text, what):
        try:
            if "-" in item[1:]:
                a, b = item.split("-", 1) if item[0] != "-" else (item, "")
                first, last = int(a), int(b)
                if last < first:
                    raise ValueError
                out.update(range(first, last + 1))
            else:
                out.add(int(item))
        except ValueError:
            raise EvaluationError(f"{what}: {item!r} is not an integer or a range a-b") from None
    if min(out) < low:
        raise EvaluationError(f"{what}: values must be >= {low}, got {min(out)}")
    return sorted(out)
