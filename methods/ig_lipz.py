"""IG+Lipz: IG with a λ_C-Lipschitz decoder (Choi et al., 2021; Park et al., 2022; paper §4).

Spectral norm on every decoder layer and inputs scaled by λ_C, so that
‖μ(s,a) − μ(s',a')‖ ≤ λ_C · ‖s⊕a − s'⊕a'‖ for all pairs. Everything else is IG.
"""

from __future__ import annotations

from dataclasses import dataclass

from gsd_bench.methods.ig import IG, IGConfig


@dataclass(frozen=True, kw_only=True)
class IGLipzConfig(IGConfig):
    """IG plus the decoder's Lipschitz constant."""

    lambda_c: float = 1.0
    """λ_C: the decoder's Lipschitz constant in s⊕a (Table 2 sweep list, printed there as λ_S)."""


class IGLipz(IG):
    """InfoGAIL with a spectral-normalised, λ_C-Lipschitz decoder."""

    Config = IGLipzConfig
    method_id = "ig-lipz"

    def lipschitz_scale(self) -> float:
        return self.cfg.lambda_c
