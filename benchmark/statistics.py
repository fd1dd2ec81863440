"""Statistics over training seeds: mean ± standard error, and interval estimates in the spirit
of ``rliable`` (Agarwal et al., 2021).

A leaderboard cell is one task (domain × split × tier), so the stratified bootstrap reduces to
resampling that cell's seeds; comparing two methods resamples each one's seeds independently
(the strata are the two methods). ``scipy.stats.bootstrap`` does the resampling; what is written
here is only the statistics it is asked for. Percentile intervals, 95 %, a fixed seed so that a
table regenerated from the same records shows the same intervals.

With 5 seeds the percentile bootstrap is coarse (it cannot reach outside the observed values);
the tables say so and report it beside mean ± s.e., not instead of it.
"""

from __future__ import annotations

import math
import warnings
from typing import Iterable, Sequence

import numpy as np

CONFIDENCE = 0.95
RESAMPLES = 5000
SEED = 0


def mean_se(values: Iterable[float]) -> tuple[float, float | None, int]:
    """Mean, standard error (sample std with ddof 1 over √n; None for one value) and n — the
    mean ± s.e. of every table cell and figure band."""
    v = [float(x) for x in values]
    n = len(v)
    if n == 0:
        raise ValueError("mean_se needs at least one value")
    m = sum(v) / n
    if n == 1:
        return m, None, 1
    var = sum((x - m) ** 2 for x in v) / (n - 1)
    return m, math.sqrt(var) / math.sqrt(n), n


def bootstrap_ci(values: Sequence[float], *, confidence: float = CONFIDENCE,
                 resamples: int = RESAMPLES) -> tuple[float, float] | None:
    """Percentile bootstrap interval of the mean over seeds; None for fewer than two values."""
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2:
        return None
    if np.all(v == v[0]):
        return float(v[0]), float(v[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns about degenerate resamples of tiny samples
        res = bootstrap((v,), np.mean, confidence_level=confidence, n_resamples=resamples, method="percentile",
                        random_state=np.random.default_rng(SEED), vectorized=True, axis=-1)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def probability_of_improvement(x: Sequence[float], y: Sequence[float], *, lower_is_better: bool = True) -> float:
    """P(X better than Y) for one run of each drawn at random: the Mann–Whitney U statistic over
    the n·m seed pairs divided by n·m, ties counted one half (rliable's definition per task)."""
    a, b = np.asarray(x, dtype=np.float64)[..., :, None], np.asarray(y, dtype=np.float64)[..., None, :]
    better = (a < b) if lower_is_better else (a > b)
    return (better + 0.5 * (a == b)).mean(axis=(-2, -1))


def improvement_ci(x: Sequence[float], y: Sequence[float], *, lower_is_better: bool = True,
                   confidence: float = CONFIDENCE, resamples: int = RESAMPLES) -> tuple[float, float, float] | None:
    """(P(X better than Y), low, high): the point estimate and its bootstrap interval, the two
    methods' seeds resampled independently. None when either has fewer than two seeds."""
    from scipy.stats import bootstrap

    xs, ys = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(xs) < 2 or len(ys) < 2:
        return None
    point = float(probability_of_improvement(xs, ys, lower_is_better=lower_is_better))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bootstrap((xs, ys), lambda a, b, axis=-1: probability_of_improvement(a, b, lower_is_better=lower_is_better),
                        confidence_level=confidence, n_resamples=resamples, method="percentile",
                        random_state=np.random.default_rng(SEED), vectorized=True, axis=-1)
    low, high = res.confidence_interval.low, res.confidence_interval.high
    if not np.isfinite(low):  # a degenerate resample distribution (all resamples equal)
        low = high = point
    return point, float(low), float(high)


def verdict(ci: tuple[float, float, float] | None) -> str:
    """``better`` / ``worse`` when the interval excludes 0.5, else ``n.s.`` (not significant)."""
    if ci is None:
        return "–"
    _, low, high = ci
    if low > 0.5:
        return "better"
    if high < 0.5:
        return "worse"
    return "n.s."
