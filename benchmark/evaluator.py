"""The evaluator: roll out a behaviour pool and compute the protocol's metrics (README "The protocol")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gsd_bench.api import Behaviors
from gsd_bench.domains.base import DomainSpec
from gsd_bench.metrics import factor_spread, recovery_error
from gsd_bench.rollout import collect
from gsd_bench.splits import test_midpoints, train_midpoints


@dataclass(frozen=True)
class PoolResult:
    """Per-behaviour results of a pool: factors (N,), normalised returns (N,), and the metrics."""

    factors: np.ndarray
    normalized_returns: np.ndarray
    metrics: dict[str, Any]


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Environment reset seeds for the E evaluation episodes of a run (disjoint from training's)."""
    ss = np.random.SeedSequence([int(seed), 0x5EED])
    return [int(s) for s in ss.generate_state(episodes)]


def rollout_pool(
    spec: DomainSpec, behaviors: Behaviors, n: int, *, seed: int, who: str
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Roll out n behaviours E times; returns (factor (N,), normalised return (N,), extras)."""
    factors, returns, extra, _ = behavior_outcomes(spec, behaviors, n, seed=seed, who=who)
    return factors, returns, extra


def behavior_outcomes(
    spec: DomainSpec, behaviors: Behaviors, n: int, *, seed: int, who: str
) -> tuple[np.ndarray, np.ndarray, dict[str, float], np.ndarray | None]:
    """``rollout_pool``'s results and, for a domain that declares ``succeeded``, each behaviour's
    fraction of successful episodes (N,) (None otherwise)."""
    env = spec.make_env(n, seed)
    factors, returns, extras, rollouts, successes = [], [], [], [], []
    for s in episode_seeds(seed, spec.episodes_per_behavior):
        ro = collect(
            env, behaviors, horizon=spec.horizon, act_dim=spec.act_dim,
            action_low=spec.action_low, action_high=spec.action_high, seed=s, who=who,
        )
        factors.append(spec.measure_factor(ro))
        returns.append(spec.normalize_return(ro.returns))
        if spec.extra_metrics is not None:
            extras.append(dict(spec.extra_metrics(ro)))
        if spec.pool_metrics is not None:
            rollouts.append(ro)
        if spec.succeeded is not None:
            successes.append(np.asarray(spec.succeeded(ro), dtype=np.float64))
    extra = {k: float(np.mean([e[k] for e in extras])) for k in (extras[0] if extras else {})}
    if spec.pool_metrics is not None:
        extra.update({k: float(v) for k, v in spec.pool_metrics(rollouts).items()})
    success = np.mean(successes, axis=0) if successes else None
    return np.mean(factors, axis=0), np.mean(returns, axis=0), extra, success


def evaluate_pool(
    spec: DomainSpec, split: str, behaviors: Behaviors, pool_size: int, *, seed: int, who: str
) -> PoolResult:
    factors, norm_returns, extra = rollout_pool(spec, behaviors, pool_size, seed=seed, who=who)
    test = test_midpoints(spec.factor_range, split)
    train = train_midpoints(spec.factor_range, split)
    metrics = {
        "recovery_error": recovery_error(factors, test),
        "train_recovery_error": recovery_error(factors, train),
        "normalized_return": float(np.mean(norm_returns)),
        "extra_metrics": extra,
        "desired": {"test": test.tolist(), "train": train.tolist()},
        "factor_summary": {
            "mean": float(np.mean(factors)), "std": float(np.std(factors)),
            "min": float(np.min(factors)), "max": float(np.max(factors)),
        },
        "factor_spread": factor_spread(factors, spec.factor_range),
    }
    return PoolResult(factors=factors, normalized_returns=norm_returns, metrics=metrics)
