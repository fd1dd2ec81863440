"""Learning test (slow): GSD at the quick tier really learns PointMaze."""

from __future__ import annotations

import math

import pytest

from gsd_bench import demos
from gsd_bench.api import Budget
from gsd_bench.domains import get_domain
from gsd_bench.evaluator import evaluate_pool
from gsd_bench.methods.gsd import GSD
from gsd_bench.runner import JobSpec, make_task, run


def two_proportion_z(p1: float, p2: float, n: int) -> float:
    pooled = (p1 + p2) / 2
    se = math.sqrt(max(pooled * (1 - pooled), 1e-12) * 2 / n)
    return (p1 - p2) / se


@pytest.mark.slow
def test_gsd_quick_reaches_the_goal_far_more_often_than_an_untrained_policy(tmp_path):
    # given an untrained GSD policy (no warm start, a single 25-step iteration) ...
    spec = get_domain("pointmaze")
    train, val = demos.load("pointmaze").split("extrapolation")
    untrained = GSD()
    untrained.set_overrides({"bc_warmstart_steps": "0"})
    untrained.fit(make_task(spec, "extrapolation", val), train,
                  budget=Budget(tier="smoke", env_steps=25, pool_size=1500), seed=0)
    pool = untrained.behaviors(1500, seed=0)
    before = evaluate_pool(spec, "extrapolation", pool, 1500, seed=0, who="untrained").metrics
    # ... and a quick-tier GSD run
    trained = run(JobSpec(method="gsd", budget="quick"), tmp_path, progress=False)

    # then the trained pool reaches the goal far more often: a minimum gain and a significance test
    p0, p1 = before["extra_metrics"]["success_rate"], trained["extra_metrics"]["success_rate"]
    assert p1 >= p0 + 0.5, (p0, p1)
    assert two_proportion_z(p1, p0, 1500) > 5
    assert trained["normalized_return"] > before["normalized_return"] + 0.3
    # and its behaviours are diverse along the factor, not one clump
    assert trained["factor_summary"]["std"] > 0.2


LOG_Q_GAIN_FRACTION = 0.5
"""GSD's decoder must gain at least this fraction of IG+ConDist's log-likelihood over the prior
(both on PointMaze extrapolation at the quick tier, same seeds). The plain-norm constraint the
benchmark first shipped reached ~0.14 of it (0.22 vs 1.61 nats, seeds 0–2), the adopted one ~0.9."""


@pytest.mark.slow
def test_gsd_decoder_learns_comparably_to_ig_condist(tmp_path):
    # given GSD and IG+ConDist trained on the same split and seeds at the quick tier
    gains = {m: [] for m in ("gsd", "ig-condist")}
    for seed in (0, 1):
        for method in gains:
            record = run(JobSpec(method=method, budget="quick", seed=seed), tmp_path, progress=False)
            gains[method].append(record["diagnostics"]["log_q_gain"])
    # then GSD's decoder has learned z from (s, a) — its diversity reward is not a constant —
    # by at least a fixed fraction of IG+ConDist's gain, and by a clear margin over the prior
    gsd, condist = sum(gains["gsd"]) / 2, sum(gains["ig-condist"]) / 2
    assert condist > 0.5, gains
    assert gsd > LOG_Q_GAIN_FRACTION * condist, gains
