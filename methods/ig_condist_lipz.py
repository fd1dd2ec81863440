"""IG+ConDist+Lipz: IG+ConDist with a λ_C-Lipschitz decoder (spectral norm, inputs scaled by λ_C)."""

from __future__ import annotations

from dataclasses import dataclass

from gsd_bench.methods.ig_condist import IGConDist, IGConDistConfig


@dataclass(frozen=True, kw_only=True)
class IGConDistLipzConfig(IGConDistConfig):
    """IG+ConDist plus the decoder's Lipschitz constant."""

    lambda_c: float = 1.0
    """λ_C: the decoder's Lipschitz constant in s⊕a (Table 2 sweep list, printed there as λ_S)."""


class IGConDistLipz(IGConDist):
    """Conditioned distillation with a spectral-normalised, λ_C-Lipschitz decoder."""

    Config = IGConDistLipzConfig
    method_id = "ig-condist-lipz"

    def lipschitz_scale(self) -> float:
        return self.cfg.lambda_c
