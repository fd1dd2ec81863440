"""The shared scaffold of the offline baselines (paper App. D): data, early stopping, sampling, files.

Each offline method (``bc_vae``, ``ibc``, ``bet``, ``diffusion``) is a short file that says only
what its paper says: which networks it has (``build``), its training loss on one minibatch
(``loss``) and how it draws an action for a batch of states (``sample``). This module does the rest,
the same way for all of them:

- **Data.** Observations and actions of the train demos are standardised with the train demos'
  statistics (a dimension whose std is below 1e-6 is left unscaled); everything a method sees is in
  that standardised space, and ``act_low`` / ``act_high`` are the action box in it.
- **Early stopping.** Every ``eval_every`` gradient steps the method's loss on the held-out
  intervals' demos (``task.validation_demos``, their only use) is computed with a fixed random
  stream, and the weights of least validation loss are kept. The chosen step and its loss are in
  the run record's ``diagnostics``.
- **Behaviours.** A pool of n behaviours is one batched sampler: every call draws one action for
  all n states in one forward pass (no per-behaviour loop). Behaviour i's randomness is row i of
  the pool's random stream (a ``torch.Generator`` seeded by the evaluation seed), so the n
  behaviours are n distinct, reproducible samplers.
- **Files.** Weights and statistics in ``model.safetensors``, the config in ``config.json``; never
  a pickle.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Sequence

import numpy as np
import torch
from torch import nn

from gsd_bench.api import Budget, Task
from gsd_bench.methods.configs import check_ranges, typed_values
from gsd_bench.methods.persistence import read_model, write_model
from gsd_bench.types import Trajectory

VALIDATION_SEED = 0x7A11D


@dataclass(frozen=True, kw_only=True)
class OfflineConfig:
    """Training options shared by the offline baselines (paper App. D: two hidden layers of 100)."""

    hidden: int = 100
    """Units in each of the two hidden layers."""
    lr: float = 1e-3
    """Learning rate."""
    weight_decay: float = 0.0
    """Decoupled (AdamW) weight decay."""
    batch_size: int = 256
    """Minibatch size (the whole data set when it is smaller)."""
    grad_steps: int = 0
    """Gradient steps; 0 picks by budget tier (the method's ``GRAD_STEPS``)."""
    eval_every: int = 100
    """Gradient steps between validation checks (early stopping)."""
    grad_clip: float | None = None
    """Gradient-norm clip; None = no clip."""
    early_stopping: bool = True
    """Keep the weights of least validation loss (the paper); false keeps the last weights."""

    def __post_init__(self) -> None:
        check_ranges(self)
        for name in ("hidden", "batch_size", "eval_every"):
            _at_least(name, getattr(self, name), 1)
        _at_least("grad_steps", self.grad_steps, 0)
        if self.lr <= 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be non-negative, got {self.weight_decay}")
        if self.grad_clip is not None and self.grad_clip <= 0:
            raise ValueError(f"grad_clip must be positive (or none), got {self.grad_clip}")


def _at_least(name: str, value: int, low: int) -> None:
    if value < low:
        raise ValueError(f"{name} must be at least {low}, got {value}")


def mlp(inp: int, out: int, hidden: int) -> nn.Sequential:
    """Two hidden layers of ``hidden`` ReLU units."""
    return nn.Sequential(nn.Linear(inp, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, out))


def stack(demos: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
    """(states, actions) of every step of the demos, float32."""
    return (np.concatenate([d.obs[:-1] for d in demos]).astype(np.float32),
            np.concatenate([d.acts for d in demos]).astype(np.float32))


def _scale(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    std = x.std(axis=0)
    return x.mean(axis=0), np.where(std < 1e-6, 1.0, std).astype(np.float32)


class OfflinePool:
    """n behaviours of an offline method acting in one batched call (see the module docstring)."""

    def __init__(self, method: "OfflineMethod", n: int, seed: int, latents: torch.Tensor | None = None):
        self.method, self.n = method, n
        self.gen = torch.Generator().manual_seed(int(seed))
        self.state = method.pool_state(n, self.gen, latents)

    def reset(self) -> None:
        pass  # a behaviour keeps its random stream (and its latent, if any) over all its episodes

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.method
        x = torch.as_tensor((np.asarray(obs, dtype=np.float32) - m.obs_mean) / m.obs_std)
        a = m.sample(x, self.state, self.gen).numpy() * m.act_std + m.act_mean
        return np.clip(a, m.low, m.high)


class OfflineMethod:
    """Base of the offline baselines: subclasses set ``Config`` and ``GRAD_STEPS`` and write
    ``build``, ``loss`` and ``sample`` (and, if they need them, ``prepare``, ``after_step``,
    ``extra_tensors``, ``pool_state``)."""

    Config: ClassVar[type] = OfflineConfig
    legacy_config: ClassVar[dict[str, Any]] = {"early_stopping": True}
    GRAD_STEPS: ClassVar[dict[str, int]] = {"smoke": 200, "quick": 3000, "paper": 10000}
    optimizer: ClassVar[str] = "adamw"

    def __init__(self) -> None:
        self.cfg = self.Config()
        self.nets: nn.ModuleDict | None = None
        self.env_steps_used = 0
        self._diagnostics: dict[str, float] = {}

    # ---- what each method writes -------------------------------------------------------------
    def build(self, obs_dim: int, act_dim: int) -> nn.ModuleDict:
        raise NotImplementedError

    def loss(self, nets: nn.ModuleDict, x: torch.Tensor, y: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        """The training loss on standardised states x (B, obs_dim) and actions y (B, act_dim)."""
        raise NotImplementedError

    def sample(self, x: torch.Tensor, state: Any, gen: torch.Generator) -> torch.Tensor:
        """One standardised action per row of x, drawn with ``gen`` (rows are behaviours)."""
        raise NotImplementedError

    def prepare(self, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> None:
        """Fit anything data-dependent before the networks are built (BeT's k-means)."""

    def after_step(self) -> None:
        """Called after every optimiser step (the diffusion policy's EMA)."""

    def eval_nets(self) -> nn.ModuleDict:
        """The networks used for validation and sampling (the EMA copy for diffusion)."""
        return self.nets

    def extra_tensors(self) -> dict[str, torch.Tensor]:
        """Data-dependent tensors to save beside the weights (BeT's bin centres)."""
        return {}

    def load_extra(self, tensors: dict[str, torch.Tensor]) -> None:
        pass

    def pool_state(self, n: int, gen: torch.Generator, latents: torch.Tensor | None) -> Any:
        """Per-pool state made once when the behaviours are created (BC-VAE's latents)."""
        return None

    # ---- options ----------------------------------------------------------------------------
    def set_overrides(self, overrides: dict[str, str]) -> None:
        values = typed_values(self.Config, dict(overrides), where="--set")
        self.cfg = dataclasses.replace(self.cfg, **values)

    def config(self) -> dict:
        return dataclasses.asdict(self.cfg)

    def diagnostics(self) -> dict[str, float]:
        return dict(self._diagnostics)

    # ---- training ---------------------------------------------------------------------------
    def _set_data(self, task: Task, obs: np.ndarray, acts: np.ndarray) -> None:
        self.obs_mean, self.obs_std = _scale(obs)
        self.act_mean, self.act_std = _scale(acts)
        self.low = np.asarray(task.action_low, dtype=np.float32)
        self.high = np.asarray(task.action_high, dtype=np.float32)
        self._set_bounds()

    def _set_bounds(self) -> None:
        self.act_low = torch.as_tensor((self.low - self.act_mean) / self.act_std, dtype=torch.float32)
        self.act_high = torch.as_tensor((self.high - self.act_mean) / self.act_std, dtype=torch.float32)

    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget, seed: int) -> None:
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        gen = torch.Generator().manual_seed(int(seed))
        obs, acts = stack(demos)
        if len(obs) == 0:
            raise ValueError("no demonstration steps to train on")
        self._set_data(task, obs, acts)
        x = torch.as_tensor((obs - self.obs_mean) / self.obs_std)
        y = torch.as_tensor((acts - self.act_mean) / self.act_std)
        self.prepare(x.numpy(), y.numpy(), rng)
        self.nets = self.build(task.obs_dim, task.act_dim)
        params = [p for p in self.nets.parameters() if p.requires_grad]
        if self.optimizer == "adam":
            opt = torch.optim.Adam(params, lr=self.cfg.lr)
        else:
            opt = torch.optim.AdamW(params, lr=self.cfg.lr, weight_decay=self.cfg.weight_decay)
        val = None
        if task.validation_demos:
            vo, va = stack(task.validation_demos)
            val = (torch.as_tensor((vo - self.obs_mean) / self.obs_std),
                   torch.as_tensor((va - self.act_mean) / self.act_std))
        steps = self.cfg.grad_steps or self.GRAD_STEPS[budget.tier]
        batch = min(self.cfg.batch_size, len(x))
        best, best_step, best_state, last = np.inf, steps, None, float("nan")
        for step in range(1, steps + 1):
            idx = torch.as_tensor(rng.integers(0, len(x), size=batch))
            loss = self.loss(self.nets, x[idx], y[idx], gen)
            opt.zero_grad()
            loss.backward()
            if self.cfg.grad_clip is not None:
                nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
            opt.step()
            self.after_step()
            last = float(loss.detach())
            if not np.isfinite(last):
                raise FloatingPointError(f"training loss became {last} at step {step}; lower lr")
            if val is not None and (step % self.cfg.eval_every == 0 or step == steps):
                v = self.validation_loss(*val)
                if v < best:
                    best, best_step = v, step
                    best_state = {k: t.detach().clone() for k, t in self.eval_nets().state_dict().items()}
        if best_state is not None and self.cfg.early_stopping:
            self.eval_nets().load_state_dict(best_state)
        elif val is not None:
            best, best_step = self.validation_loss(*val), steps
        # the kept weights: their step and validation loss
        self._diagnostics = {"train_loss_final": last, "validation_loss": float(best) if val is not None else float("nan"),
                             "best_step": float(best_step), "grad_steps": float(steps)}

    def validation_loss(self, vx: torch.Tensor, vy: torch.Tensor) -> float:
        """Mean loss over the validation set with a fixed random stream (comparable across checks)."""
        gen = torch.Generator().manual_seed(VALIDATION_SEED)
        nets = self.eval_nets()
        total, size = 0.0, 1024
        for i in range(0, len(vx), size):
            with torch.no_grad() if self.validation_no_grad else torch.enable_grad():
                part = self.loss(nets, vx[i:i + size], vy[i:i + size], gen)
            total += float(part.detach()) * len(vx[i:i + size])
        return total / len(vx)

    validation_no_grad: ClassVar[bool] = True
    """False for a loss that needs gradients inside (IBC's Langevin counter-examples)."""

    # ---- behaviours and files --------------------------------------------------------------
    def behaviors(self, n: int, *, seed: int) -> OfflinePool:
        if self.nets is None:
            raise RuntimeError("call fit() or load() before behaviors()")
        return OfflinePool(self, n, seed)

    def save(self, directory: Path) -> None:
        tensors = {f"net.{k}": v for k, v in self.eval_nets().state_dict().items()}
        for name in ("obs_mean", "obs_std", "act_mean", "act_std", "low", "high"):
            tensors[f"data.{name}"] = torch.as_tensor(np.asarray(getattr(self, name), dtype=np.float32))
        tensors.update({f"extra.{k}": v for k, v in self.extra_tensors().items()})
        write_model(directory, tensors, self.config())

    def load(self, directory: Path, task: Task) -> None:
        cfg, tensors = read_model(directory)
        self.cfg = self.Config(**typed_values(self.Config, cfg, where=str(Path(directory) / "config.json")))
        for name in ("obs_mean", "obs_std", "act_mean", "act_std", "low", "high"):
            setattr(self, name, tensors[f"data.{name}"].numpy())
        self._set_bounds()
        self.load_extra({k[6:]: v for k, v in tensors.items() if k.startswith("extra.")})
        self.nets = self.build(task.obs_dim, task.act_dim)
        self.eval_nets().load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
