"""Discriminators and their objectives (paper §5.2, App. C.2).

Every discriminator maps one concatenated input x (s⊕a, or s⊕a⊕z when conditioned) to a logit,
so the gradient penalty and the BCE step are written once for all of them. Expert = 1.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from gsd_bench.methods.blocks import DemoTensors, mlp, sample_rows


class Discriminator(nn.Module):
    """D(x) = σ(MLP(x)); x = s⊕a (IG) or s⊕a⊕z (the conditioned discriminator of IG+Con)."""

    def __init__(self, inp: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.net = mlp(inp, hidden, 1, "tanh")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


class ConditionedDistillation(nn.Module):
    """D(s,a,z) = σ(λ_S · [f(s,a) + g(s,a,z)] + b) (Eq. 3) with f, g ∈ [0, 1] sigmoid heads."""

    def __init__(self, sa_dim: int, latent_dim: int, hidden: Sequence[int], *, lambda_s: float, b_init: float) -> None:
        super().__init__()
        self.sa_dim = sa_dim
        self.lambda_s = float(lambda_s)
        self.f_net = mlp(sa_dim, hidden, 1, "tanh")
        self.g_net = mlp(sa_dim + latent_dim, hidden, 1, "tanh")
        self.bias = nn.Parameter(torch.tensor(float(b_init)))

    def task_relevance(self, sa: torch.Tensor) -> torch.Tensor:
        """f(s,a) ∈ [0, 1] from s⊕a (or from a longer x, whose first sa_dim columns are used)."""
        return torch.sigmoid(self.f_net(sa[..., : self.sa_dim])).squeeze(-1)

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        """g(s,a,z) ∈ [0, 1] from s⊕a⊕z."""
        return torch.sigmoid(self.g_net(x)).squeeze(-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lambda_s * (self.task_relevance(x) + self.residual(x)) + self.bias


def imitation_reward(logit: torch.Tensor) -> torch.Tensor:
    """The positive-log reward −log(1 − D) = softplus(logit) (App. C.2)."""
    return F.softplus(logit)


def bce_loss(real_logit: torch.Tensor, fake_logit: torch.Tensor) -> torch.Tensor:
    """−E_real[log D] − E_fake[log(1 − D)] from logits."""
    return F.softplus(-real_logit).mean() + F.softplus(fake_logit).mean()


def gradient_penalty(disc: nn.Module, real: torch.Tensor, fake: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Two-sided penalty E[(‖∇_x logit(x̂)‖ − 1)²] at x̂ = u·real + (1 − u)·fake, u ~ U(0, 1) per row
    (Gulrajani et al., 2017); ``real`` and ``fake`` have the same number of rows."""
    u = torch.rand(len(real), 1, generator=gen)
    x = (u * real + (1 - u) * fake).detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(disc(x).sum(), x, create_graph=True)
    return (grad.norm(dim=1) - 1).pow(2).mean()


def adversarial_step(disc: nn.Module, opt: torch.optim.Optimizer, real: torch.Tensor, fake: torch.Tensor, *,
                     gp_weight: float, gen: torch.Generator, penalty: torch.Tensor | None = None) -> dict[str, float]:
    """One gradient step on BCE + gp_weight · gradient penalty (+ an extra ``penalty`` term)."""
    real_logit, fake_logit = disc(real), disc(fake)
    loss = bce_loss(real_logit, fake_logit) + gp_weight * gradient_penalty(disc, real, fake, gen)
    if penalty is not None:
        loss = loss + penalty
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    with torch.no_grad():
        acc = 0.5 * ((real_logit > 0).float().mean() + (fake_logit < 0).float().mean())
    return {"losses/discriminator": float(loss.detach()), "charts/discriminator_accuracy": float(acc)}


def expert_and_policy_samples(demo: DemoTensors, policy_sa: torch.Tensor, batch: int,
                              gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(real, fake) = (``batch`` expert s⊕a, ``batch`` policy s⊕a) for the unconditioned D."""
    e = sample_rows(len(demo.obs), batch, gen)
    p = sample_rows(len(policy_sa), batch, gen)
    return torch.cat([demo.obs[e], demo.acts[e]], dim=-1), policy_sa[p]


def mismatched_demos(demo_index: torch.Tensor, num_demos: int, gen: torch.Generator) -> torch.Tensor:
    """For each demo index i, a different demo j ≠ i chosen uniformly (needs num_demos ≥ 2)."""
    shift = torch.randint(1, num_demos, demo_index.shape, generator=gen)
    return (demo_index + shift) % num_demos


def conditioned_samples(demo: DemoTensors, demo_latents: torch.Tensor, policy_saz: torch.Tensor, batch: int,
                        gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(real, fake) for a conditioned discriminator D(s,a,z) (App. C.2).

    real: expert (s, a, z^ξ of its own demo); fake: ``batch`` policy (s, a, z^π) plus ``batch``
    expert (s, a, z^ξ of a *different* demo), so that D cannot ignore z. Real rows are up-sampled
    (drawn with replacement) to as many as the fakes, which balances the classes.
    """
    p = sample_rows(len(policy_saz), batch, gen)
    fakes = [policy_saz[p]]
    if demo.num_demos >= 2:
        e = sample_rows(len(demo.obs), batch, gen)
        wrong = mismatched_demos(demo.demo[e], demo.num_demos, gen)
        fakes.append(torch.cat([demo.obs[e], demo.acts[e], demo_latents[wrong]], dim=-1))
    fake = torch.cat(fakes)
    r = sample_rows(len(demo.obs), len(fake), gen)
    real = torch.cat([demo.obs[r], demo.acts[r], demo_latents[demo.demo[r]]], dim=-1)
    return real, fake


def distillation_penalty(disc: ConditionedDistillation, expert_saz: torch.Tensor, policy_saz: torch.Tensor,
                         weight: float) -> torch.Tensor:
    """weight · (E_ξ[g(s,a,z^ξ)²] + E_π[g(s,a,z^π)²]) — the distillation objective J^R (Eq. 4) as a loss."""
    return weight * (disc.residual(expert_saz).pow(2).mean() + disc.residual(policy_saz).pow(2).mean())
