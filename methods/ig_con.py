"""IG+Con: InfoGAIL with a latent-conditioned discriminator D(s, a, z) (paper App. C.2).

    3    z^ξ per demo from the decoder (product of Gaussians)
    4–5  D ← BCE(expert (s, a, z^ξ) = 1; policy (s, a, z^π) and expert (s, a, mismatched z^ξ) = 0),
         real rows up-sampled to balance the classes, + 0.1 · gradient penalty
    6–7  q ← max E_π[log q(z^π | s, a)]
    8    r = softplus(D_logit(s, a, z^π)) + (1 − λ_I) · log q(z^π | s, a)
"""

from __future__ import annotations

from dataclasses import dataclass

from gsd_bench.methods.discriminators import Discriminator, adversarial_step, conditioned_samples
from gsd_bench.methods.online import OnlineConfig, OnlineImitation, PolicyBatch


@dataclass(frozen=True, kw_only=True)
class IGConConfig(OnlineConfig):
    """IG+Con has only the shared online hyperparameters."""


class IGCon(OnlineImitation):
    """InfoGAIL with D(s, a, z) trained against mismatched-latent expert fakes."""

    Config = IGConConfig
    method_id = "ig-con"
    conditioned = True

    def build_models(self, sa_dim: int) -> None:
        self.register("disc", Discriminator(sa_dim + self.cfg.latent_dim, self.cfg.hidden), self.cfg.disc_lr)
        self.make_decoder(sa_dim)

    def update_discriminator(self, batch: PolicyBatch) -> dict[str, float]:
        cfg, metrics = self.cfg, {}
        policy_saz = self.disc_input(batch.sa, batch.z)
        for _ in range(cfg.disc_steps):
            real, fake = conditioned_samples(batch.demo, batch.demo_latents, policy_saz, cfg.disc_batch, batch.gen)
            metrics = adversarial_step(self.nets["disc"], self.opts["disc"], real, fake,
                                       gp_weight=cfg.gp_weight, gen=batch.gen)
        return metrics
