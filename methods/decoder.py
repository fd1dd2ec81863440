"""The latent decoder q(z | s, a) and demo-latent inference (paper §3, App. C.2).

q is a diagonal Gaussian with mean and log-std heads (log-std clamped to [−20, 2]). It is trained
by maximising log q(z | s, a) on policy samples with the z that generated them. IG+Lipz and
IG+ConDist+Lipz make it λ_C-Lipschitz: spectral norm on every layer (ReLU is 1-Lipschitz) with
the input multiplied by λ_C.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm

from gsd_bench.methods.blocks import MLP, DemoTensors, sample_rows

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class GaussianDecoder(nn.Module):
    """q(z | s, a) = N(μ(s⊕a), diag σ(s⊕a)²); ``lipschitz_scale`` = λ_C makes μ and log σ
    λ_C-Lipschitz in s⊕a (None: unconstrained)."""

    def __init__(self, inp: int, latent_dim: int, hidden: Sequence[int], *,
                 lipschitz_scale: float | None = None) -> None:
        super().__init__()
        wrap = spectral_norm if lipschitz_scale is not None else (lambda m: m)
        layers: list[nn.Module] = []
        width = inp
        for h in hidden:
            layers += [wrap(nn.Linear(width, h)), nn.ReLU()]
            width = h
        self.body = MLP(*layers)
        self.mean_head = wrap(nn.Linear(width, latent_dim))
        self.log_std_head = wrap(nn.Linear(width, latent_dim))
        self.input_scale = 1.0 if lipschitz_scale is None else float(lipschitz_scale)

    def forward(self, sa: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(μ, log σ) for s⊕a."""
        h = self.body(sa * self.input_scale)
        return self.mean_head(h), torch.clamp(self.log_std_head(h), LOG_STD_MIN, LOG_STD_MAX)

    def log_prob(self, z: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        """log q(z | s, a), summed over latent dims."""
        mu, log_std = self(sa)
        return gaussian_log_prob(z, mu, log_std)


def gaussian_log_prob(z: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(z | μ, diag exp(log_std)²), summed over the last dimension."""
    u = (z - mu) * torch.exp(-log_std)
    return (-0.5 * u.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def product_of_gaussians(mu: torch.Tensor, log_std: torch.Tensor, group: torch.Tensor | None = None,
                         num_groups: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Product of per-step Gaussians N(μ_t, σ_t²), rows (M, d) pooled by ``group`` (M,) ids.

    Returns (mean, variance), each (num_groups, d): precision Σ σ_t⁻², mean Σ μ_t σ_t⁻² / precision.
    ``group=None`` pools all rows into one group.
    """
    if group is None:
        group = torch.zeros(len(mu), dtype=torch.long)
    prec_t = torch.exp(-2 * log_std)
    precision = torch.zeros(num_groups, mu.shape[1]).index_add_(0, group, prec_t)
    weighted = torch.zeros(num_groups, mu.shape[1]).index_add_(0, group, mu * prec_t)
    return weighted / precision, 1.0 / precision


@torch.no_grad()
def infer_demo_latents(decoder: GaussianDecoder, demo: DemoTensors) -> torch.Tensor:
    """z^ξ for each demonstration, (num_demos, latent_dim): the mean of the product of the
    decoder's per-step posteriors over the demo (transitions assumed independent, App. C.2)."""
    mu, log_std = decoder(torch.cat([demo.obs, demo.acts], dim=-1))
    return product_of_gaussians(mu, log_std, demo.demo, demo.num_demos)[0]


def decoder_step(decoder: GaussianDecoder, opt: torch.optim.Optimizer, sa: torch.Tensor, z: torch.Tensor, *,
                 batch: int, gen: torch.Generator, grad_clip: float | None) -> dict[str, float]:
    """One step of maximising E_π[log q(z^π | s, a)] on a minibatch of policy samples."""
    i = sample_rows(len(sa), batch, gen)
    log_q = decoder.log_prob(z[i], sa[i]).mean()
    opt.zero_grad(set_to_none=True)
    (-log_q).backward()
    if grad_clip is not None:
        nn.utils.clip_grad_norm_(decoder.parameters(), grad_clip)
    opt.step()
    return {"losses/decoder_log_q": float(log_q.detach())}
