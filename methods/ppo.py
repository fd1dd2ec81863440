"""The one batched PPO core (and PPOBC) shared by every online method.

- Many environment copies are stepped together with one policy forward per step; a rollout is
  stored in preallocated (T, N, …) tensors.
- Policy: tanh-mean Gaussian with a state-independent log-std. The mean is squashed into the
  action box; the log-probability is that of the Gaussian around the mean (the sample itself is
  not squashed; the environment clips it). Evaluation uses the mean (greedy).
- Episodes have a fixed length and one iteration collects exactly one episode per copy, so the
  horizon end is the true end of the finite-horizon objective: GAE treats it as terminal and does
  not bootstrap (the policy sees no time feature, so a bootstrapped V(s_H) would only add noise).
- PPOBC (Jena et al., 2021): the PPO loss plus ``w · 0.5^(progress / halflife)`` times the
  negative log-likelihood of demo actions given (s, inferred z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import nn

from gsd_bench.api import BatchedEnv
from gsd_bench.methods.blocks import adam, mlp, normalise, sample_rows
from gsd_bench.methods.configs import check_ranges

__all__ = [
    "PPOConfig", "GaussianPolicy", "Rollout", "collect_rollout", "gae", "ppo_update",
    "bc_weight", "bc_warmstart", "make_optimizer", "rl_weight",
]


BC_MIXINGS = ("additive", "convex")
WARMSTART_LATENTS = ("demo", "transition")
WARMSTART_LOSSES = ("mse", "nll")


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """PPO / PPOBC hyperparameters (paper Table 1 unless noted)."""

    hidden: tuple[int, ...] = (100, 100)
    """Hidden widths of the policy, value and discriminator MLPs (Table 2 "NN hidden dimensions")."""
    policy_lr: float = 3e-4
    """Adam learning rate of policy and value function."""
    policy_weight_decay: float = 0.0
    """Decoupled (AdamW) weight decay on the policy parameters (Table 2; coupled L2 at 1e-3 kills
    the policy, see ``blocks.adam``)."""
    init_log_std: float = -0.5
    """Initial log standard deviation of the Gaussian policy (not in the paper)."""
    clip: float = 0.2
    """PPO ratio clip."""
    entropy_coef: float = 1e-4
    """Entropy bonus weight."""
    value_coef: float = 0.5
    """Value-loss weight in the joint policy/value loss (not in the paper)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.97
    """GAE λ."""
    ppo_epochs: int = 10
    """Passes over each iteration's samples (not in the paper)."""
    minibatch_size: int = 256
    """Minibatch size of PPO, discriminator and decoder updates."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip of the policy/value update (not in the paper)."""
    update_interval: int = 10_000
    """Environment steps per iteration (Table 2 "NN update interval"); one episode per env copy,
    so the number of copies is update_interval // horizon."""
    bc_weight: float = 0.0
    """PPOBC behaviour-cloning weight w; 0 gives plain PPO (Table 2)."""
    bc_halflife: float = 0.1
    """PPOBC half-life as a fraction of the training budget (Table 2)."""
    bc_mixing: str = "additive"
    """PPOBC's mix with β = 0.5^(progress / halflife): ``additive`` PPO + w·β·BC, or ``convex``
    (1 − β)·PPO + β·w·BC as the authors' code (training opens as pure BC)."""
    bc_warmstart_steps: int = 10_000
    """Gradient steps of BC warm start before online training (Table 1 "BC warmstart epochs",
    read as minibatch steps)."""
    bc_warmstart_lr: float = 1e-3
    """Adam learning rate of the BC warm start (not in the paper)."""
    bc_warmstart_latent: str = "demo"
    """Latents of the BC warm start: ``demo`` (one prior z per demonstration) or ``transition``
    (a fresh prior z per transition, as the authors' code: the policy starts out ignoring z)."""
    bc_warmstart_loss: str = "mse"
    """The BC warm start's loss: ``mse`` on the mean (the log-std keeps ``init_log_std``) or ``nll``
    (the Gaussian's negative log-likelihood, log-std trained too, as the authors' code)."""

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.bc_mixing not in BC_MIXINGS:
            raise ValueError(f"bc_mixing must be one of {', '.join(BC_MIXINGS)}, got {self.bc_mixing!r}")
        if self.bc_warmstart_loss not in WARMSTART_LOSSES:
            raise ValueError(f"bc_warmstart_loss must be one of {', '.join(WARMSTART_LOSSES)}, "
                             f"got {self.bc_warmstart_loss!r}")
        if self.bc_warmstart_latent not in WARMSTART_LATENTS:
            raise ValueError(f"bc_warmstart_latent must be one of {', '.join(WARMSTART_LATENTS)}, "
                             f"got {self.bc_warmstart_latent!r}")


