"""The domain abstraction: everything the protocol needs to know about one benchmark domain."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from gsd_bench.api import BatchedEnv, Behaviors, Budget
from gsd_bench.types import Rollout


@dataclass(frozen=True)
class ExtraMetric:
    """How tables read one of a domain's ``extra_metrics``."""

    name: str
    """The key ``extra_metrics`` returns, e.g. ``crash_rate``."""
    lower_is_better: bool = False
    """Direction of the best (bold) mean: failures counted (crash rate) are better low."""
    label: str = ""
    """Column header (default: the name with spaces for underscores)."""
    decimals: int | None = None
    """Decimals shown (default: three, or two significant digits below 0.01)."""
    note: str = ""
    """What the metric is, one or two sentences, printed with the leaderboard's legend."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"ExtraMetric name must be a non-empty string, got {self.name!r}")
        if self.decimals is not None and not 0 <= self.decimals <= 12:
            raise ValueError(f"ExtraMetric {self.name!r}: decimals must be in 0..12, got {self.decimals}")


@dataclass(frozen=True, kw_only=True)
class DomainSpec:
    """A benchmark domain. A new domain is one module defining a ``DomainSpec`` plus one line in
    ``gsd_bench.domains.DOMAINS``."""

    id: str
    """Short id used on the command line and in records, e.g. ``pointmaze``."""
    gym_id: str
    """Namespaced, versioned Gymnasium id, e.g. ``gsd_bench/PointMaze-v0``."""
    factor_name: str
    """What ω is, in words (shown in tables and plots)."""
    factor_range: tuple[float, float]
    """Ω = [lo, hi], split into 5 equal intervals by the protocol."""
    horizon: int
    """Fixed episode length in policy steps."""
    return_range: tuple[float, float]
    """(lo, hi) used to normalise the task return: (R − lo) / (hi − lo)."""
    episodes_per_behavior: int
    """E: episodes per behaviour at evaluation (5 for stochastic domains, else 1)."""
    obs_dim: int
    act_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    budgets: Mapping[str, Budget]
    """Budget per tier (``smoke``, ``quick``, ``paper``)."""
    make_env: Callable[[int, int | None], BatchedEnv]
    """``make_env(num_envs, seed)`` -> batched environment."""
    make_expert: Callable[[np.ndarray, int], Behaviors]
    """``make_expert(omega (n,), seed)`` -> the expert conditioned on each ω, as n behaviours."""
    measure_factor: Callable[[Rollout], np.ndarray]
    """Measured ω per episode, (n,), from a rollout."""
    demo_omegas: Callable[[np.ndarray], np.ndarray] | None = None
    """Optional: maps sampled demo factor targets to the expert's command (identity if None)."""
    notes: str = ""
    """Documented decisions (task return, factor definition) shown by ``gsd-bench list``."""
    extra_metrics: Callable[[Rollout], Mapping[str, float]] | None = field(default=None)
    """Optional domain-specific metrics of one episode of the pool (e.g. success rate); the
    evaluator averages them over the E episodes."""
    pool_metrics: Callable[[list[Rollout]], Mapping[str, float]] | None = field(default=None)
    """Optional metrics that need all E episodes at once (e.g. "≥ 3 of 5 trials succeed"): gets
    the E rollouts of the pool (one per episode, each over the same n behaviours) and returns
    values merged into ``extra_metrics`` (replacing a key the per-episode path also returned)."""
    succeeded: Callable[[Rollout], np.ndarray] | None = field(default=None)
    """Optional: which episodes of a rollout did the task, (n,) bool (e.g. the block placed on the
    target line). Latent maps paint a behaviour that fails it white; without it, one whose
    normalised return is below the map's threshold."""
    curve_pool_size: int | None = None
    """Behaviours scored at each learning-curve point (``gsd_bench.curves``); None: the budget's
    whole pool. Set where scoring the whole pool ten times would cost a large share of a run."""
    extra_metric_info: tuple[ExtraMetric, ...] = ()
    """How tables read ``extra_metrics``' outputs (direction, header, decimals); a metric not
    listed is a rate that is better high, shown with three decimals."""

    def normalize_return(self, returns: np.ndarray) -> np.ndarray:
        lo, hi = self.return_range
        return (np.asarray(returns, dtype=np.float64) - lo) / (hi - lo)
