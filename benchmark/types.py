"""Frozen, validated data types shared by domains, methods and the evaluator."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np


def _as_float_array(name: str, value: np.ndarray, ndim: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind != "f":
        raise TypeError(f"{name} must be a float array, got dtype {arr.dtype}")
    if arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Trajectory:
    """One demonstration as a method sees it: states and actions, never the factor ω.

    obs:  (T + 1, obs_dim) float array, s_0 … s_T.
    acts: (T, act_dim) float array, a_0 … a_{T-1}.
    """

    obs: np.ndarray
    acts: np.ndarray

    def __post_init__(self) -> None:
        obs = _as_float_array("obs", self.obs, 2)
        acts = _as_float_array("acts", self.acts, 2)
        if len(acts) == 0:
            raise ValueError("a trajectory needs at least one action")
        if len(obs) != len(acts) + 1:
            raise ValueError(f"obs must have len(acts) + 1 rows: got {len(obs)} obs, {len(acts)} acts")
        object.__setattr__(self, "obs", obs)
        object.__setattr__(self, "acts", acts)

    @property
    def horizon(self) -> int:
        return len(self.acts)


@dataclass(frozen=True)
class Rollout:
    """A batch of n fixed-length episodes collected in parallel.

    obs:     (n, T + 1, obs_dim)
    acts:    (n, T, act_dim) — the actions as applied (after clipping to the action box)
    rewards: (n, T) task rewards
    info:    name -> (n, T + 1, ...) per-step extras reported by the environment (e.g. the
             HalfCheetah x position, which the observation omits); index 0 is from ``reset``.
    """

    obs: np.ndarray
    acts: np.ndarray
    rewards: np.ndarray
    info: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n, t1 = self.obs.shape[:2]
        if self.acts.shape[:2] != (n, t1 - 1) or self.rewards.shape != (n, t1 - 1):
            raise ValueError(
                f"inconsistent rollout shapes: obs {self.obs.shape}, acts {self.acts.shape}, "
                f"rewards {self.rewards.shape}"
            )

    @property
    def returns(self) -> np.ndarray:
        """(n,) undiscounted episode returns."""
        return self.rewards.sum(axis=1)

    def trajectories(self) -> list[Trajectory]:
        return [Trajectory(self.obs[i], self.acts[i]) for i in range(len(self.obs))]
