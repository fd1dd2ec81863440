"""Implicit behaviour cloning (paper App. D, after D3IL): an energy E(s, a), actions by Langevin MCMC.

Training (InfoNCE): for each demo pair (s, a) draw ``train_negatives`` counter-examples a⁻ — uniform
in the action box, then ``train_langevin_steps`` Langevin steps on E(s, ·) with noise 0.1 and a step
size decaying polynomially (power 2) from 0.0493 to 1e-5, each step's move clipped to 0.1 × half the
box — and minimise the cross-entropy of softmax(−E) over {a} ∪ {a⁻} with the true action as the
target. AdamW, lr 1e-3, weight decay 1e-6.

Inference: ``infer_candidates`` uniform candidates per state, ``infer_langevin_steps`` Langevin
steps at step 0.5 / noise 0.5, ``infer_fine_steps`` more at step 1e-5, then one candidate *sampled*
from softmax(−E) — all behaviours and candidates in one batch, the graph kept only for the gradient
with respect to the actions. That is ~ candidates × (langevin + fine) energy gradients per env step
per behaviour; the quick tier uses a cheaper setting (``QUICK_INFERENCE``, see
docs/offline-baselines.md for what each costs).

Langevin step (D3IL's form): a ← clip_box(a − clip(η (½ ∇ₐE + σ ξ), ±0.1 · half-range)), ξ ~ N(0, I).
The box is the standardised demo actions' range (as D3IL), not the environment's action box.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from gsd_bench.methods.offline import OfflineConfig, OfflineMethod, mlp

QUICK_INFERENCE = {"infer_candidates": 16, "infer_langevin_steps": 5, "infer_fine_steps": 3}
"""What ``infer_* = 0`` resolves to below the paper tier (16 × 8 = 128 vs 64 × 20 = 1280 gradients)."""
PAPER_INFERENCE = {"infer_candidates": 64, "infer_langevin_steps": 10, "infer_fine_steps": 10}


@dataclass(frozen=True, kw_only=True)
class IBCConfig(OfflineConfig):
    weight_decay: float = 1e-6
    """AdamW weight decay (D3IL: 1e-6)."""
    train_negatives: int = 8
    """Counter-examples per demo pair in the InfoNCE loss."""
    train_langevin_steps: int = 40
    """Langevin steps that refine the training counter-examples."""
    train_noise: float = 0.1
    """Langevin noise scale for the training counter-examples."""
    train_step_init: float = 0.0493
    """First Langevin step size of the training schedule."""
    train_step_final: float = 1e-5
    """Last Langevin step size of the training schedule."""
    infer_candidates: int = 0
    """Candidates per state at inference; 0 = by tier (paper 64, else 16)."""
    infer_langevin_steps: int = 0
    """Langevin steps at step 0.5 / noise 0.5; 0 = by tier (paper 10, else 5)."""
    infer_fine_steps: int = 0
    """Further steps at step 1e-5; 0 = by tier (paper 10, else 3)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("train_negatives", "train_langevin_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        for name in ("infer_candidates", "infer_langevin_steps", "infer_fine_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative (0 = by tier), got {getattr(self, name)}")
        if self.train_noise < 0 or self.train_step_init <= 0 or self.train_step_final <= 0:
            raise ValueError("train_noise must be non-negative and the Langevin step sizes positive")


class IBC(OfflineMethod):
    """Implicit BC with an InfoNCE-trained energy and Langevin sampling."""

    Config = IBCConfig
    GRAD_STEPS = {"smoke": 50, "quick": 1000, "paper": 10000}
    validation_no_grad = False  # the counter-examples need ∇ₐE

    def build(self, obs_dim: int, act_dim: int) -> nn.ModuleDict:
        return nn.ModuleDict({"energy": mlp(obs_dim + act_dim, 1, self.cfg.hidden)})

    def prepare(self, x, y, rng):
        self.box_low = torch.as_tensor(y.min(axis=0))
        self.box_high = torch.as_tensor(y.max(axis=0))

    def extra_tensors(self):
        return {"box_low": self.box_low, "box_high": self.box_high}

    def load_extra(self, tensors):
        self.box_low, self.box_high = tensors["box_low"], tensors["box_high"]

    def fit(self, task, demos, *, budget, seed):
        self.tier = budget.tier
        super().fit(task, demos, budget=budget, seed=seed)

    def inference(self) -> dict[str, int]:
        base = PAPER_INFERENCE if getattr(self, "tier", "quick") == "paper" else QUICK_INFERENCE
        return {k: getattr(self.cfg, k) or v for k, v in base.items()}

    def config(self) -> dict:
        return {**super().config(), **self.inference()}

    def _energy(self, nets, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """E for states s (B, d) and candidates a (B, C, k) → (B, C)."""
        b, c, _ = a.shape
        sa = torch.cat([s.unsqueeze(1).expand(b, c, s.shape[1]), a], 2)
        return nets["energy"](sa).squeeze(-1)

    def _uniform(self, shape, gen) -> torch.Tensor:
        u = torch.rand(shape, generator=gen)
        return self.box_low + u * (self.box_high - self.box_low)

    def _langevin(self, nets, s, a, steps: list[float], noise: float, gen) -> torch.Tensor:
        """Langevin refinement of candidates a (B, C, k); returns detached candidates."""
        clip = 0.1 * 0.5 * (self.box_high - self.box_low)
        for eta in steps:
            a = a.detach().requires_grad_(True)
            (grad,) = torch.autograd.grad(self._energy(nets, s, a).sum(), a)
            move = eta * (0.5 * grad + noise * torch.randn(a.shape, generator=gen))
            a = torch.clamp(a - torch.clamp(move, -clip, clip), self.box_low, self.box_high)
        return a.detach()

    def _train_schedule(self) -> list[float]:
        n, hi, lo = self.cfg.train_langevin_steps, self.cfg.train_step_init, self.cfg.train_step_final
        return [(hi - lo) * (1 - t / n) ** 2 + lo for t in range(n)]

    def loss(self, nets, x, y, gen):
        neg = self._uniform((len(x), self.cfg.train_negatives, y.shape[1]), gen)
        neg = self._langevin(nets, x, neg, self._train_schedule(), self.cfg.train_noise, gen)
        cands = torch.cat([y.unsqueeze(1), neg], 1)
        logits = -self._energy(nets, x, cands)
        return F.cross_entropy(logits, torch.zeros(len(x), dtype=torch.long))

    def sample(self, x, state, gen):
        inf = self.inference()
        nets = self.nets
        with torch.enable_grad():
            a = self._uniform((len(x), inf["infer_candidates"], len(self.box_low)), gen)
            a = self._langevin(nets, x, a, [0.5] * inf["infer_langevin_steps"], 0.5, gen)
            a = self._langevin(nets, x, a, [1e-5] * inf["infer_fine_steps"], 0.5, gen)
        probs = torch.softmax(-self._energy(nets, x, a), dim=1)
        pick = torch.multinomial(probs, 1, generator=gen).squeeze(1)
        return a[torch.arange(len(x)), pick]
