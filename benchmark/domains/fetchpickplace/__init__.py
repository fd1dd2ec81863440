"""FetchPickPlace: the Fetch arm places a block along the line x ≈ 1.392 at different y (App. B.3).

The paper's third domain as the authors built it (their ``FetchPickPlaceWide``): gymnasium-
robotics' ``FetchPickAndPlace`` model with the table widened in y (``model.py``), stepped in
batches exactly as gymnasium-robotics steps it (``env.py``), a scripted P-controller expert
(``expert.py``) and fixed observation statistics (``stats.py``). Decisions and measured figures:
docs/fetchpickplace.md.

Protocol:

- horizon 100 policy steps, never terminates; deterministic (one episode per behaviour).
- task reward per step −|x_block − x_target| (what the authors' code computes; the paper's Eq. 7
  as printed, −|x_{t+1} − x_t|, contradicts its own return range); return normalised over
  [−20, −5]: −20 is a block that never moves (0.20 m from the line for 100 steps).
- factor ω: the block's **final** y, from ``info["object_pos"]`` (raw, float64). The authors'
  offline evaluator averaged y over the episode — a bug; the paper defines the final position.
  Ω = [0.35, 1.15]: interval means 0.75 + (−0.32, −0.16, 0, 0.16, 0.32), the table spans
  y ∈ [0.25, 1.25].
- ``success_rate``: the block ends within 0.05 m of the target line (gymnasium-robotics'
  distance threshold) and resting at table height (within 0.02 m of its start z — not held in
  the air, not dropped off the table).
- expert: commanded with y* = ω; its measured final y is what a demo records as ω.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec
from gsd_bench.domains.fetchpickplace.env import ACT_DIM, HORIZON, OBS_DIM, FetchPickPlaceEnv, target_x
from gsd_bench.domains.fetchpickplace.expert import FetchPickPlaceExpert
from gsd_bench.types import Rollout

FACTOR_RANGE = (0.35, 1.15)
RETURN_RANGE = (-20.0, -5.0)
SUCCESS_X = 0.05
SUCCESS_Z = 0.02


def measure_factor(rollout: Rollout) -> np.ndarray:
    """The block's final y per episode."""
    return np.asarray(rollout.info["object_pos"], dtype=np.float64)[:, -1, 1]


def placed(rollout: Rollout) -> np.ndarray:
    """(n,) bool: the block ends on the target line, resting at table height."""
    pos = np.asarray(rollout.info["object_pos"], dtype=np.float64)
    final, start = pos[:, -1], pos[:, 0]
    return (np.abs(final[:, 0] - target_x()) < SUCCESS_X) & (np.abs(final[:, 2] - start[:, 2]) < SUCCESS_Z)


def extra_metrics(rollout: Rollout) -> dict[str, float]:
    return {"success_rate": float(np.mean(placed(rollout)))}


SPEC = DomainSpec(
    id="fetchpickplace",
    gym_id="gsd_bench/FetchPickPlace-v0",
    factor_name="final block y (m)",
    factor_range=FACTOR_RANGE,
    horizon=HORIZON,
    return_range=RETURN_RANGE,
    episodes_per_behavior=1,
    obs_dim=OBS_DIM,
    act_dim=ACT_DIM,
    action_low=np.full(ACT_DIM, -1.0, dtype=np.float32),
    action_high=np.full(ACT_DIM, 1.0, dtype=np.float32),
    budgets={
        "smoke": Budget(tier="smoke", env_steps=2_000, pool_size=100),
        "quick": Budget(tier="quick", env_steps=1_000_000, pool_size=500),
        "paper": Budget(tier="paper", env_steps=10_000_000, pool_size=1500),
    },
    make_env=FetchPickPlaceEnv,
    make_expert=lambda omega, seed: FetchPickPlaceExpert(omega, seed),
    measure_factor=measure_factor,
    extra_metrics=extra_metrics,
    succeeded=placed,
    curve_pool_size=300,  # its MuJoCo scene steps ~1k/s per copy
    notes=(
        "gymnasium-robotics FetchPickAndPlace model, table half-size y 0.35 -> 0.5 (MjSpec), "
        "actions x2, 20 substeps, 100 steps; reward -|x_block - x_target|, return over [-20, -5]; "
        "omega = final block y; observations (x - mean)/sqrt(var + 0.1), clipped to +-10, fixed demo "
        "statistics; expert = "
        "scripted P-controller (gain 10, clip 0.5, seeded N(0, 0.02^2) noise)"
    ),
)

__all__ = ["SPEC", "FACTOR_RANGE", "FetchPickPlaceEnv", "FetchPickPlaceExpert", "measure_factor", "placed"]
