"""Learning curves and the demo-reproduction diagnostic (gsd_bench.curves): a curve scores the
model as it trains and changes no number the run trains with; its points survive a resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gsd_bench.api import curve_iterations
from gsd_bench.plots.from_records import plot_curves
from gsd_bench.population import run_population
from gsd_bench.runner import ConfigError, JobSpec, run

FAST = {"bc_warmstart_steps": "50", "update_interval": "500"}  # 8 iterations of the smoke budget
NUMBERS = ("recovery_error", "train_recovery_error", "normalized_return", "factor_summary", "diagnostics",
           "env_steps", "demo_reproduction")


def test_curve_points_are_evenly_spaced_and_end_at_the_budget():
    assert curve_iterations(100, 10) == frozenset(range(10, 101, 10))
    assert curve_iterations(8, 10) == frozenset(range(1, 9))  # fewer iterations than points: every one
    assert max(curve_iterations(7, 3)) == 7 and curve_iterations(5, 0) == frozenset()


@pytest.mark.parametrize("method", ["gsd", "ig-condist-lipz"])  # -lipz: the decoder's power iteration is state
def test_a_curve_changes_no_number_the_run_trains_with(method, tmp_path):
    job = JobSpec(method=method, budget="smoke", overrides=FAST)
    with_curve = run(job, tmp_path / "a", progress=False)
    without = run(job, tmp_path / "b", progress=False, curve_points=0)
    for key in NUMBERS:
        assert with_curve[key] == without[key], key
    assert "curve" not in without
    curve = with_curve["curve"]
    steps = [p["env_steps"] for p in curve]
    assert steps == sorted(steps) and len(steps) == 8 and steps[-1] == with_curve["env_steps"]
    # the last point is the final model: on the same pool its scores are the record's
    last = curve[-1]
    assert last["pool_size"] == with_curve["pool_size"]
    assert last["test"]["10"] == with_curve["recovery_error"]["average"]["10"]
    assert last["demo_reproduction"] == with_curve["demo_reproduction"]
    assert json.loads((tmp_path / "a" / with_curve["checkpoint"] / "curve.json").read_text())["points"] == curve


def test_demo_reproduction_measures_the_policy_at_the_demos_latents(tmp_path):
    rec = run(JobSpec(method="ig-condist", budget="smoke", overrides=FAST), tmp_path, progress=False)
    d = rec["demo_reproduction"]
    assert set(d) == {"mae", "latent_norm_max", "latent_spread"}
    assert 0 <= d["mae"] < 2.0 and d["latent_norm_max"] >= d["latent_spread"] >= 0  # PointMaze's Ω is [-1, 1]
    offline = run(JobSpec(method="bc", budget="smoke"), tmp_path, progress=False)
    assert "demo_reproduction" not in offline and "curve" not in offline  # no latent, no online loop


def test_a_population_member_has_its_single_runs_curve(tmp_path):
    jobs = [JobSpec(method="ig-lipz", budget="smoke", seed=s, overrides=FAST) for s in (0, 1)]
    members = run_population(jobs, tmp_path / "pop")
    single = run(jobs[1], tmp_path / "single", progress=False)
    assert members[1]["curve"] == single["curve"]
    assert members[0]["curve"] != members[1]["curve"]
    assert np.isfinite([p["test"]["10"] for p in members[0]["curve"]]).all()
    figure = plot_curves(members, tmp_path / "curves.png")
    assert figure.stat().st_size > 10_000
    with pytest.raises(ConfigError, match="learning curve"):
        plot_curves([{**members[0], "curve": None}], tmp_path / "none.png")
