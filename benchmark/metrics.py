"""The protocol's metrics (README "The protocol", paper §6.1 and App. E)."""

from __future__ import annotations

import numpy as np

KS = (10, 20, 30, 40, 50)


def recovery_error(
    factors: np.ndarray, desired: np.ndarray, ks: tuple[int, ...] = KS
) -> dict[str, dict[str, float]]:
    """Least absolute error over K sampled behaviours, averaged over rounds.

    The pool of N behaviours (in sampling order) is cut into ⌊N / K⌋ rounds of exactly K; the
    remainder is dropped. (The authors' code used ceil-sized chunks, so its last round could be
    smaller than K; exact rounds make every round the same search budget.) For each desired value
    ω*, each round contributes min_k |ω* − ω̂_k|; those are averaged over rounds. ``average`` is the
    mean over desired values, ``worst`` the maximum.

    Returns ``{"average": {"10": e, ...}, "worst": {"10": e, ...}}``.
    """
    v = np.asarray(factors, dtype=np.float64).reshape(-1)
    d = np.asarray(desired, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(v)):
        raise ValueError("factor values contain NaN or inf")
    if len(d) == 0:
        raise ValueError("need at least one desired value")
    out: dict[str, dict[str, float]] = {"average": {}, "worst": {}}
    for k in ks:
        rounds = len(v) // k
        if rounds == 0:
            raise ValueError(f"pool of {len(v)} behaviours is smaller than K = {k}")
        chunks = v[: rounds * k].reshape(rounds, k)
        per_desired = np.abs(chunks[None, :, :] - d[:, None, None]).min(axis=2).mean(axis=1)
        out["average"][str(k)] = float(per_desired.mean())
        out["worst"][str(k)] = float(per_desired.max())
    return out


KNN_K = 50
KNN_FLOOR = 1e-9
COLLAPSE_FRACTION = 0.1
"""A pool is *collapsed* when the 5–95 % range of its measured factors is below this fraction of
|Ω| (half of one of the protocol's five intervals): whatever its latent, it does one thing."""


def knn_entropy(values: np.ndarray, k: int = KNN_K, *, floor: float = KNN_FLOOR) -> float:
    """Particle estimate H = (1/M) Σ_i log ‖v_i − NN_k(v_i)‖ (paper App. E.2, Eq. 8), up to a constant.

    Decisions where the paper is silent: a point is not its own neighbour (NN_k is the k-th
    nearest *other* value, so M > k values are needed); the sum runs over all M points; a tie at
    distance 0 (repeated values, e.g. a collapsed pool) counts as ``floor`` so the estimate stays
    finite and ranks a collapsed pool lowest. ``scipy.spatial.cKDTree`` finds the neighbours.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    if len(v) <= k:
        raise ValueError(f"need more than k = {k} values, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise ValueError("values contain NaN or inf")
    dist, _ = cKDTree(v).query(v, k=k + 1)  # column 0 is the point itself (distance 0)
    return float(np.mean(np.log(np.maximum(dist[:, k], floor))))


def factor_spread(factors: np.ndarray, factor_range: tuple[float, float], k: int = KNN_K) -> dict[str, float | bool]:
    """How diverse a pool's measured factors are: std, 5–95 % range (also as a fraction of |Ω|),
    the k-NN entropy (k lowered to M − 1 for pools of at most k) and the collapse flag."""
    v = np.asarray(factors, dtype=np.float64).reshape(-1)
    width = float(factor_range[1] - factor_range[0])
    p05, p95 = np.percentile(v, [5, 95])
    spread = float(p95 - p05)
    return {"std": float(np.std(v)), "p05": float(p05), "p95": float(p95), "range_90": spread,
            "range_90_fraction": spread / width, "knn_entropy": knn_entropy(v, min(k, len(v) - 1)),
            "knn_k": min(k, len(v) - 1), "collapsed": bool(spread < COLLAPSE_FRACTION * width)}
