"""HalfCheetah: the MuJoCo cheetah running at different mean forward velocities (paper App. B.1).

gymnasium's ``HalfCheetah-v5`` batched through ``mujoco.rollout`` (``env.py``); one SAC policy
conditioned on a target velocity as the expert (``expert.py``: the greedy actor as plain data,
its calibration, shipping and measuring), trained with SB3 by ``sac.py``.

Protocol (README "Domains"):

- task reward per step 1[x_{t+1} − x_t > 0] (paper Eq. 5), horizon 1000, return range
  [0, 1050]; x is the torso's ``rootx`` (what gymnasium reports as ``x_position``; the paper
  says centre of mass — over a 50 s episode the two differ by a bounded offset, < 0.01 m/s).
- factor ω: mean forward velocity (x_T − x_0) / (T · dt); ``info["x_position"]`` carries x,
  which the observation omits. Ω = [0.5, 5.5] (interval means 1, 2, 3, 4, 5 m/s).
- stochastic resets: 5 episodes per behaviour.
- budgets: the paper's 15M env steps and a 1500-behaviour pool at ``paper``; ``quick`` keeps 1M
  steps but a 500-behaviour pool, because a 1500 × 5-episode evaluation is 7.5M env steps
  (measured: 130 s on an idle 2-core machine, ~270 s under load; 500 × 5 takes a third of that).
- expert: its shipped weights are plain data (``demos/halfcheetah/expert.safetensors``).
  Commanded velocities come out slightly off target, so ``demo_omegas`` inverts the expert's
  measured command → velocity curve (stored as data in the same file). Every demo's ω is the
  velocity *measured* from its rollout. The expert (and torch) is imported only when first used.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec
from gsd_bench.domains.batching import default_threads
from gsd_bench.domains.halfcheetah.env import (
    ACT_DIM,
    DT,
    FRAME_SKIP,
    HORIZON,
    MIN_COPIES_PER_THREAD,
    NQ,
    NV,
    OBS_DIM,
    RESET_NOISE_SCALE,
    HalfCheetahEnv,
    load_model,
    model_path,
)
from gsd_bench.types import Rollout

FACTOR_RANGE = (0.5, 5.5)
RETURN_RANGE = (0.0, 1050.0)


def measure_factor(rollout: Rollout) -> np.ndarray:
    """Mean forward velocity (x_T − x_0) / (T · dt) per episode."""
    x = np.asarray(rollout.info["x_position"], dtype=np.float64)
    steps = x.shape[1] - 1
    return (x[:, -1] - x[:, 0]) / (steps * DT)


def make_expert(omega: np.ndarray, seed: int):
    """The shipped SAC expert, greedy, commanded with target velocity ω per copy."""
    from gsd_bench.domains.halfcheetah.expert import load_shipped_expert

    return load_shipped_expert().behaviors(omega)


def demo_omegas(omega: np.ndarray) -> np.ndarray:
    """Desired mean velocity → the command that achieves it (the expert's measured curve, inverted)."""
    from gsd_bench.domains.halfcheetah.expert import load_shipped_expert

    return load_shipped_expert().command_for(omega)


SPEC = DomainSpec(
    id="halfcheetah",
    gym_id="gsd_bench/HalfCheetah-v0",
    factor_name="mean forward velocity (m/s)",
    factor_range=FACTOR_RANGE,
    horizon=HORIZON,
    return_range=RETURN_RANGE,
    episodes_per_behavior=5,
    obs_dim=OBS_DIM,
    act_dim=ACT_DIM,
    action_low=np.full(ACT_DIM, -1.0, dtype=np.float32),
    action_high=np.full(ACT_DIM, 1.0, dtype=np.float32),
    budgets={
        "smoke": Budget(tier="smoke", env_steps=20_000, pool_size=100),
        "quick": Budget(tier="quick", env_steps=1_000_000, pool_size=500),
        "paper": Budget(tier="paper", env_steps=15_000_000, pool_size=1500),
    },
    make_env=HalfCheetahEnv,
    make_expert=make_expert,
    measure_factor=measure_factor,
    demo_omegas=demo_omegas,
    curve_pool_size=150,  # 1500 behaviours × 5 episodes × 1000 steps per point would be minutes
    notes=(
        "gymnasium HalfCheetah-v5 batched via mujoco.rollout; reward 1[x_{t+1} > x_t] (Eq. 5), "
        "return over [0, 1050]; ω = (x_T − x_0)/(T·dt), 5 episodes per behaviour; expert = "
        "velocity-conditioned SAC, commands calibrated so measured ω hits the target"
    ),
)

__all__ = [
    "SPEC", "FACTOR_RANGE", "RETURN_RANGE", "measure_factor", "make_expert", "demo_omegas",
    "HalfCheetahEnv", "FRAME_SKIP", "DT", "HORIZON", "RESET_NOISE_SCALE", "OBS_DIM", "ACT_DIM", "NQ", "NV",
    "MIN_COPIES_PER_THREAD", "model_path", "load_model", "default_threads",
]
