"""P members' environment copies as one batched environment of P × n copies.

Member k owns rows ``k·n … (k+1)·n − 1`` and is reset exactly as its single run's ``make_env(n,
seed_k).reset(seed=env_seed_k)`` would be, so the copies' trajectories are the single run's:

- **seed-free** domains (PointMaze, DriveLaneshift: ``reset`` ignores the seed; every copy is
  stepped independently) are one ``make_env(P·n)``;
- **HalfCheetah** is one ``make_env(P·n)`` whose copies are set, after each reset, to the states
  that member k's own n-copy env draws from its seed (``HalfCheetahEnv(n).reset(seed)`` per
  member, then ``set_state`` on the big one — the copies are independent in ``mujoco.rollout``);
- any other domain (FetchPickPlace, TableTennis, a plug-in's) is P separate ``make_env(n)``s,
  stepped one after another: correct, but only the learner is batched.

Which domains are seed-free or state-settable is declared here by environment class, never
guessed: ``tests/test_population.py`` checks every declared one against P separate copies.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from gsd_bench.api import BatchedEnv


def _known() -> tuple[tuple[type, ...], tuple[type, ...]]:
    """(seed-free env classes, HalfCheetah-like state-settable classes) that import here."""
    seed_free: list[type] = []
    settable: list[type] = []
    try:
        from gsd_bench.domains.pointmaze import PointMazeEnv

        seed_free.append(PointMazeEnv)
    except ImportError:  # pragma: no cover
        pass
    try:
        from gsd_bench.domains.drivelaneshift.env import DriveLaneshiftEnv

        seed_free.append(DriveLaneshiftEnv)
    except ImportError:  # pragma: no cover
        pass
    try:
        from gsd_bench.domains.halfcheetah.env import HalfCheetahEnv

        settable.append(HalfCheetahEnv)
    except ImportError:  # pragma: no cover - mujoco missing
        pass
    return tuple(seed_free), tuple(settable)


class MemberEnvs:
    """``members`` × ``copies`` environment copies; observations and actions are (P·n, …) arrays."""

    def __init__(self, make_env: Callable[[int, int], BatchedEnv], members: int, copies: int,
                 seeds: Sequence[int]) -> None:
        self.members, self.copies = int(members), int(copies)
        self.num_envs = self.members * self.copies
        seed_free, settable = _known()
        first = make_env(self.num_envs if self.members > 1 else self.copies, int(seeds[0]))
        if self.members == 1 or isinstance(first, seed_free):
            self.mode, self.envs = "one", [first]
        elif isinstance(first, settable):
            self.mode, self.envs = "state", [first]
            self._resetters = [type(first)(self.copies, int(s), nthread=1) for s in seeds]
        else:
            _close(first)
            self.mode, self.envs = "separate", [make_env(self.copies, int(s)) for s in seeds]

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Start every member's episodes, member k's as ``reset(seed=seeds[k])``; obs (P·n, obs_dim)."""
        if self.mode == "one":
            return np.asarray(self.envs[0].reset(seed=int(seeds[0]))[0])
        if self.mode == "state":
            big = self.envs[0]
            big.reset(seed=int(seeds[0]))  # time and solver state as a fresh reset leaves them
            for r, s in zip(self._resetters, seeds, strict=True):
                r.reset(seed=int(s))
            big.set_state(np.concatenate([r.qpos for r in self._resetters]),
                          np.concatenate([r.qvel for r in self._resetters]))
            return big.obs64().astype(np.float32)
        return np.concatenate([np.asarray(e.reset(seed=int(s))[0]) for e, s in zip(self.envs, seeds, strict=True)])

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Advance every copy with ``actions`` (P·n, act_dim); returns obs (P·n, obs_dim)."""
        if self.mode != "separate":
            return np.asarray(self.envs[0].step(actions)[0])
        n = self.copies
        return np.concatenate([np.asarray(e.step(actions[k * n:(k + 1) * n])[0]) for k, e in enumerate(self.envs)])

    def close(self) -> None:
        for e in self.envs + list(getattr(self, "_resetters", [])):
            _close(e)


def _close(env) -> None:
    close = getattr(env, "close", None)
    if callable(close):
        close()
