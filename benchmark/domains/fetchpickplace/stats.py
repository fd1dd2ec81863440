"""Fixed observation statistics of FetchPickPlace (Table 2: observation normalisation with demos).

The env returns clip((x − OBS_MEAN) / OBS_SCALE, −10, 10) with ``OBS_MEAN`` the per-feature mean
of the raw observation over all states of the 25 shipped demos (25 × 101 states) and
``OBS_SCALE`` = √(var + 0.1) — the authors' normaliser (their code: ``(x − mean) / √(var + 0.1)``,
clipped to ±10), rounded to 6 significant digits. Why not the plain standard deviation: the
expert never moves some features (the head joints, the base slides) and keeps others almost
constant (the block − gripper y offset, std 1e-3 m; several arm joints, std ~0.01 rad), so
dividing by the demo std turns an ordinary deviation of a learning policy into inputs of 100–1000
(measured under uniform random actions: up to 1.1e3); with the +0.1 every input stays within
±10 and near-constant features are centred and scaled by at most 1/√0.1 ≈ 3.2.

``compute_obs_stats()`` recomputes the statistics from a fresh expert rollout of the demo
commands; tests/test_fetchpickplace.py checks that they agree. They are constants, not re-derived
from whatever demos are on disk, so that every method and every version of the demo files sees
the same task.
"""

from __future__ import annotations

import numpy as np

VAR_EPS = 0.1
"""Added to every feature's demo variance before the square root (the authors' value)."""
OBS_CLIP = 10.0
"""Normalised observations are clipped to ±10 (the authors' value)."""

OBS_MEAN = np.array([
    1.34617, 0.748618, 0.469009, 1.34357, 0.74865, 0.454639,
    0.000383747, -1.54952e-05, -0.000889662, 0.00148779, -1.2796e-05, 5.17132e-05,
    0.0270556, 0.027084, 0.000404577, 0.000407293, -0.00259748, 3.21615e-05,
    -0.0143703, 0.405, 0.48, 7.5099e-07, 0.00722025, 1.80977e-10,
    0.0601733, 0.0104607, -0.597726, -0.00922786, 1.23925, 0.00950825,
    0.9315, 0.000808474, 0.0270556, 0.027084,
])
OBS_SCALE = np.array([
    0.325547, 0.369494, 0.322693, 0.328783, 0.369507, 0.321423,
    0.316314, 0.316277, 0.316344, 0.316276, 0.31628, 0.316312,
    0.316331, 0.316331, 0.31631, 0.31631, 0.318127, 0.316229,
    0.318801, 0.316228, 0.316228, 0.316228, 0.316245, 0.316228,
    0.316228, 0.417277, 0.432472, 0.316347, 0.538036, 0.316366,
    0.374607, 0.413968, 0.316331, 0.316331,
])


def compute_obs_stats(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(mean, √(var + VAR_EPS)) of the raw observation over the expert's rollouts of the 25 demo
    commands (the same commands and seed ``generate-demos`` uses)."""
    from gsd_bench.domains.fetchpickplace.env import HORIZON, FetchPickPlaceEnv
    from gsd_bench.domains.fetchpickplace.expert import FetchPickPlaceExpert
    from gsd_bench.domains.fetchpickplace import FACTOR_RANGE
    from gsd_bench.splits import sample_demo_factors

    omega, _ = sample_demo_factors(FACTOR_RANGE, seed)
    env = FetchPickPlaceEnv(len(omega), seed)
    expert = FetchPickPlaceExpert(omega, seed)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    raw = [env.obs_raw()]
    for _ in range(HORIZON):
        obs, _, _ = env.step(np.clip(expert.act(obs), -1.0, 1.0))
        raw.append(env.obs_raw())
    env.close()
    states = np.concatenate(raw)
    return states.mean(axis=0), np.sqrt(states.var(axis=0) + VAR_EPS)
