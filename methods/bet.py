"""Behaviour Transformer without history (paper App. D, after D3IL): k-means bins plus offsets.

The standardised demo actions are clustered by k-means (``scipy.cluster.vq.kmeans2``, k-means++
initialisation, seeded) into K = min(``bins``, number of distinct demo actions) centres — fitted
and encoded in the same standardised space (D3IL fits on raw actions and encodes standardised ones;
not copied). With no history the transformer reduces to an MLP from the state to K bin logits and K
per-bin offsets. Loss: focal loss (γ = 2) on the demo action's nearest bin plus the MSE of that
bin's offset against (action − centre). AdamW lr 1e-3, weight decay 0.1, gradient clip 1.

Sampling: a bin from softmax(logits), then that bin's centre + offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.cluster.vq import kmeans2
from torch import nn

from gsd_bench.methods.offline import OfflineConfig, OfflineMethod, mlp


@dataclass(frozen=True, kw_only=True)
class BeTConfig(OfflineConfig):
    weight_decay: float = 0.1
    """AdamW weight decay (D3IL: 0.1)."""
    grad_clip: float | None = 1.0
    """Gradient-norm clip (D3IL: 1)."""
    bins: int = 64
    """Upper bound on the number of k-means bins K."""
    focal_gamma: float = 2.0
    """Focal-loss focusing parameter γ."""
    offset_weight: float = 1.0
    """Weight of the offset MSE beside the focal loss."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.bins <= 4096:
            raise ValueError(f"bins must be in 1..4096, got {self.bins}")
        if self.focal_gamma < 0 or self.offset_weight < 0:
            raise ValueError("focal_gamma and offset_weight must be non-negative")


def focal_loss(logits: torch.Tensor, target: torch.Tensor, gamma: float) -> torch.Tensor:
    """Mean of −(1 − p_t)^γ log p_t over the batch (Lin et al., 2017)."""
    log_p = F.log_softmax(logits, dim=1).gather(1, target[:, None]).squeeze(1)
    return (-(1 - log_p.exp()) ** gamma * log_p).mean()


class BeT(OfflineMethod):
    """k-means action bins, a bin classifier and per-bin offsets."""

    Config = BeTConfig
    GRAD_STEPS = {"smoke": 200, "quick": 5000, "paper": 20000}

    def prepare(self, x, y, rng):
        k = min(self.cfg.bins, len(np.unique(y, axis=0)))
        centres, _ = kmeans2(y.astype(np.float64), k, minit="++", seed=rng)
        self.centres = torch.as_tensor(centres, dtype=torch.float32)

    def extra_tensors(self):
        return {"centres": self.centres}

    def load_extra(self, tensors):
        self.centres = tensors["centres"]

    def build(self, obs_dim: int, act_dim: int) -> nn.ModuleDict:
        k = len(self.centres)
        return nn.ModuleDict({"head": mlp(obs_dim, k * (1 + act_dim), self.cfg.hidden)})

    def _heads(self, nets, x):
        out = nets["head"](x)
        k = len(self.centres)
        return out[:, :k], out[:, k:].reshape(len(x), k, -1)

    def loss(self, nets, x, y, gen):
        logits, offsets = self._heads(nets, x)
        target = torch.cdist(y, self.centres).argmin(dim=1)
        chosen = offsets[torch.arange(len(x)), target]
        offset_mse = ((chosen - (y - self.centres[target])) ** 2).mean()
        return focal_loss(logits, target, self.cfg.focal_gamma) + self.cfg.offset_weight * offset_mse

    def sample(self, x, state, gen):
        logits, offsets = self._heads(self.nets, x)
        b = torch.multinomial(torch.softmax(logits, dim=1), 1, generator=gen).squeeze(1)
        return self.centres[b] + offsets[torch.arange(len(x)), b]
