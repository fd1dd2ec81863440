"""Table tennis's success rate and k-NN entropy (paper App. E.2, Eq. 8).

The paper's protocol: 200 latents × 5 trials; a latent succeeds when ≥ 3 of its 5 returns do, and
its factor is the mean return height over its successful trials; success rate = the fraction of
successful latents; entropy = the k-NN estimate (K = 50) over 100 successful latents subsampled.
``latent_metrics`` computes exactly that from per-trial outcomes (n, E).

Eq. 8's sum is ``gsd_bench.metrics.knn_entropy`` (the evaluator's ``factor_spread`` uses the
same): a value is not its own neighbour, the mean runs over all M values, a zero distance counts
as 1e-9, ``scipy.spatial.cKDTree`` finds neighbours.

**Fewer than 100 successful latents.** The paper always has M = 100 (it made sure every method
succeeds on ≥ 50 % of 200 latents). Eq. 8 with K = 50 is not comparable across M: the 50th
neighbour of M values lies about 50 / M of the way through them, so fewer values read as more
spread (measured on uniform heights: +0.74 nats at M = 56, against the paper's M = 100). A method
below 50 % success is therefore scored at the paper's neighbour fraction, K = ⌊M / 2⌋, with the
Kozachenko–Leonenko sample-size terms (the estimator of differential entropy in one dimension is
mean log ρ_K + ψ(M) − ψ(K) + log 2), shifted so that it is exactly Eq. 8 at M = 100, K = 50:

    H = (1/M) Σ log ‖v_i − NN_K(v_i)‖ + [ψ(M) − ψ(K)] − [ψ(100) − ψ(50)],   K = max(1, ⌊50 M / 100⌋).

Measured over 400 draws each (uniform, normal and two-cluster heights; ``tests/test_tabletennis.py``):
at M = 20–80 this agrees with M = 100 to within 0.04 nats (0.09 for two clusters at M = 20),
where keeping K = 50 (lowered to M − 1) reads 0.15–0.67 too high even with the ψ terms. With ≥ 100 successful latents it is Eq. 8 to the bit.
With fewer than 2 the entropy is undefined and left out of the metrics (the record holds
``success_rate`` alone; tables and figures say so).
"""

from __future__ import annotations

import numpy as np
from scipy.special import digamma

from gsd_bench.metrics import KNN_K, knn_entropy

ENTROPY_SAMPLE = 100
"""M: successful latents (or trials) the entropy is computed over (App. E.2)."""
MIN_SUCCESSES = 3
SUBSAMPLE_SEED = 0


def sample_size_correction(m: int, k: int, *, paper_m: int = ENTROPY_SAMPLE, paper_k: int = KNN_K) -> float:
    """[ψ(m) − ψ(k)] − [ψ(paper_m) − ψ(paper_k)]: what makes Eq. 8 over m values with the k-th
    neighbour estimate the same quantity as over the paper's 100 values with the 50th (exactly 0
    there: the same two digamma differences)."""
    return float((digamma(m) - digamma(k)) - (digamma(paper_m) - digamma(paper_k)))


def entropy_of(values: np.ndarray, *, m: int = ENTROPY_SAMPLE, k: int = KNN_K,
               seed: int = SUBSAMPLE_SEED) -> float | None:
    """k-NN entropy of up to ``m`` values subsampled (seeded, without replacement) from ``values``,
    corrected to the paper's sample size (module docstring); None for fewer than 2 values."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(v) > m:
        v = v[np.sort(np.random.default_rng(seed).choice(len(v), size=m, replace=False))]
    if len(v) < 2:
        return None
    k_used = max(1, (k * len(v)) // m)  # the paper's neighbour fraction K / M (50 / 100)
    return knn_entropy(v, k_used) + sample_size_correction(len(v), k_used, paper_m=m, paper_k=k)


def latent_metrics(success: np.ndarray, height: np.ndarray, *, seed: int = SUBSAMPLE_SEED) -> dict[str, float]:
    """App. E.2 from per-trial outcomes: ``success`` (n, E) bool, ``height`` (n, E) return heights.

    Returns ``success_rate`` (latents with ≥ 3 successful trials, as a fraction) and
    ``knn_entropy`` (over ≤ 100 successful latents' mean successful height; absent when fewer than
    2 latents succeed).
    """
    s = np.asarray(success, dtype=bool)
    h = np.asarray(height, dtype=np.float64)
    if s.shape != h.shape or s.ndim != 2:
        raise ValueError(f"success and height must both be (n, E), got {s.shape} and {h.shape}")
    good = s.sum(axis=1) >= MIN_SUCCESSES
    mean_h = np.where(s, h, 0.0).sum(axis=1) / np.maximum(s.sum(axis=1), 1)
    out = {"success_rate": float(good.mean())}
    entropy = entropy_of(mean_h[good], seed=seed)
    if entropy is not None:
        out["knn_entropy"] = entropy
    return out
