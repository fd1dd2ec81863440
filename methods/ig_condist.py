"""IG+ConDist: InfoGAIL with conditioned distillation (paper §5.2, Eqs. 3–4).

    3    z^ξ per demo from the decoder (product of Gaussians)
    4    D(s, a, z) = σ(λ_S · [f(s, a) + g(s, a, z)] + b),  f, g ∈ [0, 1], b learnable (init −5)
    5    f, g, b ← BCE(expert (s, a, z^ξ) = 1; policy (s, a, z^π), mismatched expert = 0)
                  + 0.1 · gradient penalty + weight · (E_ξ[g²] + E_π[g²])
    6–7  q ← max E_π[log q(z^π | s, a)]
    8    r = softplus(D_logit(s, a, z^π)) + (1 − λ_I) · log q(z^π | s, a)
"""

from __future__ import annotations

from dataclasses import dataclass

from gsd_bench.methods.discriminators import (ConditionedDistillation, adversarial_step, conditioned_samples,
                                              distillation_penalty)
from gsd_bench.methods.online import OnlineConfig, OnlineImitation, PolicyBatch


@dataclass(frozen=True, kw_only=True)
class IGConDistConfig(OnlineConfig):
    """Shared online hyperparameters plus the conditioned-distillation discriminator's."""

    lambda_s: float = 10.0
    """λ_S: scale of f + g in the discriminator's logit (Table 1)."""
    b_init: float = -5.0
    """Initial value of the learnable logit bias b (Table 1)."""
    distill_weight: float = 1e-3
    """Weight of the distillation penalty E[g²] on expert and policy samples (Table 2)."""


class IGConDist(OnlineImitation):
    """InfoGAIL whose discriminator distils a task-relevance f(s, a) out of D(s, a, z)."""

    Config = IGConDistConfig
    method_id = "ig-condist"
    conditioned = True

    def build_models(self, sa_dim: int) -> None:
        cfg = self.cfg
        disc = ConditionedDistillation(sa_dim, cfg.latent_dim, cfg.hidden, lambda_s=cfg.lambda_s, b_init=cfg.b_init)
        self.register("disc", disc, cfg.disc_lr)
        self.make_decoder(sa_dim)

    def update_discriminator(self, batch: PolicyBatch) -> dict[str, float]:
        cfg, metrics = self.cfg, {}
        disc = self.nets["disc"]
        policy_saz = self.disc_input(batch.sa, batch.z)
        for _ in range(cfg.disc_steps):
            real, fake = conditioned_samples(batch.demo, batch.demo_latents, policy_saz, cfg.disc_batch, batch.gen)
            penalty = distillation_penalty(disc, real, fake[: cfg.disc_batch], cfg.distill_weight)
            metrics = adversarial_step(disc, self.opts["disc"], real, fake, gp_weight=cfg.gp_weight, gen=batch.gen,
                                       penalty=penalty)
        metrics["charts/bias_b"] = float(disc.bias.detach())
        return metrics
