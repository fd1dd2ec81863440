"""IG: InfoGAIL (Li et al., 2017) — D(s, a) and an unregularised decoder q(z | s, a).

Algorithm 2 with lines 4–5 replaced by plain GAIL on D(s, a) and no constraint in line 7:

    4–5  D ← BCE(expert s⊕a = 1, policy s⊕a = 0) + 0.1 · gradient penalty
    6–7  q ← max E_π[log q(z^π | s, a)]
    8    r = softplus(D_logit(s, a)) + (1 − λ_I) · log q(z^π | s, a)
"""

from __future__ import annotations

from dataclasses import dataclass

from gsd_bench.methods.discriminators import Discriminator, adversarial_step, expert_and_policy_samples
from gsd_bench.methods.online import OnlineConfig, OnlineImitation, PolicyBatch


@dataclass(frozen=True, kw_only=True)
class IGConfig(OnlineConfig):
    """IG has only the shared online hyperparameters."""


class IG(OnlineImitation):
    """InfoGAIL: unconditioned discriminator, mutual-information reward from q."""

    Config = IGConfig
    method_id = "ig"

    def build_models(self, sa_dim: int) -> None:
        self.register("disc", Discriminator(sa_dim, self.cfg.hidden), self.cfg.disc_lr)
        self.make_decoder(sa_dim)

    def update_discriminator(self, batch: PolicyBatch) -> dict[str, float]:
        cfg, metrics = self.cfg, {}
        for _ in range(cfg.disc_steps):
            real, fake = expert_and_policy_samples(batch.demo, batch.sa, cfg.disc_batch, batch.gen)
            metrics = adversarial_step(self.nets["disc"], self.opts["disc"], real, fake,
                                       gp_weight=cfg.gp_weight, gen=batch.gen)
        return metrics
