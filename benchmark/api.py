"""The public method API: what a third-party method implements and what it receives.

A method is any class constructible with no arguments that has

- ``fit(self, task, demos, *, budget, seed) -> None``
- ``behaviors(self, n, *, seed) -> Behaviors``

and, optionally,

- ``set_overrides(self, overrides: dict[str, str]) -> None`` — accept ``--set key=value`` options
  (raise ``ValueError`` naming the valid keys for an unknown one);
- ``config(self) -> dict`` — the effective configuration, stored in the run record;
- ``save(self, directory: Path) -> None`` / ``load(self, directory: Path, task: Task) -> None`` —
  the trained model, so ``gsd-bench evaluate --checkpoint`` re-scores without retraining;
- ``set_context(self, ctx: RunContext) -> None`` — called before ``fit`` with where to keep
  resumable training checkpoints, whether to resume, where to log TensorBoard scalars,
  whether to show a progress bar and the learning curve's callback;
- ``latent_dim: int`` and ``behaviors_for_latents(self, z: np.ndarray) -> Behaviors`` — latent
  methods, for latent-space maps (one behaviour per row of z, shape (n, latent_dim));
- ``demo_latents(self, demos: Sequence[Trajectory]) -> np.ndarray`` — a latent method's inferred
  latent of each demonstration, (len(demos), latent_dim), without changing the model: with
  ``behaviors_for_latents`` it gives the record's ``demo_reproduction`` (does the policy, at a
  demo's own latent, reproduce that demo's factor?);
- ``diagnostics(self) -> dict[str, float]`` — training diagnostics stored in the run record
  (the online methods report the decoder's log q, its gain over the prior and GSD's λ);
- ``population_twin(self) -> type | None`` — a class that trains several runs of this method
  (seeds, numeric options) as one batched population (``gsd-bench sweep --population P``;
  ``methods/population`` for the built-in online methods); None or absent: single runs only;
- ``legacy_config: dict`` — for options added after records were made, the value that
  reproduces what runs did before the option existed (a sweep reads a key an old record's
  config lacks at this value when it checks whether the record is stale);

Methods register under the entry-point group ``gsd_bench.methods`` (see README) or are named on
the command line as ``package.module:ClassName``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from gsd_bench.io import atomic_write_bytes, atomic_write_json
from gsd_bench.types import Trajectory

__all__ = ["ResumeError", "Behaviors", "BatchedEnv", "Budget", "Task", "RunContext", "Method", "TIERS", "curve_iterations",
           "method_config", "method_diagnostics", "planned_config", "atomic_write_bytes", "atomic_write_json"]
"""``atomic_write_bytes`` / ``atomic_write_json`` are re-exported for methods: a checkpoint may be
killed at any moment, so a method writes its files through them (whole file or none)."""

TIERS = ("smoke", "quick", "paper")


class ResumeError(ValueError):
    """A method's saved training state cannot be resumed (unreadable, or written with another
    config). A sweep then sets the checkpoint folder aside and starts the job from scratch."""


@runtime_checkable
class Behaviors(Protocol):
    """n behaviours acting in parallel (one latent each for latent-variable methods)."""

    def reset(self) -> None:
        """Called at the start of every episode (before the first ``act``)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Map observations (n, obs_dim) to actions (n, act_dim)."""


@runtime_checkable
class BatchedEnv(Protocol):
    """Many copies of a fixed-horizon environment stepped in one call.

    Episodes never end early: after ``horizon`` steps the caller calls ``reset``. Actions are
    clipped to the action box by the environment.
    """

    num_envs: int

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start new episodes; returns obs (num_envs, obs_dim) and info arrays."""

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Advance every copy; returns obs (num_envs, obs_dim), rewards (num_envs,), info."""


@dataclass(frozen=True, kw_only=True)
class Budget:
    """How much a method may spend, by tier."""

    tier: str
    """One of ``smoke`` (seconds, for tests), ``quick`` (minutes), ``paper`` (the paper's budget)."""
    env_steps: int
    """Environment steps an online method may take (offline methods may ignore it)."""
    pool_size: int
    """Behaviours sampled for evaluation (1500 at ``paper``)."""


@dataclass(frozen=True, kw_only=True)
class Task:
    """What a method knows about the problem: spaces and an environment factory — never ω."""

    domain_id: str
    split: str
    obs_dim: int
    act_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    horizon: int
    make_env: Callable[[int, int], BatchedEnv]
    """``make_env(num_envs, seed)`` returns a batched environment (task rewards are there, but an
    imitation method should not use them)."""
    validation_demos: Sequence[Trajectory] = field(default_factory=tuple)
    """Held-out intervals' demos, for offline early stopping only (paper App. D)."""


@dataclass(frozen=True, kw_only=True)
class RunContext:
    """Run-level services handed to a method before ``fit`` (all optional to use)."""

    checkpoint_dir: Path | None = None
    """Folder for resumable training state (write atomically; it may be killed at any time)."""
    resume: bool = False
    """Continue from the latest training state in ``checkpoint_dir`` if there is one."""
    tensorboard_dir: Path | None = None
    """Write TensorBoard scalars here when set."""
    progress: bool = True
    """Show a progress bar (env steps/s and main losses)."""
    curve: Callable[[int], None] | None = None
    """The learning curve: an online method calls ``curve(env_steps_done)`` after each of the
    iterations ``curve_iterations(iterations, curve_points)``; the runner then scores the method's
    behaviours as they are (``behaviors``, ``diagnostics``, ``demo_latents``) into the record's
    ``curve``. Scoring reads the method and changes nothing it trains with."""
    curve_points: int = 10
    """How many evenly spaced points of the budget the curve has (the last one at the end)."""


def curve_iterations(iterations: int, points: int) -> frozenset[int]:
    """The iteration counts (1 … ``iterations``) after which a curve point is scored: ``points``
    evenly spaced fractions of the budget, the last at its end."""
    return frozenset(max(1, math.ceil(k * iterations / points)) for k in range(1, points + 1)) if points > 0 else frozenset()


@runtime_checkable
class Method(Protocol):
    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget, seed: int) -> None: ...

    def behaviors(self, n: int, *, seed: int) -> Behaviors: ...


def method_config(method: Any) -> dict:
    """The effective config a method reports (``{}`` if it does not report one)."""
    fn = getattr(method, "config", None)
    return dict(fn()) if callable(fn) else {}


def method_diagnostics(method: Any) -> dict:
    """Training diagnostics a method reports (optional hook ``diagnostics() -> dict[str, float]``),
    e.g. the decoder's log-likelihood gain over the prior; ``{}`` if it reports none."""
    import math

    fn = getattr(method, "diagnostics", None)
    if not callable(fn):
        return {}
    out = fn()
    if not isinstance(out, dict):
        raise TypeError(f"{type(method).__name__}.diagnostics() must return a dict, got {type(out).__name__}")
    def number(v: Any) -> Any:  # a non-finite number is recorded as null (records are standard JSON)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return v
        return float(v) if math.isfinite(v) else None

    return {str(k): number(v) for k, v in out.items()}


def planned_config(method: Any, domain_id: str, split: str) -> dict | None:
    """What ``config()`` will report after ``fit`` on this domain and split, if the method can say
    beforehand (optional hook ``planned_config(domain_id, split) -> dict``); None otherwise."""
    fn = getattr(method, "planned_config", None)
    return dict(fn(domain_id, split)) if callable(fn) else None
