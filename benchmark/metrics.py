"""The protocol's metrics (DESIGN §2, paper §6.1 and App. E)."""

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


def knn_entropy(values: np.ndarray, k: int = 50) -> float:
    """Particle estimate H = (1/M) Σ log |v_i − NN_k(v_i)| (paper Eq. 8), up to a constant.

    The k-th nearest neighbour excludes the point itself.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(v) <= k:
        raise ValueError(f"need more than k = {k} values, got {len(v)}")
    dist = np.abs(v[:, None] - v[None, :])
    kth = np.sort(dist, axis=1)[:, k]  # column 0 is the point itself
    return float(np.mean(np.log(np.maximum(kth, 1e-12))))
