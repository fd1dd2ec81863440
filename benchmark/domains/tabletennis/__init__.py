"""TableTennis: an upside-down 7-DoF arm returns launched balls with strokes from push to lob
(paper §6.3, App. E).

The paper's setup rebuilt in PyBullet (``env.py``; ball flight in ``ball.py``), with a scripted
stroke family in place of the paper's human demonstrations, which are not public (``expert.py``).
Decisions and measured figures: docs/tabletennis.md.

Protocol:

- horizon 200 policy steps (2 s at 100 Hz), never terminates; stochastic (launch noise and ball
  observation noise): 5 episodes per behaviour.
- observation (10): 7 joint positions + the ball position with N(0, 0.005²) noise; action (7):
  joint displacements in [−0.1, 0.1] rad.
- task reward: 1 at the step a successful return is confirmed (``success.py``: the long-axis
  velocity reverses, then for 0.5 s the ball stays above the table plane, within 10 cm beyond the
  long sides and the far end, moving away); return range [0, 1].
- factor ω: the return's maximum ball height (m above the floor; the table top is at 0.76),
  from the true ball track ``info["ball_pos"]``; no return scores 0.76. Ω = [1.2, 1.9], inside
  the range the expert reaches (a flat push peaks at ≈ 1.14, a lob at 2.14 and more).
- ``pool_metrics`` (App. E.2, over all E = 5 episodes of the pool at once): ``success_rate``, the
  fraction of latents with ≥ 3 of 5 successful returns, and ``knn_entropy``, the k-NN entropy
  (K = 50) of up to 100 successful latents' mean successful return height
  (``metrics.latent_metrics``).
- expert: commanded with an apex height (low: flat pushes, high: lobs); it re-estimates the
  ball just before its swing (closed loop) and ``demo_omegas`` maps a wanted height to the
  command through the measured calibration ``CALIBRATION``. Commanded at an interval's midpoint
  it lands inside that interval in every one of 500 seeded launches (docs/tabletennis.md).
- registered as ``gsd_bench/TableTennis-v0`` (horizon 200) with the batched env as its
  ``vector_entry_point``.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec, ExtraMetric
from gsd_bench.domains.tabletennis.env import ACT_DIM, HORIZON, MAX_DISPLACEMENT, OBS_DIM, TableTennisEnv
from gsd_bench.domains.tabletennis.expert import TableTennisExpert
from gsd_bench.domains.tabletennis.metrics import latent_metrics
from gsd_bench.domains.tabletennis.success import return_height, return_index, successful
from gsd_bench.types import Rollout

FACTOR_RANGE = (1.2, 1.9)
RETURN_RANGE = (0.0, 1.0)
EPISODES = 5
CALIBRATION = (
    (1.1, 1.15, 1.2, 1.25, 1.3, 1.35, 1.4, 1.45, 1.5, 1.55, 1.6, 1.65, 1.7, 1.75, 1.8, 1.85, 1.9, 1.95, 2.0, 2.05,
     2.1, 2.15, 2.2),
    (1.1413, 1.1876, 1.2377, 1.2832, 1.3304, 1.3755, 1.4188, 1.4642, 1.5088, 1.5528, 1.5973, 1.6447, 1.6875,
     1.7313, 1.7771, 1.8198, 1.866, 1.9112, 1.9597, 2.0042, 2.0503, 2.0953, 2.1429),
)
"""(commanded apex, median measured return height) of the expert: the sweep of ``calibration.py``
(23 commands × 16 launches, launch seed 12345); a slow test re-runs it. The per-command scatter is
sd 0.003–0.007 m."""


def command_for(omega: np.ndarray) -> np.ndarray:
    """The expert command whose measured return height is ω (piecewise-linear in the calibration)."""
    cmd, measured = CALIBRATION
    return np.interp(np.asarray(omega, dtype=np.float64), measured, cmd)


def measure_factor(rollout: Rollout) -> np.ndarray:
    """The return's maximum ball height per episode (m)."""
    return return_height(rollout.info["ball_pos"])


def pool_metrics(rollouts: list[Rollout]) -> dict[str, float]:
    """App. E.2 over the pool's E episodes: a latent succeeds with ≥ 3 of its 5 returns, its factor
    is the mean of its successful heights (``metrics.latent_metrics``)."""
    tracks = [ro.info["ball_pos"] for ro in rollouts]
    success = np.stack([successful(t) for t in tracks], axis=1)
    height = np.stack([return_height(t) for t in tracks], axis=1)
    return latent_metrics(success, height)


SPEC = DomainSpec(
    id="tabletennis",
    gym_id="gsd_bench/TableTennis-v0",
    factor_name="max ball height of the return (m)",
    factor_range=FACTOR_RANGE,
    horizon=HORIZON,
    return_range=RETURN_RANGE,
    episodes_per_behavior=EPISODES,
    obs_dim=OBS_DIM,
    act_dim=ACT_DIM,
    action_low=np.full(ACT_DIM, -MAX_DISPLACEMENT, dtype=np.float32),
    action_high=np.full(ACT_DIM, MAX_DISPLACEMENT, dtype=np.float32),
    budgets={
        "smoke": Budget(tier="smoke", env_steps=2_000, pool_size=50),
        "quick": Budget(tier="quick", env_steps=1_000_000, pool_size=200),
        "paper": Budget(tier="paper", env_steps=10_000_000, pool_size=200),
    },
    make_env=TableTennisEnv,
    make_expert=lambda omega, seed: TableTennisExpert(omega, seed),
    measure_factor=measure_factor,
    demo_omegas=command_for,
    pool_metrics=pool_metrics,
    extra_metric_info=(
        ExtraMetric("success_rate", lower_is_better=False, label="success rate",
                    note="the fraction of latents whose ball is returned in ≥ 3 of 5 trials (App. E.2)"),
        ExtraMetric("knn_entropy", lower_is_better=False, label="k-NN entropy", decimals=2,
                    note="Eq. 8 (K = 50) over 100 successful latents' mean return heights; below 100 "
                         "successes, at K = M/2 with the Kozachenko–Leonenko sample-size terms, so it "
                         "reads the same for any M (docs/tabletennis.md); undefined, and not averaged, "
                         "where fewer than 2 latents succeed (n = seeds that have it)"),
    ),
    notes=(
        "PyBullet: regulation table, 40 mm 2.7 g ball with drag (Cd 0.4), launcher with noise, KUKA iiwa "
        "upside down with a paddle (no WAM in pybullet_data); 100 Hz, 200 steps; obs 7 joints + noisy ball; "
        "action joint displacements; reward 1 per successful return (App. E.2); omega = max ball height of "
        "the return; expert = scripted mirror-law strokes from push to lob, re-aimed before the swing and "
        "calibrated (the paper's human demos are not public)"
    ),
)

__all__ = ["SPEC", "FACTOR_RANGE", "CALIBRATION", "TableTennisEnv", "TableTennisExpert", "command_for",
           "measure_factor", "latent_metrics", "return_index", "successful", "return_height"]
