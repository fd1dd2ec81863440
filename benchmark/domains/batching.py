"""Helpers every batched simulator domain shares: how many threads to step with, and the check
of a batch of actions at the env boundary."""

from __future__ import annotations

import os

import numpy as np


def default_threads() -> int:
    """Simulator threads: the CPUs this process may use, overridable by ``GSD_BENCH_SIM_THREADS``."""
    env = os.environ.get("GSD_BENCH_SIM_THREADS")
    if env:
        return max(1, int(env))
    return max(1, len(os.sched_getaffinity(0)))


def checked_actions(actions: np.ndarray, num_envs: int, act_dim: int) -> np.ndarray:
    """``actions`` as float64 (num_envs, act_dim); ``ValueError`` for another shape, NaN or inf."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != (num_envs, act_dim):
        raise ValueError(f"actions must have shape ({num_envs}, {act_dim}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("actions contain NaN or inf")
    return a
