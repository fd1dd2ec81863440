"""BC-VAE (paper App. D, after D3IL): a state-conditioned CVAE over actions.

Encoder q(z | s, a) = N(μ, σ²), decoder a = p(s, z); loss = MSE(p(s, z), a) + kl_weight · KL(q ‖ N(0, I))
with z drawn by the reparameterisation trick, both terms averaged over the batch and over their
dimensions (torch's "mean" reduction). Latent size 2, KL weight 5.0 (the paper).

A behaviour: ``latent_mode = "episode"`` (the default, the leaderboard's) draws one z ~ N(0, I)
per behaviour when the pool is made and holds it over all its episodes, the paper's notion of a
behaviour (a latent is a strategy). ``"step"`` is D3IL's reading: a fresh z every step, clamped to
±0.5, so a behaviour is a per-step mixture; docs/offline-baselines.md compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gsd_bench.methods.offline import OfflineConfig, OfflineMethod, OfflinePool, mlp, stack

LATENT_MODES = ("episode", "step")


@dataclass(frozen=True, kw_only=True)
class BCVAEConfig(OfflineConfig):
    latent_dim: int = 2
    """Size of the latent z (the paper: 2)."""
    kl_weight: float = 5.0
    """Weight of the KL term (the paper: 5.0)."""
    latent_mode: str = "episode"
    """``episode``: one z per behaviour, held; ``step``: a fresh z each step clamped to ±latent_clamp."""
    latent_clamp: float = 0.5
    """Clamp of the per-step z (D3IL's 0.5); unused in ``episode`` mode."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.latent_mode not in LATENT_MODES:
            raise ValueError(f"latent_mode must be one of {', '.join(LATENT_MODES)}, got {self.latent_mode!r}")
        if not 1 <= self.latent_dim <= 64:
            raise ValueError(f"latent_dim must be in 1..64, got {self.latent_dim}")
        if self.kl_weight < 0 or self.latent_clamp <= 0:
            raise ValueError("kl_weight must be non-negative and latent_clamp positive")


class BCVAE(OfflineMethod):
    """Conditional VAE behaviour cloning; a behaviour is a latent z."""

    Config = BCVAEConfig
    GRAD_STEPS = {"smoke": 200, "quick": 5000, "paper": 20000}

    @property
    def latent_dim(self) -> int:
        return self.cfg.latent_dim

    def build(self, obs_dim: int, act_dim: int) -> nn.ModuleDict:
        h, k = self.cfg.hidden, self.cfg.latent_dim
        return nn.ModuleDict({"encoder": mlp(obs_dim + act_dim, 2 * k, h), "decoder": mlp(obs_dim + k, act_dim, h)})

    def loss(self, nets, x, y, gen):
        mu, log_var = nets["encoder"](torch.cat([x, y], 1)).chunk(2, dim=1)
        log_var = log_var.clamp(-10.0, 10.0)
        z = mu + torch.exp(0.5 * log_var) * torch.randn(mu.shape, generator=gen)
        recon = ((nets["decoder"](torch.cat([x, z], 1)) - y) ** 2).mean()
        kl = 0.5 * (mu ** 2 + log_var.exp() - 1.0 - log_var).mean()
        return recon + self.cfg.kl_weight * kl

    def fit(self, task, demos, *, budget, seed):
        super().fit(task, demos, budget=budget, seed=seed)
        obs, acts = stack(demos)
        with torch.no_grad():
            x = torch.as_tensor((obs - self.obs_mean) / self.obs_std)
            y = torch.as_tensor((acts - self.act_mean) / self.act_std)
            mu, log_var = self.nets["encoder"](torch.cat([x, y], 1)).chunk(2, dim=1)
            log_var = log_var.clamp(-10.0, 10.0)
            kl = 0.5 * (mu ** 2 + log_var.exp() - 1.0 - log_var).sum(1).mean()
        # KL(q ‖ prior) summed over z and averaged over the train demos' steps; ≈ 0 means the
        # posterior collapsed and z is ignored (BC-VAE is then BC).
        self._diagnostics["posterior_kl"] = float(kl)

    def pool_state(self, n, gen, latents):
        """(z, held): the pool's latents, and whether they are held (else a fresh z each step)."""
        if latents is not None:
            return latents, True
        return torch.randn((n, self.cfg.latent_dim), generator=gen), self.cfg.latent_mode == "episode"

    def sample(self, x, state, gen):
        z, held = state
        if not held:
            c = self.cfg.latent_clamp
            z = torch.randn((len(x), self.cfg.latent_dim), generator=gen).clamp(-c, c)
        return self.nets["decoder"](torch.cat([x, z], 1))

    def behaviors_for_latents(self, z: np.ndarray) -> OfflinePool:
        """One behaviour per row of z (latent-space maps); z is held whatever ``latent_mode``."""
        if self.nets is None:
            raise RuntimeError("call fit() or load() before behaviors_for_latents()")
        return OfflinePool(self, len(z), 0, latents=torch.as_tensor(np.asarray(z, dtype=np.float32)))
