"""Batched rollouts of a behaviour batch in a batched environment."""

from __future__ import annotations

import numpy as np

from gsd_bench.api import BatchedEnv, Behaviors
from gsd_bench.types import Rollout


class BehaviorError(RuntimeError):
    """A method's behaviours returned actions of the wrong shape or with NaN / inf."""


def check_actions(actions: object, n: int, act_dim: int, who: str) -> np.ndarray:
    a = np.asarray(actions)
    if a.shape != (n, act_dim):
        raise BehaviorError(f"{who}: act() returned shape {a.shape}, expected ({n}, {act_dim})")
    if a.dtype.kind not in "fiu":
        raise BehaviorError(f"{who}: act() returned dtype {a.dtype}, expected floats")
    if not np.all(np.isfinite(a)):
        raise BehaviorError(f"{who}: act() returned NaN or inf actions")
    return a


def collect(
    env: BatchedEnv,
    behaviors: Behaviors,
    *,
    horizon: int,
    act_dim: int,
    action_low: np.ndarray,
    action_high: np.ndarray,
    seed: int | None,
    who: str = "behaviors",
) -> Rollout:
    """Run one fixed-length episode in every copy of ``env``, acting with ``behaviors``."""
    n = env.num_envs
    obs, info = env.reset(seed=seed)
    behaviors.reset()
    all_obs = np.empty((n, horizon + 1, obs.shape[1]), dtype=np.float32)
    all_acts = np.empty((n, horizon, act_dim), dtype=np.float32)
    rewards = np.empty((n, horizon), dtype=np.float64)
    infos: dict[str, list[np.ndarray]] = {k: [np.asarray(v)] for k, v in info.items()}
    all_obs[:, 0] = obs
    for t in range(horizon):
        a = check_actions(behaviors.act(obs), n, act_dim, who)
        a = np.clip(a, action_low, action_high)
        obs, r, info = env.step(a)
        all_acts[:, t] = a
        all_obs[:, t + 1] = obs
        rewards[:, t] = r
        for k, v in info.items():
            infos.setdefault(k, []).append(np.asarray(v))
    stacked = {k: np.stack(v, axis=1) for k, v in infos.items()}
    return Rollout(obs=all_obs, acts=all_acts, rewards=rewards, info=stacked)
