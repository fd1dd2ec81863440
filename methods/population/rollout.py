"""One iteration's samples with a member axis: the rollout buffer, the batch the hooks see, and
collecting a rollout of every member's copies in one pass (``ppo.Rollout`` / ``collect_rollout``
and ``online.PolicyBatch`` with a leading member axis)."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import torch

from gsd_bench.methods.blocks import normalise
from gsd_bench.methods.population.envs import MemberEnvs
from gsd_bench.methods.population.optim import MemberRandom


@dataclasses.dataclass
class MemberRollout:
    """``ppo.Rollout`` with a member axis: obs (T+1, P, N, obs_dim), z (P, N, latent_dim),
    raw and acts (T, P, N, act_dim)."""

    obs: torch.Tensor
    z: torch.Tensor
    raw: torch.Tensor
    acts: torch.Tensor

    @classmethod
    def empty(cls, horizon: int, members: int, num_envs: int, obs_dim: int, act_dim: int, latent_dim: int,
              device: torch.device) -> "MemberRollout":
        def zeros(*shape: int) -> torch.Tensor:
            return torch.zeros(*shape, device=device)

        return cls(obs=zeros(horizon + 1, members, num_envs, obs_dim), z=zeros(members, num_envs, latent_dim),
                   raw=zeros(horizon, members, num_envs, act_dim), acts=zeros(horizon, members, num_envs, act_dim))

    @property
    def horizon(self) -> int:
        return self.raw.shape[0]

    @property
    def members(self) -> int:
        return self.raw.shape[1]

    @property
    def num_envs(self) -> int:
        return self.raw.shape[2]

    def members_first(self, t: torch.Tensor) -> torch.Tensor:
        """(T, P, N, d) → (P, T·N, d), each member's rows time-major as a single run's."""
        return t.transpose(0, 1).reshape(self.members, t.shape[0] * t.shape[2], t.shape[3])


@dataclasses.dataclass(frozen=True)
class MemberBatch:
    """``online.PolicyBatch`` with a member axis: one iteration's samples, (P, M, …) with each
    member's M = T · N rows time-major; demo_latents (P, num_demos, latent_dim)."""

    sa: torch.Tensor
    z: torch.Tensor
    x: torch.Tensor
    raw: torch.Tensor
    next_obs: torch.Tensor
    demo_latents: torch.Tensor
    progress: float


@torch.no_grad()
def collect_rollout(env: MemberEnvs, policy, buf: MemberRollout, *, seeds: Sequence[int], shift: torch.Tensor,
                    scale: torch.Tensor, low: torch.Tensor, high: torch.Tensor, rng: MemberRandom,
                    clip: float | None, noise_at_once: bool = False) -> None:
    """``ppo.collect_rollout`` for every member at once (one policy forward per step).

    ``noise_at_once``: draw each member's action noise for the whole horizon in one call (P
    generator calls per rollout instead of P per step, for a device where each call is a kernel
    launch). Each member's noise still comes from its own stream, but a stream cut into T draws
    of (N, d) is not the same numbers as one draw of (T, N, d) (CPU: only some sizes agree), so
    the CPU keeps the single run's per-step draws."""
    P, N = buf.members, buf.num_envs
    device = buf.obs.device

    def observe(obs: np.ndarray) -> torch.Tensor:
        return normalise(torch.as_tensor(obs, dtype=torch.float32).to(device).view(P, N, -1), shift, scale, clip)

    buf.obs[0] = observe(env.reset(seeds))
    std = torch.exp(policy.log_std).unsqueeze(1)
    act_dim = buf.raw.shape[-1]
    noise = rng.randn(buf.horizon, N, act_dim) if noise_at_once else None  # (P, T, N, act_dim)
    for t in range(buf.horizon):
        mean = policy.mean(torch.cat([buf.obs[t], buf.z], dim=-1))
        raw = mean + std * (noise[:, t] if noise is not None else rng.randn(N, act_dim))
        act = torch.clamp(raw, low, high)
        buf.raw[t], buf.acts[t] = raw, act
        buf.obs[t + 1] = observe(env.step(act.reshape(P * N, act_dim).cpu().numpy()))
