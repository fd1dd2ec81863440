"""Gymnasium registration of every domain under ``gsd_bench/<Name>-v0``.

Importing ``gsd_bench`` registers the ids (``gsd_bench.registration``, from data: no simulator is
imported); importing this module does too, which is what Gymnasium's ``"module:env_id"``
convention relies on::

    gymnasium.make("gsd_bench.envs:gsd_bench/PointMaze-v0")
    gymnasium.make_vec("gsd_bench.envs:gsd_bench/PointMaze-v0", num_envs=64,
                       vectorization_mode="vector_entry_point")

Entry points are strings, so a domain's simulator is imported only when its env is made. The
single env is the batched implementation with one copy; ``vector_entry_point`` gives the native
batched version. Episodes have a fixed length: ``truncated`` is set at the horizon and
``terminated`` is always False.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from gsd_bench.domains import get_domain


def _spaces(domain: str) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    s = get_domain(domain)
    obs = gym.spaces.Box(-np.inf, np.inf, shape=(s.obs_dim,), dtype=np.float32)
    act = gym.spaces.Box(s.action_low.astype(np.float32), s.action_high.astype(np.float32), dtype=np.float32)
    return obs, act


def _checked(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """An action (batch) as float32, refused unless it has ``shape`` and finite entries."""
    a = np.asarray(action, dtype=np.float32)
    if a.shape != shape:
        raise ValueError(f"action has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError("action holds NaN or infinite entries")
    return a


def _first(info: dict[str, np.ndarray]) -> dict[str, Any]:
    return {k: np.asarray(v)[0] for k, v in info.items()}


class DomainEnv(gym.Env):
    """One copy of a gsd-bench domain as a standard ``gymnasium.Env``."""

    metadata = {"render_modes": []}

    def __init__(self, domain: str, render_mode: str | None = None) -> None:
        self.domain = get_domain(domain)
        self.observation_space, self.action_space = _spaces(domain)
        self._env = None
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._env is None:
            self._env = self.domain.make_env(1, seed)
        # Unseeded resets draw from the Env's own generator, so a seeded first reset fixes them all.
        env_seed = seed if seed is not None else int(self.np_random.integers(2**31))
        obs, info = self._env.reset(seed=env_seed)
        self._t = 0
        return obs[0], _first(info)

    def step(self, action):
        obs, reward, info = self._env.step(_checked(action, self.action_space.shape)[None])
        self._t += 1
        truncated = self._t >= self.domain.horizon
        return obs[0], float(reward[0]), False, truncated, _first(info)


class DomainVectorEnv(VectorEnv):
    """The native batched domain as a ``gymnasium.vector.VectorEnv`` (next-step autoreset)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, domain: str, max_episode_steps: int | None = None, **_: Any) -> None:
        self.domain = get_domain(domain)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(domain)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._env = self.domain.make_env(self.num_envs, None)
        self._t = 0
        self._needs_reset = False
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs, info = self._env.reset(seed=int(self._rng.integers(2**31)))
        self._t = 0
        self._needs_reset = False
        return obs, dict(info)

    def step(self, actions):
        n = self.num_envs
        if self._needs_reset:  # all copies share the horizon, so they all end together
            obs, info = self.reset()
            return obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), info
        obs, reward, info = self._env.step(_checked(actions, self.action_space.shape))
        self._t += 1
        truncated = np.full(n, self._t >= self.domain.horizon)
        self._needs_reset = bool(truncated[0])
        return obs, np.asarray(reward, dtype=np.float64), np.zeros(n, bool), truncated, dict(info)


from gsd_bench.registration import register_envs  # noqa: E402  (the ids as data; re-exported)

register_envs()
