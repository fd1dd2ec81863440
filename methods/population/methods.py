"""The online methods' two hooks (paper Algorithm 2, lines 4–7) over a population.

Each class is its single-run method file with a member axis: the same steps in the same order,
the member axis carried by the ensembled networks (``ensemble``), the per-member optimisers and
random streams (``optim``) and the batched objectives (``objectives``). ``population_class``
maps a single-run method class to its twin. The Lipschitz variants differ from their parents
only in the decoder (spectral norm, inputs scaled by λ_C), which the ensembled decoder carries
(``ensemble.EnsembleSpectralLinear``), so their twins only name their single-run class.
"""

from __future__ import annotations

from gsd_bench.methods.gsd import GSD
from gsd_bench.methods.ig import IG
from gsd_bench.methods.ig_con import IGCon
from gsd_bench.methods.ig_condist import IGConDist
from gsd_bench.methods.ig_condist_lipz import IGConDistLipz
from gsd_bench.methods.ig_lipz import IGLipz
from gsd_bench.methods.online import OnlineImitation
from gsd_bench.methods.population.loop import MemberBatch, PopulationError, PopulationOnline
from gsd_bench.methods.population.objectives import (adversarial_step, conditioned_samples, constrained_decoder_step,
                                                     distillation_penalty, expert_and_policy_samples)


class PopIG(PopulationOnline):
    """IG: D(s, a) by GAIL + gradient penalty; q unconstrained (``ig.IG``)."""

    single = IG

    def update_discriminator(self, batch: MemberBatch) -> dict[str, list[float]]:
        cfg, metrics = self.cfg, {}
        gp = self.per_member("gp_weight")
        for _ in range(cfg.disc_steps):
            s = expert_and_policy_samples(self.demo, batch.sa, cfg.disc_batch, self.rng)
            metrics = adversarial_step(self.nets["disc"], self.opts["disc"], s.real, s.fake, gp_weight=gp, rng=self.rng)
        return metrics


class PopIGCon(PopulationOnline):
    """IG+Con: D(s, a, z) against policy and mismatched-latent expert fakes (``ig_con.IGCon``)."""

    single = IGCon

    def update_discriminator(self, batch: MemberBatch) -> dict[str, list[float]]:
        cfg, metrics = self.cfg, {}
        gp = self.per_member("gp_weight")
        policy_saz = self.disc_input(batch.sa, batch.z)
        for _ in range(cfg.disc_steps):
            s = conditioned_samples(self.demo, batch.demo_latents, policy_saz, cfg.disc_batch, self.rng)
            metrics = adversarial_step(self.nets["disc"], self.opts["disc"], s.real, s.fake, gp_weight=gp, rng=self.rng)
        return metrics


class PopIGConDist(PopulationOnline):
    """IG+ConDist: D = σ(λ_S [f + g] + b) with the distillation penalty (``ig_condist.IGConDist``)."""

    single = IGConDist

    def update_discriminator(self, batch: MemberBatch) -> dict[str, list[float]]:
        cfg, metrics = self.cfg, {}
        disc = self.nets["disc"]
        gp, weight = self.per_member("gp_weight"), self.per_member("distill_weight")
        policy_saz = self.disc_input(batch.sa, batch.z)
        for _ in range(cfg.disc_steps):
            s = conditioned_samples(self.demo, batch.demo_latents, policy_saz, cfg.disc_batch, self.rng)
            penalty = distillation_penalty(disc, s.real, s.fake[:, : cfg.disc_batch], weight)
            metrics = adversarial_step(disc, self.opts["disc"], s.real, s.fake, gp_weight=gp, rng=self.rng,
                                       penalty=penalty)
        metrics["charts/bias_b"] = disc.bias.detach().tolist()
        return metrics


class PopIGLipz(PopIG):
    """IG+Lipz: IG with a λ_C-Lipschitz decoder (``ig_lipz.IGLipz``); λ_C per member, through each
    member's decoder (its input scale), the rest is IG."""

    single = IGLipz


class PopIGConDistLipz(PopIGConDist):
    """IG+ConDist+Lipz: IG+ConDist with a λ_C-Lipschitz decoder (``ig_condist_lipz.IGConDistLipz``)."""

    single = IGConDistLipz


class PopGSD(PopIGConDist):
    """GSD: IG+ConDist's discriminator, the f-relevant constraint on q and its λ (``gsd.GSD``)."""

    single = GSD
    transition_pairs = GSD.transition_pairs
    """The single run's own pairs, ⟨s, a⟩ → ⟨s', a'⟩ with a' greedy at (s', z^π): every tensor just
    carries the member axis in front."""

    def update_decoder(self, batch: MemberBatch) -> dict[str, list[float]]:
        cfg, metrics = self.cfg, {}
        pairs = self.transition_pairs(batch)
        lambda_c, slack = self.per_member("lambda_c"), self.per_member("slack")
        rest = self.per_member("violation_target", lambda v: 1.0 - v)
        for _ in range(cfg.dec_steps):
            metrics = constrained_decoder_step(
                self.nets["decoder"], self.opts["decoder"], self.nets["multiplier"], self.opts["multiplier"], pairs,
                lambda_c=lambda_c, slack=slack, batch=cfg.dec_batch, rng=self.rng, grad_clip=self.dec_clip,
                clipped=self.dec_clipped, form=cfg.constraint_form, lambda_update=cfg.lambda_update,
                violation_rest=rest)
        return metrics


POPULATION_CLASSES: dict[type[OnlineImitation], type[PopulationOnline]] = {
    IG: PopIG, IGCon: PopIGCon, IGConDist: PopIGConDist, GSD: PopGSD,
    IGLipz: PopIGLipz, IGConDistLipz: PopIGConDistLipz,
}


def population_class(method: object) -> type[PopulationOnline]:
    """The population twin of a method instance's exact class (``PopulationError`` if none)."""
    cls = POPULATION_CLASSES.get(type(method))
    if cls is None:
        supported = ", ".join(sorted(c.method_id for c in POPULATION_CLASSES))
        raise PopulationError(f"{getattr(method, 'method_id', type(method).__name__)!r} cannot be trained as a "
                              f"population (supported: {supported})")
    return cls


def supports(method: object) -> bool:
    return type(method) in POPULATION_CLASSES
