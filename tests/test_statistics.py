import numpy as np
import pytest

from gsd_bench.statistics import bootstrap_ci, improvement_ci, probability_of_improvement, verdict


def test_bootstrap_interval_brackets_the_mean_and_is_reproducible():
    v = [0.2, 0.4, 0.1, 0.5, 0.3]
    low, high = bootstrap_ci(v)
    assert low < np.mean(v) < high and min(v) <= low and high <= max(v)
    assert bootstrap_ci(v) == (low, high)
    assert bootstrap_ci([0.3]) is None
    assert bootstrap_ci([0.3, 0.3, 0.3]) == (0.3, 0.3)


def test_probability_of_improvement_counts_seed_pairs_and_half_ties():
    assert probability_of_improvement([1, 2], [3, 4]) == 1.0
    assert probability_of_improvement([3, 4], [1, 2]) == 0.0
    assert probability_of_improvement([1, 3], [2, 3]) == pytest.approx((1 + 1 + 0 + 0.5) / 4)
    assert probability_of_improvement([1, 2], [3, 4], lower_is_better=False) == 0.0


def test_improvement_verdict_needs_the_interval_to_exclude_one_half():
    separated = improvement_ci([0.1, 0.12, 0.11, 0.13, 0.1], [0.3, 0.32, 0.31, 0.35, 0.33])
    assert separated[0] == 1.0 and verdict(separated) == "better"
    overlapping = improvement_ci([0.1, 0.3, 0.2, 0.25, 0.15], [0.12, 0.28, 0.22, 0.2, 0.18])
    assert overlapping[1] < 0.5 < overlapping[2] and verdict(overlapping) == "n.s."
    assert verdict(improvement_ci([0.3, 0.31], [0.1, 0.11])) in ("worse", "n.s.")
    assert improvement_ci([0.1], [0.2, 0.3]) is None and verdict(None) == "–"
