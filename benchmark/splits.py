"""Factor intervals, the interpolation / extrapolation splits and demo factor sampling (README "The protocol")."""

from __future__ import annotations

import numpy as np

NUM_INTERVALS = 5
DEMOS_PER_INTERVAL = 5
SPLITS: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    # name: (train interval indices, test interval indices), 0-based I1..I5
    "interpolation": ((0, 2, 4), (1, 3)),
    "extrapolation": ((1, 3), (0, 4)),
}


class UnknownSplitError(KeyError):
    def __str__(self) -> str:
        return self.args[0]


def check_split(split: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    if split not in SPLITS:
        raise UnknownSplitError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    return SPLITS[split]


def intervals(factor_range: tuple[float, float]) -> np.ndarray:
    """(5, 2) array of [lo, hi] for I1..I5."""
    lo, hi = factor_range
    edges = np.linspace(lo, hi, NUM_INTERVALS + 1)
    return np.stack([edges[:-1], edges[1:]], axis=1)


def midpoints(factor_range: tuple[float, float], which: tuple[int, ...]) -> np.ndarray:
    iv = intervals(factor_range)[list(which)]
    return iv.mean(axis=1)


def train_midpoints(factor_range: tuple[float, float], split: str) -> np.ndarray:
    return midpoints(factor_range, check_split(split)[0])


def test_midpoints(factor_range: tuple[float, float], split: str) -> np.ndarray:
    return midpoints(factor_range, check_split(split)[1])


def sample_demo_factors(factor_range: tuple[float, float], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The 25 demo factor targets: interval mean + N(0, (width / 8)²), clipped into the interval.

    Returns (omega (25,), interval index (25,)), interval-major (5 demos of I1, then I2, …).
    """
    rng = np.random.default_rng(seed)
    iv = intervals(factor_range)
    width = iv[0, 1] - iv[0, 0]
    idx = np.repeat(np.arange(NUM_INTERVALS), DEMOS_PER_INTERVAL)
    omega = iv[idx].mean(axis=1) + rng.normal(0.0, width / 8.0, size=len(idx))
    omega = np.clip(omega, iv[idx, 0], iv[idx, 1])
    return omega, idx


def uniform_over(iv: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n values uniform over a union of equal-width intervals (rows of ``iv``)."""
    which = rng.integers(0, len(iv), size=n)
    return rng.uniform(iv[which, 0], iv[which, 1])
