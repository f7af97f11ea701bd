"""The statistics of the report: Wilson score intervals and Spearman's rank correlation.

- `wilson_interval(k, n)`: the Wilson score interval of a success proportion k / n,
  center (p + z^2 / 2n) / (1 + z^2 / n), half-width
  z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n), z = 1.96 for 95 % [-].
- `spearman_rho(x, y)`: Spearman's rho, the Pearson correlation of the ranks of x and
  y (ties get their mean rank; scipy.stats.spearmanr), as the thesis' Table 5.2 uses it;
  NaN when either side is constant (no ranking to correlate).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from handoff_core.evaluation.spec import EvaluationError

Z_95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """(low, high) of the Wilson score interval of k successes in n trials; (0, 1) for n = 0."""
    if n < 0 or k < 0 or k > n:
        raise EvaluationError(f"need 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denominator = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, center - half), min(1.0, center + half)


def spearman_rho(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rho between paired samples x and y; NaN if either is constant."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise EvaluationError(f"need two samples of one length, got {x.shape} and {y.shape}")
    if x.size < 2 or np.all(x == x[0]) or np.all(y == y[0]):
        return math.nan
    return float(spearmanr(x, y).statistic)
