"""Behaviour cloning (paper App. D): an MLP from state to action trained with mean squared error.

Two hidden layers of 100 (ReLU), inputs standardised with the demos' statistics, Adam, full-batch
or minibatch 256. The held-out intervals' demos (``task.validation_demos``) are used only for early
stopping: the weights with the lowest validation MSE are kept. BC models no action noise, so its
behaviours are deterministic and every behaviour of a pool is the same policy (its recovery error
is simply the distance from its single factor value to each desired one).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from gsd_bench.api import Behaviors, Budget, Task
from gsd_bench.methods.configs import check_ranges, typed_values
from gsd_bench.methods.offline import mlp, stack
from gsd_bench.methods.persistence import read_model, write_model
from gsd_bench.types import Trajectory

GRAD_STEPS = {"smoke": 200, "quick": 3000, "paper": 10000}


@dataclass(frozen=True, kw_only=True)
class BCConfig:
    hidden: int = 100
    """Units in each of the two hidden layers."""
    lr: float = 1e-3
    """Adam learning rate."""
    batch_size: int = 256
    """Minibatch size (full batch when the data set is smaller)."""
    grad_steps: int = 0
    """Gradient steps; 0 picks by budget tier (smoke 200, quick 3000, paper 10000)."""
    eval_every: int = 100
    """Validation check interval (gradient steps) for early stopping."""

    def __post_init__(self) -> None:
        check_ranges(self)
        for name, low in (("batch_size", 1), ("grad_steps", 0), ("eval_every", 1)):
            if getattr(self, name) < low:
                raise ValueError(f"{name} must be at least {low}, got {getattr(self, name)}")


class _Greedy:
    def __init__(self, net: nn.Module, mean: np.ndarray, std: np.ndarray, low: np.ndarray, high: np.ndarray):
        self.net, self.mean, self.std, self.low, self.high = net, mean, std, low, high

    def reset(self) -> None:
        pass

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor((np.asarray(obs, dtype=np.float32) - self.mean) / self.std)
        return np.clip(self.net(x).numpy(), self.low, self.high)


class BC:
    """Behaviour cloning with MSE and validation early stopping."""

    def __init__(self) -> None:
        self.cfg = BCConfig()
        self.net: nn.Module | None = None
        self.env_steps_used = 0

    def set_overrides(self, overrides: dict[str, str]) -> None:
        self.cfg = dataclasses.replace(self.cfg, **typed_values(BCConfig, dict(overrides), where="--set"))

    def config(self) -> dict:
        return dataclasses.asdict(self.cfg)

    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget, seed: int) -> None:
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        obs, acts = stack(demos)
        self.mean = obs.mean(axis=0)
        self.std = obs.std(axis=0) + 1e-6
        self.low, self.high = task.action_low, task.action_high
        self.net = mlp(task.obs_dim, task.act_dim, self.cfg.hidden)
        opt = torch.optim.Adam(self.net.parameters(), lr=self.cfg.lr)
        x = torch.as_tensor((obs - self.mean) / self.std)
        y = torch.as_tensor(acts)
        val = None
        if task.validation_demos:
            vo, va = stack(task.validation_demos)
            val = (torch.as_tensor((vo - self.mean) / self.std), torch.as_tensor(va))
        steps = self.cfg.grad_steps or GRAD_STEPS[budget.tier]
        best, best_state = np.inf, None
        for step in range(1, steps + 1):
            idx = torch.as_tensor(rng.integers(0, len(x), size=min(self.cfg.batch_size, len(x))))
            loss = ((self.net(x[idx]) - y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            if val is not None and (step % self.cfg.eval_every == 0 or step == steps):
                with torch.no_grad():
                    v = float(((self.net(val[0]) - val[1]) ** 2).mean())
                if v < best:
                    best, best_state = v, {k: t.clone() for k, t in self.net.state_dict().items()}
        if best_state is not None:
            self.net.load_state_dict(best_state)
        self.validation_mse = float(best)

    def behaviors(self, n: int, *, seed: int) -> Behaviors:
        if self.net is None:
            raise RuntimeError("call fit() or load() before behaviors()")
        return _Greedy(self.net, self.mean, self.std, self.low, self.high)

    def save(self, directory: Path) -> None:
        tensors = {f"net.{k}": v for k, v in self.net.state_dict().items()}
        for name in ("mean", "std", "low", "high"):
            tensors[name] = torch.as_tensor(np.asarray(getattr(self, name), dtype=np.float32))
        write_model(directory, tensors, self.config())

    def load(self, directory: Path, task: Task) -> None:
        cfg, tensors = read_model(directory)
        self.set_overrides({k: str(v) for k, v in cfg.items()})
        self.net = mlp(task.obs_dim, task.act_dim, self.cfg.hidden)
        self.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        for name in ("mean", "std", "low", "high"):
            setattr(self, name, tensors[name].numpy())
