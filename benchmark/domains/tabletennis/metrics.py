"""Table tennis's success rate and k-NN entropy (paper App. E.2, Eq. 8).

The paper's protocol: 200 latents × 5 trials; a latent succeeds when ≥ 3 of its 5 returns do, and
its factor is the mean return height over its successful trials; success rate = the fraction of
successful latents; entropy = the k-NN estimate (K = 50) over 100 successful latents subsampled.
``latent_metrics`` computes exactly that from per-trial outcomes (n, E).

The k-NN estimate is ``gsd_bench.metrics.knn_entropy`` (the evaluator's ``factor_spread`` uses
the same): a value is not its own neighbour, the mean runs over all M values, a zero distance
counts as 1e-9, ``scipy.spatial.cKDTree`` finds neighbours. Where fewer than K + 1 values exist
(small pools), K is lowered to M − 1; with fewer than 2 values the entropy is log 1e-9 (nothing
to spread — the collapsed end of the scale, still a finite number a record can hold).
"""

from __future__ import annotations

import numpy as np

from gsd_bench.metrics import KNN_FLOOR, KNN_K, knn_entropy

ENTROPY_SAMPLE = 100
"""M: successful latents (or trials) the entropy is computed over (App. E.2)."""
MIN_SUCCESSES = 3
SUBSAMPLE_SEED = 0


def entropy_of(values: np.ndarray, *, m: int = ENTROPY_SAMPLE, k: int = KNN_K, seed: int = SUBSAMPLE_SEED) -> float:
    """k-NN entropy of up to ``m`` values subsampled (seeded, without replacement) from ``values``."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(v) > m:
        v = v[np.sort(np.random.default_rng(seed).choice(len(v), size=m, replace=False))]
    if len(v) < 2:
        return float(np.log(KNN_FLOOR))
    return knn_entropy(v, min(k, len(v) - 1))


def latent_metrics(success: np.ndarray, height: np.ndarray, *, seed: int = SUBSAMPLE_SEED) -> dict[str, float]:
    """App. E.2 from per-trial outcomes: ``success`` (n, E) bool, ``height`` (n, E) return heights.

    Returns ``success_rate`` (latents with ≥ 3 successful trials, as a fraction) and
    ``knn_entropy`` (over ≤ 100 successful latents' mean successful height).
    """
    s = np.asarray(success, dtype=bool)
    h = np.asarray(height, dtype=np.float64)
    if s.shape != h.shape or s.ndim != 2:
        raise ValueError(f"success and height must both be (n, E), got {s.shape} and {h.shape}")
    good = s.sum(axis=1) >= MIN_SUCCESSES
    mean_h = np.where(s, h, 0.0).sum(axis=1) / np.maximum(s.sum(axis=1), 1)
    return {"success_rate": float(good.mean()), "knn_entropy": entropy_of(mean_h[good], seed=seed)}
