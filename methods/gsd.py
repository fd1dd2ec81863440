"""GSD: Guided Strategy Discovery (paper Algorithm 2) — conditioned distillation + f-relevant diversity.

    3    z^π ~ N(0, I), τ^π with π(·|·, z^π); z^ξ per demo from q (product of Gaussians)
    4–5  f, g, b exactly as IG+ConDist (D = σ(λ_S [f + g] + b), BCE + GP + distillation penalty)
    6    δ = f(s,a) · [(λ_C ‖s⊕a − s'⊕a'‖ f(s',a'))² − ‖μ(s,a) − μ(s',a')‖²],  a' = greedy π(s', z^π)
         J^E = E_π[log q(z^π | s, a) + λ · min(δ, ε)]
    7    q ← ascent on J^E;  λ ← descent on E_π[δ] (grows while the pairs violate on average)
    8    r = softplus(D_logit(s, a, z^π)) + (1 − λ_I) · log q(z^π | s, a)

Two departures from Eq. 2 and Algorithm 2 as printed, each chosen by measurement (docs/gsd-fidelity.md):

- **Squared distances** (as the authors' code). With plain norms every violated pair pushes
  μ(s,a) − μ(s',a') with a force of constant size λ·f whatever the gap, an L1-like pull that
  drives μ to a constant: on PointMaze the decoder's log-likelihood gain over the prior was
  0.22 nats against IG+ConDist's 1.61 in the same runs, so GSD's diversity reward was nearly a
  constant. The squared form has the same feasible set (‖Δμ‖ ≤ λ_C d f') and a force ∝ ‖Δμ‖.
- **λ on the mean of δ**, not of min(δ, ε). With ε = 1e-6, E[min(δ, ε)] is negative whenever
  any pair is violated, so λ grows without bound (PointMaze 100 → ~1,000 in the quick tier,
  DriveLaneshift's paper tier 500 → ~19,000). Descending on E[δ] enforces the constraint in
  expectation — the f-weighted mean squared latent speed may not exceed the f-weighted mean
  squared allowance — and λ has an equilibrium (it stayed within 3 % of its initial value).
  The decoder still maximises min(δ, ε) per pair, so over-satisfying pairs earn nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gsd_bench.methods.constraints import FORMS, LAMBDA_UPDATES, LagrangeMultiplier, TransitionPairs, constrained_decoder_step
from gsd_bench.methods.ig_condist import IGConDist, IGConDistConfig
from gsd_bench.methods.online import PolicyBatch


@dataclass(frozen=True, kw_only=True)
class GSDConfig(IGConDistConfig):
    """IG+ConDist's hyperparameters plus the task-relevance constraint's."""

    lambda_c: float = 1.0
    """λ_C: latent distance allowed per unit of ‖s⊕a − s'⊕a'‖ at full relevance (Eq. 2)."""
    lambda_init: float = 500.0
    """Initial Lagrange multiplier λ (Table 2)."""
    lambda_lr: float = 1e-3
    """Adam learning rate of log λ (Table 1)."""
    slack: float = 1e-6
    """Constraint slack ε in min(δ, ε) (Table 1)."""
    constraint_form: str = "squared"
    """Distances in Eq. 2: ``squared`` (the authors' code; adopted) or ``norm`` (as printed)."""
    lambda_max: float | None = None
    """Upper bound on λ (None: unbounded, as the paper)."""
    lambda_update: str = "mean"
    """λ descends on ``mean`` E[δ] (adopted), ``slack`` E[min(δ, ε)] (Algorithm 2) or ``rate`` τ − P(δ < 0)."""
    violation_target: float = 0.1
    """τ of ``lambda_update = rate``: the fraction of violated pairs λ settles at."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.constraint_form not in FORMS:
            raise ValueError(f"constraint_form must be one of {', '.join(FORMS)}, got {self.constraint_form!r}")
        if self.lambda_update not in LAMBDA_UPDATES:
            raise ValueError(f"lambda_update must be one of {', '.join(LAMBDA_UPDATES)}, got {self.lambda_update!r}")
        if self.lambda_max is not None and not self.lambda_max >= self.lambda_init:
            raise ValueError(f"lambda_max ({self.lambda_max}) must be at least lambda_init ({self.lambda_init})")


class GSD(IGConDist):
    """Guided Strategy Discovery."""

    Config = GSDConfig
    method_id = "gsd"

    def build_models(self, sa_dim: int) -> None:
        super().build_models(sa_dim)
        self.register("multiplier", LagrangeMultiplier(self.cfg.lambda_init, self.cfg.lambda_max), self.cfg.lambda_lr)

    @torch.no_grad()
    def transition_pairs(self, batch: PolicyBatch) -> TransitionPairs:
        """⟨s, a⟩ → ⟨s', a'⟩ for every policy step, a' the greedy action at (s', z^π)."""
        a_next = self.nets["policy"].mean(torch.cat([batch.next_obs, batch.z], dim=-1))
        sa_next = torch.cat([batch.next_obs, a_next], dim=-1)
        f = self.nets["disc"].task_relevance
        return TransitionPairs(sa=batch.sa, sa_next=sa_next, z=batch.z, f=f(batch.sa), f_next=f(sa_next),
                               pair_distance=torch.linalg.vector_norm(batch.sa - sa_next, dim=-1))

    def update_decoder(self, batch: PolicyBatch) -> dict[str, float]:
        cfg, metrics = self.cfg, {}
        pairs = self.transition_pairs(batch)
        for _ in range(cfg.dec_steps):
            metrics = constrained_decoder_step(
                self.nets["decoder"], self.opts["decoder"], self.nets["multiplier"], self.opts["multiplier"], pairs,
                lambda_c=cfg.lambda_c, slack=cfg.slack, batch=cfg.dec_batch, gen=batch.gen,
                grad_clip=cfg.dec_grad_clip, form=cfg.constraint_form,
                lambda_update=cfg.lambda_update, violation_target=cfg.violation_target)
        return metrics
