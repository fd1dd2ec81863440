import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gsd_bench.metrics import KS, knn_entropy, recovery_error


def test_recovery_error_hand_computed():
    # Pool of 20, K = 10: two rounds of exactly 10.
    factors = np.array([0.0] * 9 + [1.0] + [0.5] * 10)
    out = recovery_error(factors, np.array([1.0, 0.0]), ks=(10, 20))
    # desired 1.0: round 1 min |1 − v| = 0, round 2 = 0.5 -> 0.25; desired 0.0: 0 and 0.5 -> 0.25
    assert out["average"]["10"] == pytest.approx(0.25)
    assert out["worst"]["10"] == pytest.approx(0.25)
    # K = 20: one round with everything -> both desired values are hit exactly.
    assert out["average"]["20"] == 0.0


def test_recovery_error_average_and_worst_differ():
    factors = np.zeros(10)
    out = recovery_error(factors, np.array([0.0, 2.0]), ks=(10,))
    assert out["average"]["10"] == pytest.approx(1.0)
    assert out["worst"]["10"] == pytest.approx(2.0)


def test_exact_k_rounds_drop_the_remainder():
    # 25 behaviours, K = 10: two rounds; the last 5 (which would hit the target) are dropped.
    factors = np.array([1.0] * 20 + [0.0] * 5)
    out = recovery_error(factors, np.array([0.0]), ks=(10,))
    assert out["average"]["10"] == 1.0


def test_pool_smaller_than_k_is_an_error():
    with pytest.raises(ValueError, match="smaller than K"):
        recovery_error(np.zeros(30), np.array([0.0]))


def test_nan_factors_rejected():
    with pytest.raises(ValueError, match="NaN"):
        recovery_error(np.array([np.nan] * 60), np.array([0.0]))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-10, 10), min_size=50, max_size=300),
    st.lists(st.floats(-10, 10), min_size=1, max_size=4),
)
def test_worst_at_least_average_at_least_zero(factors, desired):
    out = recovery_error(np.array(factors), np.array(desired))
    for k in KS:
        assert out["worst"][str(k)] >= out["average"][str(k)] - 1e-12 >= -1e-12


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=100, max_size=200), st.floats(-5, 5))
def test_rounds_are_exactly_k(factors, desired):
    v = np.array(factors)
    out = recovery_error(v, np.array([desired]), ks=(10,))
    rounds = len(v) // 10
    manual = np.mean([np.abs(v[i * 10:(i + 1) * 10] - desired).min() for i in range(rounds)])
    assert out["average"]["10"] == pytest.approx(manual)


def test_knn_entropy_grows_with_spread():
    rng = np.random.default_rng(0)
    narrow = knn_entropy(rng.uniform(0, 1, 100), k=50)
    wide = knn_entropy(rng.uniform(0, 10, 100), k=50)
    assert wide - narrow == pytest.approx(np.log(10), abs=0.3)


def test_knn_entropy_excludes_the_point_itself_and_floors_ties():
    from gsd_bench.metrics import KNN_FLOOR

    # evenly spaced 0, 1, …, 9: the 2nd-nearest *other* point is at distance 1 (one on each side),
    # except at the two ends, where it is 2 (counting the point itself would give 1 everywhere)
    v = np.arange(10.0)
    expected = np.mean(np.log([2, 1, 1, 1, 1, 1, 1, 1, 1, 2]))
    assert knn_entropy(v, k=2) == pytest.approx(expected)
    # a collapsed pool: every distance 0 → the floor, finite and lowest
    assert knn_entropy(np.zeros(60), k=50) == pytest.approx(np.log(KNN_FLOOR))
    with pytest.raises(ValueError, match="more than k"):
        knn_entropy(np.arange(50.0), k=50)


def test_factor_spread_flags_a_collapsed_pool():
    from gsd_bench.metrics import factor_spread

    rng = np.random.default_rng(0)
    wide = factor_spread(rng.uniform(-1, 1, 500), (-1.0, 1.0))
    narrow = factor_spread(rng.normal(0.3, 0.02, 500), (-1.0, 1.0))
    assert not wide["collapsed"] and wide["range_90_fraction"] == pytest.approx(0.9, abs=0.05)
    assert narrow["collapsed"] and narrow["range_90"] < 0.2
    assert narrow["knn_entropy"] < wide["knn_entropy"]
    assert factor_spread(np.linspace(0, 1, 30), (0.0, 1.0))["knn_k"] == 29  # small pools lower K
