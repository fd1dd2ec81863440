"""Diffusion policy (paper App. D, after D3IL): a DDPM over actions conditioned on the state.

ε-prediction network ε(s, a_t, emb(t)), a two-hidden-layer MLP over s ⊕ a_t ⊕ a sinusoidal
embedding of t (16 dims, the paper). Cosine noise schedule (Nichol & Dhariwal, 2021; s = 0.008,
β_t ≤ 0.999) with T = 24 denoising steps (the paper). Training: t ~ U{0..T−1}, a_t = √ᾱ_t a +
√(1 − ᾱ_t) ε, loss ‖ε(s, a_t, t) − ε‖². Sampling: a_T ~ N(0, I), then for t = T−1..0 the predicted
a₀ is clipped to the action box and a_{t−1} drawn from the posterior q(a_{t−1} | a_t, a₀) (variance
β̃_t; no noise at t = 0). Adam, lr 1e-3; an exponential moving average of the weights (0.995) is
what is validated, saved and sampled.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch import nn

from gsd_bench.methods.offline import OfflineConfig, OfflineMethod, mlp


@dataclass(frozen=True, kw_only=True)
class DiffusionConfig(OfflineConfig):
    denoising_steps: int = 24
    """Number of diffusion steps T (the paper: 24)."""
    time_embedding: int = 16
    """Width of the sinusoidal timestep embedding (the paper: 16)."""
    ema_decay: float = 0.995
    """Decay of the weights' exponential moving average."""
    cosine_s: float = 0.008
    """Offset s of the cosine schedule."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.denoising_steps <= 10000:
            raise ValueError(f"denoising_steps must be in 1..10000, got {self.denoising_steps}")
        if self.time_embedding < 2 or self.time_embedding % 2:
            raise ValueError(f"time_embedding must be an even number ≥ 2, got {self.time_embedding}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.cosine_s <= 0:
            raise ValueError(f"cosine_s must be positive, got {self.cosine_s}")


def cosine_betas(steps: int, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """β_t = min(1 − ᾱ(t+1)/ᾱ(t), max_beta) with ᾱ(t) = cos²((t/T + s)/(1 + s) · π/2), float64."""
    def alpha_bar(t: float) -> float:
        return math.cos((t / steps + s) / (1 + s) * math.pi / 2) ** 2
    return torch.tensor([min(1 - alpha_bar(t + 1) / alpha_bar(t), max_beta) for t in range(steps)],
                        dtype=torch.float64)


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of integer timesteps t (B,) → (B, dim)."""
    freqs = torch.exp(-math.log(10000.0) * torch.arange(dim // 2, dtype=torch.float32) / (dim // 2))
    ang = t.float()[:, None] * freqs[None]
    return torch.cat([ang.sin(), ang.cos()], dim=1)


class Diffusion(OfflineMethod):
    """DDPM action sampler with a cosine schedule and EMA weights."""

    Config = DiffusionConfig
    GRAD_STEPS = {"smoke": 200, "quick": 5000, "paper": 20000}
    optimizer = "adam"

    def build(self, obs_dim: int, act_dim: int) -> nn.ModuleDict:
        cfg = self.cfg
        betas = cosine_betas(cfg.denoising_steps, cfg.cosine_s)
        alphas = 1 - betas
        ab = torch.cumprod(alphas, 0)
        ab_prev = torch.cat([torch.ones(1, dtype=torch.float64), ab[:-1]])
        self.sched = {
            "sqrt_ab": ab.sqrt(), "sqrt_1m_ab": (1 - ab).sqrt(),
            # posterior q(a_{t-1} | a_t, a_0) = N(c0 a_0 + ct a_t, var)
            "c0": betas * ab_prev.sqrt() / (1 - ab), "ct": (1 - ab_prev) * alphas.sqrt() / (1 - ab),
            "var": betas * (1 - ab_prev) / (1 - ab),
        }
        self.sched = {k: v.float() for k, v in self.sched.items()}
        net = mlp(obs_dim + act_dim + cfg.time_embedding, act_dim, cfg.hidden)
        ema = copy.deepcopy(net)
        for p in ema.parameters():
            p.requires_grad_(False)
        return nn.ModuleDict({"eps": net, "ema": ema})

    def eval_nets(self) -> nn.ModuleDict:
        return _EMAView(self.nets)

    def after_step(self) -> None:
        d = self.cfg.ema_decay
        with torch.no_grad():
            for pe, p in zip(self.nets["ema"].parameters(), self.nets["eps"].parameters()):
                pe.mul_(d).add_(p, alpha=1 - d)

    def _eps(self, net, x, a_t, t):
        return net(torch.cat([x, a_t, time_embedding(t, self.cfg.time_embedding)], 1))

    def loss(self, nets, x, y, gen):
        t = torch.randint(0, self.cfg.denoising_steps, (len(x),), generator=gen)
        noise = torch.randn(y.shape, generator=gen)
        a_t = self.sched["sqrt_ab"][t, None] * y + self.sched["sqrt_1m_ab"][t, None] * noise
        return ((self._eps(nets["eps"], x, a_t, t) - noise) ** 2).mean()

    def sample(self, x, state, gen):
        net, s = self.nets["ema"], self.sched
        a = torch.randn((len(x), len(self.act_low)), generator=gen)
        for i in reversed(range(self.cfg.denoising_steps)):
            t = torch.full((len(x),), i, dtype=torch.long)
            a0 = (a - s["sqrt_1m_ab"][i] * self._eps(net, x, a, t)) / s["sqrt_ab"][i]
            a0 = torch.clamp(a0, self.act_low, self.act_high)
            a = s["c0"][i] * a0 + s["ct"][i] * a
            if i > 0:
                a = a + s["var"][i].sqrt() * torch.randn(a.shape, generator=gen)
        return a


class _EMAView(nn.ModuleDict):
    """The EMA network seen under the name the loss uses (validation and files use the EMA)."""

    def __init__(self, nets: nn.ModuleDict):
        super().__init__({"eps": nets["ema"]})
