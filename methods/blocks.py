"""Small shared pieces of the online methods: MLPs, seeded sampling, demo tensors.

The paper's building blocks each have their own module: ``ppo`` (policy, GAE, PPO/PPOBC),
``discriminators`` (D, gradient penalty, conditioned data, conditioned distillation),
``decoder`` (q(z|s,a), demo-latent inference) and ``constraints`` (Eq. 2 and its multiplier).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gsd_bench.types import Trajectory

STD_FLOOR = 1e-3
"""Demo-state standard deviations below this count as constant features (see observation_normaliser)."""

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}
_FUNCTIONAL = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}


class MLP(nn.Sequential):
    """``Linear, act, …, Linear`` with the same parameters and state-dict keys as ``nn.Sequential``,
    whose forward calls the ATen ops directly instead of each sub-module's ``__call__``.

    Why by hand: these nets are tiny (≤ 100 units, 256-row minibatches), so module dispatch is a
    visible share of every step (hooks, ``_call_impl``), and the online loop calls them ~100 times
    per iteration. The ops and their order are exactly ``nn.Sequential``'s, so the numbers are too
    (``tests/test_online_blocks.py`` checks it)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self:
            if isinstance(layer, nn.Linear):  # also a spectral-normalised one: .weight applies it
                x = F.linear(x, layer.weight, layer.bias)
            else:
                x = _FUNCTIONAL[type(layer)](x)
        return x


def mlp(inp: int, hidden: Sequence[int], out: int, activation: str = "tanh") -> MLP:
    """A fully connected network ``inp -> hidden... -> out`` (no activation after the last layer)."""
    act = ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inp, width), act()]
        inp = width
    layers.append(nn.Linear(inp, out))
    return MLP(*layers)


def adam(params, lr: float, weight_decay: float = 0.0) -> torch.optim.Optimizer:
    """Adam with the fused CPU kernel where this torch has it (~10% faster PPO steps measured on
    the 64×64 PointMaze nets: many small parameter tensors make the per-tensor loop the cost).

    Weight decay is *decoupled* (AdamW: w ← w − lr·wd·w beside the Adam step; with wd = 0 it is
    exactly Adam). Coupled L2 (torch Adam's ``weight_decay``) adds wd·w to the gradient, which
    Adam then normalises: where the loss gradient is small next to wd·w — PPO's, once the policy
    imitates well — every weight moves towards 0 by ~lr per step. Measured: Table 2's 1e-3 on
    HalfCheetah took the policy's weights to ~1e-37 within 1M steps (a cheetah standing still,
    and 7.5× slower updates from denormal arithmetic)."""
    params = list(params)
    try:
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)


def sample_rows(n: int, k: int, gen: torch.Generator) -> torch.Tensor:
    """k row indices drawn uniformly with replacement from range(n)."""
    return torch.randint(0, n, (k,), generator=gen)


@dataclass(frozen=True)
class DemoTensors:
    """The demonstrations as flat transition tensors (observations already normalised).

    obs:      (M, obs_dim) s_t of every demo transition
    acts:     (M, act_dim) a_t
    demo:     (M,) int64 index of the demonstration each transition belongs to
    num_demos: number of demonstrations
    """

    obs: torch.Tensor
    acts: torch.Tensor
    demo: torch.Tensor
    num_demos: int

    def __post_init__(self) -> None:
        if not (len(self.obs) == len(self.acts) == len(self.demo)) or len(self.obs) == 0:
            raise ValueError(f"demo tensors disagree: obs {tuple(self.obs.shape)}, acts {tuple(self.acts.shape)}, "
                             f"demo {tuple(self.demo.shape)}")
        if self.num_demos < 1:
            raise ValueError("need at least one demonstration")


def demo_tensors(demos: Sequence[Trajectory], shift: np.ndarray, scale: np.ndarray,
                 clip: float | None = None) -> DemoTensors:
    """Stack demo transitions (s_t, a_t), t < T, with ``(s - shift) / scale`` observations."""
    if not demos:
        raise ValueError("online imitation needs at least one demonstration")
    obs = np.concatenate([d.obs[:-1] for d in demos]).astype(np.float32)
    acts = np.concatenate([d.acts for d in demos]).astype(np.float32)
    demo = np.concatenate([np.full(d.horizon, i) for i, d in enumerate(demos)]).astype(np.int64)
    return DemoTensors(
        obs=torch.as_tensor(_clip_np((obs - shift) / scale, clip), dtype=torch.float32),
        acts=torch.as_tensor(acts), demo=torch.as_tensor(demo), num_demos=len(demos),
    )


def _clip_np(x: np.ndarray, clip: float | None) -> np.ndarray:
    return x if clip is None else np.clip(x, -clip, clip)


OBS_NORM_MODES = ("floor", "authors")
AUTHORS_VAR_EPS, AUTHORS_CLIP = 0.1, 10.0


def obs_clip(mode: str) -> float | None:
    """The clip of normalised observations: ±10 in the authors' mode, none otherwise."""
    return AUTHORS_CLIP if mode == "authors" else None


def normalise(obs: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor, clip: float | None) -> torch.Tensor:
    """(s − shift) / scale, clipped to ±clip when given."""
    x = (obs - shift) / scale
    return x if clip is None else torch.clamp(x, -clip, clip)


def observation_normaliser(demos: Sequence[Trajectory], enabled: bool,
                           mode: str = "floor") -> tuple[np.ndarray, np.ndarray]:
    """(shift, scale) from the demos' states when ``enabled`` (Table 2 "Observation norm. (w/
    demos.)"), else the identity.

    A feature the demos (almost) never vary (std < ``STD_FLOOR``, e.g. the other car's heading in
    DriveLaneshift) is only centred, not divided: dividing by its ~0 std would turn the learner's
    first off-demo deviation into an input of size 1e6 and saturate the first layer."""
    obs_dim = demos[0].obs.shape[1]
    if not enabled:
        return np.zeros(obs_dim, np.float32), np.ones(obs_dim, np.float32)
    states = np.concatenate([d.obs for d in demos]).astype(np.float64)
    if mode == "authors":  # their (x − mean) / √(var + 0.1): near-constant features are barely scaled
        return states.mean(axis=0).astype(np.float32), np.sqrt(states.var(axis=0) + AUTHORS_VAR_EPS).astype(np.float32)
    std = states.std(axis=0)
    return states.mean(axis=0).astype(np.float32), np.where(std < STD_FLOOR, 1.0, std).astype(np.float32)