class GaussianPolicy(nn.Module):
    """π(a | s, z): tanh-squashed mean in the action box, state-independent log-std."""

    def __init__(self, inp: int, act_dim: int, hidden: Sequence[int], low: np.ndarray, high: np.ndarray,
                 init_log_std: float) -> None:
        super().__init__()
        self.body = mlp(inp, hidden, act_dim, "tanh")
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))
        low_t, high_t = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("action_center", (high_t + low_t) / 2)
        self.register_buffer("action_half", (high_t - low_t) / 2)

    def mean(self, x: torch.Tensor) -> torch.Tensor:
        return self.action_center + self.action_half * torch.tanh(self.body(x))

    def log_prob(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Log-density of the Gaussian around the squashed mean, summed over action dims."""
        z = (a - self.mean(x)) * torch.exp(-self.log_std)
        return (-0.5 * z.pow(2) - self.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def entropy(self) -> torch.Tensor:
        return (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()


def make_optimizer(policy: nn.Module, value: nn.Module, cfg: PPOConfig) -> torch.optim.Optimizer:
    return adam([
        {"params": list(policy.parameters()), "weight_decay": cfg.policy_weight_decay},
        {"params": list(value.parameters()), "weight_decay": 0.0},
    ], lr=cfg.policy_lr)


@dataclass
class Rollout:
    """One iteration's on-policy samples, preallocated once and refilled in place.

    obs:     (T + 1, N, obs_dim) normalised states s_0 … s_T (s_T is the final state)
    z:       (N, latent_dim) the latent each copy was run with (fixed for the episode)
    raw:     (T, N, act_dim) the Gaussian samples (what the log-probabilities are of)
    acts:    (T, N, act_dim) the actions as applied (clipped to the box); D and q see these
    """

    obs: torch.Tensor
    z: torch.Tensor
    raw: torch.Tensor
    acts: torch.Tensor

    @classmethod
    def empty(cls, horizon: int, num_envs: int, obs_dim: int, act_dim: int, latent_dim: int) -> "Rollout":
        return cls(obs=torch.zeros(horizon + 1, num_envs, obs_dim), z=torch.zeros(num_envs, latent_dim),
                   raw=torch.zeros(horizon, num_envs, act_dim), acts=torch.zeros(horizon, num_envs, act_dim))

    @property
    def horizon(self) -> int:
        return self.raw.shape[0]

    @property
    def num_envs(self) -> int:
        return self.raw.shape[1]

    def policy_inputs(self) -> torch.Tensor:
        """(T, N, obs_dim + latent_dim) = s_t ⊕ z."""
        z = self.z.expand(self.horizon, -1, -1)
        return torch.cat([self.obs[:-1], z], dim=-1)


@torch.no_grad()
def collect_rollout(env: BatchedEnv, policy: GaussianPolicy, buf: Rollout, *, seed: int,
                    shift: torch.Tensor, scale: torch.Tensor, low: torch.Tensor, high: torch.Tensor,
                    gen: torch.Generator, clip: float | None = None) -> None:
    """Run one episode in every copy with the latents already in ``buf.z``; fill ``buf``."""
    obs, _ = env.reset(seed=seed)
    buf.obs[0] = normalise(torch.as_tensor(obs, dtype=torch.float32), shift, scale, clip)
    std = torch.exp(policy.log_std)
    for t in range(buf.horizon):
        mean = policy.mean(torch.cat([buf.obs[t], buf.z], dim=-1))
        raw = mean + std * torch.randn(mean.shape, generator=gen)
        act = torch.clamp(raw, low, high)
        buf.raw[t], buf.acts[t] = raw, act
        obs, _, _ = env.step(act.numpy())
        buf.obs[t + 1] = normalise(torch.as_tensor(obs, dtype=torch.float32), shift, scale, clip)


def gae(rewards: torch.Tensor, values: torch.Tensor, gamma: float, lam: float,
        last_value: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimates over (T, N) rewards; returns (advantages, returns).

    ``last_value`` bootstraps beyond the last step; None treats the last step as terminal.
    """
    adv = torch.empty_like(rewards)
    next_value = torch.zeros_like(rewards[0]) if last_value is None else last_value
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * next_value - values[t]
        running = delta + gamma * lam * running
        adv[t] = running
        next_value = values[t]
    return adv, adv + values


def bc_weight(cfg: PPOConfig, progress: float) -> float:
    """PPOBC weight w · 0.5^(progress / halflife), progress ∈ [0, 1] of the budget."""
    if cfg.bc_weight <= 0:
        return 0.0
    return cfg.bc_weight * 0.5 ** (progress / cfg.bc_halflife)


def rl_weight(cfg: PPOConfig, progress: float) -> float:
    """The PPO term's weight: 1 (``additive``), or 1 − 0.5^(progress / halflife) (``convex``)."""
    if cfg.bc_weight <= 0 or cfg.bc_mixing == "additive":
        return 1.0
    return 1.0 - 0.5 ** (progress / cfg.bc_halflife)


def ppo_update(policy: GaussianPolicy, value: nn.Module, opt: torch.optim.Optimizer, *, x: torch.Tensor,
               raw: torch.Tensor, advantages: torch.Tensor, returns: torch.Tensor, cfg: PPOConfig,
               gen: torch.Generator, bc: tuple[torch.Tensor, torch.Tensor, float] | None = None,
               rl_weight: float = 1.0) -> dict[str, float]:
    """Clipped-surrogate PPO on flat samples (M, …); ``bc`` = (demo inputs, demo actions, weight);
    ``rl_weight`` scales the policy-gradient and entropy terms (PPOBC's convex mix; the value
    loss keeps its weight).

    With PPOBC the minibatch's demo rows go through the policy in the same forward pass as its
    policy rows (one 2·mb-row pass instead of two mb-row passes: the nets are small enough that
    the per-pass cost, not the arithmetic, dominates)."""
    with torch.no_grad():
        old_logp = policy.log_prob(x, raw)
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    params = [p for g in opt.param_groups for p in g["params"]]
    n, mb = len(x), min(cfg.minibatch_size, len(x))
    use_bc = bc is not None and bc[2] > 0
    no_bc = torch.zeros(())
    stats: list[torch.Tensor] = []
    for _ in range(cfg.ppo_epochs):
        perm = torch.randperm(n, generator=gen)
        for start in range(0, n - mb + 1, mb):
            idx = perm[start:start + mb]
            x_mb, adv_mb = x[idx], adv[idx]
            if use_bc:
                j = sample_rows(len(bc[0]), min(mb, len(bc[0])), gen)
                logp_all = policy.log_prob(torch.cat([x_mb, bc[0][j]]), torch.cat([raw[idx], bc[1][j]]))
                logp, bc_loss = logp_all[:mb], -logp_all[mb:].mean()
            else:
                logp, bc_loss = policy.log_prob(x_mb, raw[idx]), no_bc
            ratio = torch.exp(logp - old_logp[idx])
            surrogate = torch.min(ratio * adv_mb, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv_mb)
            pg_loss = -surrogate.mean()
            v_loss = (value(x_mb).squeeze(-1) - returns[idx]).pow(2).mean()
            if rl_weight == 1.0:
                loss = pg_loss + cfg.value_coef * v_loss - cfg.entropy_coef * policy.entropy()
            else:
                loss = rl_weight * (pg_loss - cfg.entropy_coef * policy.entropy()) + cfg.value_coef * v_loss
            if use_bc:
                loss = loss + bc[2] * bc_loss
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            opt.step()
            with torch.no_grad():
                stats.append(torch.stack([pg_loss, v_loss, bc_loss, (old_logp[idx] - logp).mean(),
                                          ((ratio - 1).abs() > cfg.clip).float().mean()]))
    pg, vl, bcl, kl, cf = torch.stack(stats).mean(0).tolist() if stats else [0.0] * 5
    return {"losses/policy": pg, "losses/value": vl, "losses/bc": bcl, "charts/approx_kl": kl,
            "charts/clip_fraction": cf, "charts/policy_std": float(torch.exp(policy.log_std.detach()).mean())}


def bc_warmstart(policy: GaussianPolicy, x: torch.Tensor, acts: torch.Tensor, *, steps: int, lr: float,
                 minibatch: int, gen: torch.Generator, loss: str = "mse") -> float:
    """Fit the policy to demo actions: ``mse`` fits the mean (the NLL at a fixed std; the log-std
    keeps its initial value, so online exploration starts as configured), ``nll`` the Gaussian's
    log-likelihood with the log-std trained too (the authors'). Returns the last minibatch's MSE."""
    nll = loss == "nll"
    opt = adam(list(policy.body.parameters()) + ([policy.log_std] if nll else []), lr=lr)
    mse = torch.zeros(())
    mb = min(minibatch, len(x))
    for _ in range(steps):
        j = sample_rows(len(x), mb, gen)
        mse = (policy.mean(x[j]) - acts[j]).pow(2).mean()
        objective = -policy.log_prob(x[j], acts[j]).mean() if nll else mse
        opt.zero_grad(set_to_none=True)
        objective.backward()
        opt.step()
    return float(mse.detach())
