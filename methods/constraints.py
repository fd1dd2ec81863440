"""f-relevant diversity: the GSD constraint (paper Eq. 2, Algorithm 2 lines 6–7).

For a policy transition ⟨s, a⟩ → ⟨s', a'⟩ (a' = the policy's greedy action at (s', z)):

    δ = f(s,a) · [λ_C · ‖s⊕a − s'⊕a'‖ · f(s',a') − ‖μ(s,a) − μ(s',a')‖]   (≥ 0 when satisfied)

The decoder maximises J^E = E[log q(z|s,a) + λ · min(δ, ε)] and the multiplier λ = exp(log λ)
does gradient *descent* on its constraint term: E[min(δ, ε)] as Algorithm 2 (``slack``: λ grows
while any pair is violated by more than the others' slack ε) or E[δ] (``mean``, GSD's default:
λ grows while the pairs violate on average). Distances are plain norms as printed in Eq. 2
(``norm``) or squared as in the authors' code (``squared``, GSD's default); why both defaults is
in ``gsd.py`` and docs/gsd-fidelity.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from gsd_bench.methods.blocks import sample_rows
from gsd_bench.methods.decoder import GaussianDecoder, gaussian_log_prob


FORMS = ("norm", "squared")
LAMBDA_UPDATES = ("slack", "mean", "rate")
"""What λ descends on: ``slack`` E[min(δ, ε)] (Algorithm 2: grows while any pair is violated by
more than the others' ε), ``mean`` E[δ] (grows only while the pairs violate on average) or
``rate`` τ − P(δ < 0) (a chance constraint: grows while more than a fraction τ of pairs violate)."""


def relevance_delta(f_sa: torch.Tensor, f_next: torch.Tensor, pair_distance: torch.Tensor,
                    latent_distance: torch.Tensor, lambda_c: float, form: str = "norm") -> torch.Tensor:
    """δ of Eq. 2 per transition.

    ``norm``:    f(s,a) · [λ_C ‖s⊕a − s'⊕a'‖ f(s',a') − ‖μ(s,a) − μ(s',a')‖]      (Eq. 2 as printed)
    ``squared``: f(s,a) · [(λ_C ‖s⊕a − s'⊕a'‖ f(s',a'))² − ‖μ(s,a) − μ(s',a')‖²]  (authors' code)
    """
    limit = lambda_c * pair_distance * f_next
    if form == "norm":
        return f_sa * (limit - latent_distance)
    if form == "squared":
        return f_sa * (limit.pow(2) - latent_distance.pow(2))
    raise ValueError(f"unknown constraint form {form!r}; valid forms: {', '.join(FORMS)}")


def constraint_term(delta: torch.Tensor, slack: float) -> torch.Tensor:
    """min(δ, ε): no reward for over-satisfying the constraint beyond the slack."""
    return torch.clamp(delta, max=slack)


class LagrangeMultiplier(nn.Module):
    """λ = exp(log λ) > 0, initialised to ``init`` (Table 2 "Lambda initial value")."""

    def __init__(self, init: float, maximum: float | None = None) -> None:
        super().__init__()
        self.log_value = nn.Parameter(torch.tensor(math.log(init)))
        self.log_max = None if maximum is None else math.log(maximum)

    @property
    def value(self) -> torch.Tensor:
        return torch.exp(self.log_value)


def multiplier_step(multiplier: LagrangeMultiplier, opt: torch.optim.Optimizer, term: torch.Tensor) -> float:
    """Gradient descent of J^E on λ: ∂J^E/∂λ = E[min(δ, ε)], negative while violated (λ grows)."""
    loss = multiplier.value * term.detach().mean()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    if multiplier.log_max is not None:
        with torch.no_grad():
            multiplier.log_value.clamp_(max=multiplier.log_max)
    return float(multiplier.value.detach())


@dataclass(frozen=True)
class TransitionPairs:
    """Consecutive policy pairs for Eq. 2, flat (M, …), everything but μ fixed for the decoder.

    sa, sa_next:    (M, obs_dim + act_dim) s⊕a and s'⊕a'
    z:              (M, latent_dim) the latent of the episode
    f, f_next:      (M,) task relevance f(s,a), f(s',a')
    pair_distance:  (M,) ‖s⊕a − s'⊕a'‖
    """

    sa: torch.Tensor
    sa_next: torch.Tensor
    z: torch.Tensor
    f: torch.Tensor
    f_next: torch.Tensor
    pair_distance: torch.Tensor


def constrained_decoder_step(decoder: GaussianDecoder, opt: torch.optim.Optimizer, multiplier: LagrangeMultiplier,
                             lambda_opt: torch.optim.Optimizer, pairs: TransitionPairs, *, lambda_c: float,
                             slack: float, batch: int, gen: torch.Generator,
                             grad_clip: float | None, form: str = "norm",
                             lambda_update: str = "slack", violation_target: float = 0.1) -> dict[str, float]:
    """One ascent step of the decoder on J^E and one descent step of λ (Algorithm 2 line 7)."""
    i = sample_rows(len(pairs.sa), batch, gen)
    mu, log_std = decoder(pairs.sa[i])
    mu_next, _ = decoder(pairs.sa_next[i])
    log_q = gaussian_log_prob(pairs.z[i], mu, log_std)
    delta = relevance_delta(pairs.f[i], pairs.f_next[i], pairs.pair_distance[i],
                            torch.linalg.vector_norm(mu - mu_next, dim=-1), lambda_c, form)
    term = constraint_term(delta, slack)
    objective = (log_q + multiplier.value.detach() * term).mean()
    opt.zero_grad(set_to_none=True)
    (-objective).backward()
    if grad_clip is not None:
        nn.utils.clip_grad_norm_(decoder.parameters(), grad_clip)
    opt.step()
    if lambda_update == "slack":
        lam = multiplier_step(multiplier, lambda_opt, term)
    elif lambda_update == "mean":
        lam = multiplier_step(multiplier, lambda_opt, delta)
    else:  # mean of (1[δ ≥ 0] − (1 − τ)) = τ − P(δ < 0)
        lam = multiplier_step(multiplier, lambda_opt, (delta.detach() >= 0).float() - (1.0 - violation_target))
    delta = delta.detach()
    return {"losses/decoder_log_q": float(log_q.detach().mean()), "charts/constraint_delta": float(delta.mean()),
            "charts/constraint_violation": float((delta < 0).float().mean()), "charts/lambda": lam}
