"""The online methods' objectives over member-batched tensors: each function here is its
single-run namesake in ``ppo``, ``discriminators``, ``decoder`` or ``constraints`` with a leading
member axis P on every sample tensor and every loss a (P,) vector.

Members never mix: every reduction is over a member's own rows (``dim=-1`` / ``dim=1``), every
random draw is made from the member's own generator (``MemberRandom``), and a step minimises the
*sum* of the members' losses, whose gradient with respect to member k's parameters is exactly
member k's own loss gradient (∂Σ/∂L_k = 1). Per-member constants (``MemberValues``) are (P, 1)
float32 tensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from gsd_bench.methods.blocks import DemoTensors
from gsd_bench.methods.constraints import TransitionPairs, constraint_term, relevance_delta
from gsd_bench.methods.decoder import gaussian_log_prob
from gsd_bench.methods.population.elementwise import softplus
from gsd_bench.methods.population.ensemble import (EnsembleConditionedDistillation, EnsembleDecoder,
                                                   EnsembleGaussianPolicy, EnsembleMultiplier)
from gsd_bench.methods.population.optim import MemberAdam, MemberRandom, clip_grad_norm_members


_OFFSETS: dict[tuple[int, int, str], torch.Tensor] = {}


def take(data: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Member k's rows ``idx[k]`` of ``data[k]``: (P, M, …) and (P, k) → (P, k, …) (one
    ``index_select`` on the flattened rows: a third of advanced indexing's time)."""
    members, rows = data.shape[0], data.shape[1]
    key = (members, rows, str(data.device))
    offset = _OFFSETS.get(key)
    if offset is None:
        offset = _OFFSETS[key] = (torch.arange(members, device=data.device) * rows).unsqueeze(1)
    flat = data.reshape(members * rows, *data.shape[2:])
    return flat.index_select(0, (idx + offset).view(-1)).view(members, idx.shape[1], *data.shape[2:])


def column(values: Sequence[float], device: torch.device | str = "cpu") -> torch.Tensor:
    """(P, 1) float32 from per-member doubles (cast once, as ``tensor * python_float`` casts)."""
    return torch.tensor([float(v) for v in values], dtype=torch.float32, device=device).unsqueeze(1)


@dataclass(frozen=True)
class Sampled:
    """A minibatch drawn per member: (P, B, …) each."""

    real: torch.Tensor
    fake: torch.Tensor


# ------------------------------------------------------------------------------ decoder (q)
def product_of_gaussians(mu: torch.Tensor, log_std: torch.Tensor, group: torch.Tensor,
                         num_groups: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``decoder.product_of_gaussians`` per member: (P, M, d) rows pooled by ``group`` (M,).

    Flattened to P · num_groups groups so that every group accumulates its rows with the single
    run's ``index_add_`` (dim 0, rows in order). Off the CPU, ``index_add_`` adds floats with
    atomics in no fixed order (not reproducible run to run), so there the groups are summed by a
    product with their one-hot matrix instead: the same sums, in a fixed order."""
    members, rows, d = mu.shape
    prec = torch.exp(-2 * log_std)
    if mu.device.type != "cpu":
        return _pooled(prec, mu * prec, group, num_groups)
    offset = (torch.arange(members, device=mu.device) * num_groups).unsqueeze(1)
    flat = (group.unsqueeze(0) + offset).reshape(-1)
    prec_t, weighted_t = prec.reshape(members * rows, d), (mu * prec).reshape(members * rows, d)
    precision = torch.zeros(members * num_groups, d, device=mu.device).index_add_(0, flat, prec_t)
    weighted = torch.zeros(members * num_groups, d, device=mu.device).index_add_(0, flat, weighted_t)
    return (weighted / precision).view(members, num_groups, d), (1.0 / precision).view(members, num_groups, d)


def _pooled(prec: torch.Tensor, weighted: torch.Tensor, group: torch.Tensor,
            num_groups: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``product_of_gaussians``' pooling as one matrix product per member (the path off the CPU)."""
    onehot = torch.zeros(num_groups, group.shape[0], dtype=prec.dtype, device=prec.device)
    onehot[group, torch.arange(group.shape[0], device=prec.device)] = 1.0
    precision, summed = onehot @ prec, onehot @ weighted
    return summed / precision, 1.0 / precision


@torch.no_grad()
def infer_demo_latents(decoder: EnsembleDecoder, demo: DemoTensors, members: int) -> torch.Tensor:
    """z^ξ per member and demonstration, (P, num_demos, latent_dim)."""
    sa = torch.cat([demo.obs, demo.acts], dim=-1)
    mu, log_std = decoder(sa.unsqueeze(0).expand(members, -1, -1))
    return product_of_gaussians(mu, log_std, demo.demo, demo.num_demos)[0]


def decoder_step(decoder: EnsembleDecoder, opt: MemberAdam, sa: torch.Tensor, z: torch.Tensor, *, batch: int,
                 rng: MemberRandom, grad_clip: torch.Tensor, clipped: torch.Tensor | None) -> dict[str, list[float]]:
    """One step of maximising E_π[log q(z^π | s, a)] per member (``decoder.decoder_step``)."""
    i = rng.sample_rows(sa.shape[1], batch)
    log_q = decoder.log_prob(take(z, i), take(sa, i)).mean(-1)
    opt.zero_grad()
    (-log_q).sum().backward()
    if clipped is not None:
        clip_grad_norm_members(list(decoder.parameters()), grad_clip, clipped)
    opt.step()
    return {"losses/decoder_log_q": log_q.detach()}


# ---------------------------------------------------------------------------- constraint (GSD)
def multiplier_step(multiplier: EnsembleMultiplier, opt: MemberAdam, term: torch.Tensor) -> torch.Tensor:
    """Gradient descent of J^E on each member's λ (``constraints.multiplier_step``); returns λ (P,)."""
    loss = multiplier.value * term.detach().mean(-1)
    opt.zero_grad()
    loss.sum().backward()
    opt.step()
    if multiplier.bounded:
        with torch.no_grad():
            multiplier.log_value.clamp_(max=multiplier.log_max)
    return multiplier.value.detach()


def constrained_decoder_step(decoder: EnsembleDecoder, opt: MemberAdam, multiplier: EnsembleMultiplier,
                             lambda_opt: MemberAdam, pairs: TransitionPairs, *, lambda_c: torch.Tensor,
                             slack: torch.Tensor, batch: int, rng: MemberRandom, grad_clip: torch.Tensor,
                             clipped: torch.Tensor | None, form: str, lambda_update: str,
                             violation_rest: torch.Tensor) -> dict[str, list[float]]:
    """``constraints.constrained_decoder_step`` per member (λ_C, ε, τ per member: (P, 1);
    ``violation_rest`` is 1 − τ)."""
    i = rng.sample_rows(pairs.sa.shape[1], batch)
    mu, log_std = decoder(take(pairs.sa, i))
    mu_next, _ = decoder(take(pairs.sa_next, i))
    log_q = gaussian_log_prob(take(pairs.z, i), mu, log_std)
    delta = relevance_delta(take(pairs.f, i), take(pairs.f_next, i), take(pairs.pair_distance, i),
                            torch.linalg.vector_norm(mu - mu_next, dim=-1), lambda_c, form)
    term = constraint_term(delta, slack)
    objective = (log_q + multiplier.value.detach().unsqueeze(1) * term).mean(-1)
    opt.zero_grad()
    (-objective).sum().backward()
    if clipped is not None:
        clip_grad_norm_members(list(decoder.parameters()), grad_clip, clipped)
    opt.step()
    if lambda_update == "slack":
        lam = multiplier_step(multiplier, lambda_opt, term)
    elif lambda_update == "mean":
        lam = multiplier_step(multiplier, lambda_opt, delta)
    else:
        lam = multiplier_step(multiplier, lambda_opt, (delta.detach() >= 0).float() - violation_rest)
    delta = delta.detach()
    return {"losses/decoder_log_q": log_q.detach().mean(-1), "charts/constraint_delta": delta.mean(-1),
            "charts/constraint_violation": (delta < 0).float().mean(-1), "charts/lambda": lam}


# --------------------------------------------------------------------------- discriminators
def bce_loss(real_logit: torch.Tensor, fake_logit: torch.Tensor) -> torch.Tensor:
    return softplus(-real_logit).mean(-1) + softplus(fake_logit).mean(-1)


def gradient_penalty(disc, real: torch.Tensor, fake: torch.Tensor, rng: MemberRandom) -> torch.Tensor:
    """Per member E[(‖∇_x logit(x̂)‖ − 1)²] (``discriminators.gradient_penalty``), (P,)."""
    u = rng.rand(real.shape[1], 1)
    x = (u * real + (1 - u) * fake).detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(disc(x).sum(), x, create_graph=True)
    return (grad.norm(dim=-1) - 1).pow(2).mean(-1)


def adversarial_step(disc, opt: MemberAdam, real: torch.Tensor, fake: torch.Tensor, *, gp_weight: torch.Tensor,
                     rng: MemberRandom, penalty: torch.Tensor | None = None) -> dict[str, list[float]]:
    """One step on BCE + gp_weight · gradient penalty (+ ``penalty``), per member."""
    real_logit, fake_logit = disc(real), disc(fake)
    loss = bce_loss(real_logit, fake_logit) + gp_weight.squeeze(1) * gradient_penalty(disc, real, fake, rng)
    if penalty is not None:
        loss = loss + penalty
    opt.zero_grad()
    loss.sum().backward()
    opt.step()
    with torch.no_grad():
        acc = 0.5 * ((real_logit > 0).float().mean(-1) + (fake_logit < 0).float().mean(-1))
    return {"losses/discriminator": loss.detach(), "charts/discriminator_accuracy": acc}


def expert_and_policy_samples(demo: DemoTensors, policy_sa: torch.Tensor, batch: int,
                              rng: MemberRandom) -> Sampled:
    e = rng.sample_rows(len(demo.obs), batch)
    p = rng.sample_rows(policy_sa.shape[1], batch)
    return Sampled(real=torch.cat([demo.obs[e], demo.acts[e]], dim=-1), fake=take(policy_sa, p))


def conditioned_samples(demo: DemoTensors, demo_latents: torch.Tensor, policy_saz: torch.Tensor, batch: int,
                        rng: MemberRandom) -> Sampled:
    """``discriminators.conditioned_samples`` per member (demo latents (P, num_demos, d))."""
    p = rng.sample_rows(policy_saz.shape[1], batch)
    fakes = [take(policy_saz, p)]
    if demo.num_demos >= 2:
        e = rng.sample_rows(len(demo.obs), batch)
        wrong = (demo.demo[e] + rng.randint(1, demo.num_demos, (batch,))) % demo.num_demos
        fakes.append(torch.cat([demo.obs[e], demo.acts[e], take(demo_latents, wrong)], dim=-1))
    fake = torch.cat(fakes, dim=1)
    r = rng.sample_rows(len(demo.obs), fake.shape[1])
    real = torch.cat([demo.obs[r], demo.acts[r], take(demo_latents, demo.demo[r])], dim=-1)
    return Sampled(real=real, fake=fake)


def distillation_penalty(disc: EnsembleConditionedDistillation, expert_saz: torch.Tensor, policy_saz: torch.Tensor,
                         weight: torch.Tensor) -> torch.Tensor:
    return weight.squeeze(1) * (disc.residual(expert_saz).pow(2).mean(-1) + disc.residual(policy_saz).pow(2).mean(-1))


# ------------------------------------------------------------------------------------ PPO
def gae(rewards: torch.Tensor, values: torch.Tensor, gamma: torch.Tensor,
        gamma_lam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``ppo.gae`` (last step terminal) over (T, P, N); ``gamma`` and ``gamma_lam`` = γ·λ (P, 1)."""
    adv = torch.empty_like(rewards)
    next_value = torch.zeros_like(rewards[0])
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * next_value - values[t]
        running = delta + gamma_lam * running
        adv[t] = running
        next_value = values[t]
    return adv, adv + values


@dataclass(frozen=True)
class PPOValues:
    """Per-member PPO constants, (P, 1) float32 (from the doubles a single run computes)."""

    clip_low: torch.Tensor
    clip_high: torch.Tensor
    clip: torch.Tensor
    value_coef: torch.Tensor
    entropy_coef: torch.Tensor
    max_grad_norm: torch.Tensor


def ppo_update(policy: EnsembleGaussianPolicy, value, opt: MemberAdam, params: Sequence[torch.Tensor], *,
               x: torch.Tensor, raw: torch.Tensor, advantages: torch.Tensor, returns: torch.Tensor, c: PPOValues,
               epochs: int, minibatch_size: int, rng: MemberRandom,
               bc: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None, rl_weight: torch.Tensor,
               rl_is_one: Sequence[bool]) -> dict[str, list[float]]:
    """``ppo.ppo_update`` per member over (P, M, …) samples.

    ``params``: the stacked parameters in the single run's clipping order; ``bc`` = (demo inputs
    (P, D, …), demo actions (D, act_dim), weight (P, 1)) or None (no member uses PPOBC);
    ``rl_weight`` (P, 1) with ``rl_is_one[k]`` where member k's single run takes its rl_weight == 1
    branch."""
    with torch.no_grad():
        old_logp = policy.log_prob(x, raw)
    adv = (advantages - advantages.mean(-1, keepdim=True)) / (advantages.std(-1, keepdim=True) + 1e-8)
    n, mb = x.shape[1], min(minibatch_size, x.shape[1])
    members = x.shape[0]
    no_bc = torch.zeros(members, device=x.device)
    vc, ec, rlw = c.value_coef.squeeze(1), c.entropy_coef.squeeze(1), rl_weight.squeeze(1)
    all_one, none_one = all(rl_is_one), not any(rl_is_one)
    one_mask = torch.tensor(list(rl_is_one), device=x.device)
    stats: list[torch.Tensor] = []
    for _ in range(epochs):
        perm = rng.randperm(n)
        for start in range(0, n - mb + 1, mb):
            idx = perm[:, start:start + mb]
            x_mb, adv_mb = take(x, idx), take(adv, idx)
            if bc is not None:
                j = rng.sample_rows(bc[0].shape[1], min(mb, bc[0].shape[1]))
                logp_all = policy.log_prob(torch.cat([x_mb, take(bc[0], j)], dim=1),
                                           torch.cat([take(raw, idx), bc[1][j]], dim=1))
                logp, bc_loss = logp_all[:, :mb], -logp_all[:, mb:].mean(-1)
            else:
                logp, bc_loss = policy.log_prob(x_mb, take(raw, idx)), no_bc
            old = take(old_logp, idx)
            ratio = torch.exp(logp - old)
            surrogate = torch.min(ratio * adv_mb, torch.clamp(ratio, c.clip_low, c.clip_high) * adv_mb)
            pg_loss = -surrogate.mean(-1)
            v_loss = (value(x_mb).squeeze(-1) - take(returns, idx)).pow(2).mean(-1)
            entropy = policy.entropy()
            if all_one or not none_one:
                loss_one = pg_loss + vc * v_loss - ec * entropy
            if none_one or not all_one:
                loss_mix = rlw * (pg_loss - ec * entropy) + vc * v_loss
            loss = loss_one if all_one else (loss_mix if none_one else torch.where(one_mask, loss_one, loss_mix))
            if bc is not None:
                loss = loss + bc[2].squeeze(1) * bc_loss
            opt.zero_grad()
            loss.sum().backward()
            clip_grad_norm_members(params, c.max_grad_norm.squeeze(1))
            opt.step()
            with torch.no_grad():
                stats.append(torch.stack([pg_loss, v_loss, bc_loss, (old - logp).mean(-1),
                                          ((ratio - 1).abs() > c.clip).float().mean(-1)], dim=-1))
    means = torch.stack(stats).mean(0) if stats else torch.zeros(members, 5, device=x.device)
    std = torch.exp(policy.log_std.detach()).mean(-1)
    keys = ("losses/policy", "losses/value", "losses/bc", "charts/approx_kl", "charts/clip_fraction")
    out = {k: means[:, i].tolist() for i, k in enumerate(keys)}
    out["charts/policy_std"] = std.tolist()
    return out


def bc_warmstart(policy: EnsembleGaussianPolicy, x: torch.Tensor, acts: torch.Tensor, *, steps: int,
                 lrs: Sequence[float], minibatch: int, rng: MemberRandom, loss: str = "mse") -> list[float]:
    """``ppo.bc_warmstart`` per member: x (P, D, …), acts (D, act_dim) shared; returns the MSEs."""
    nll = loss == "nll"
    params = list(policy.body.parameters()) + ([policy.log_std] if nll else [])
    opt = MemberAdam([(params, list(lrs), [0.0] * len(lrs))], x.shape[0])  # ppo.bc_warmstart's adam(params, lr)
    mse = torch.zeros(x.shape[0], device=x.device)
    mb = min(minibatch, x.shape[1])
    for _ in range(steps):
        j = rng.sample_rows(x.shape[1], mb)
        xj = take(x, j)
        err = (policy.mean(xj) - acts[j]).pow(2)
        mse = err.reshape(err.shape[0], -1).mean(-1)
        objective = -policy.log_prob(xj, acts[j]).mean(-1) if nll else mse
        opt.zero_grad()
        objective.sum().backward()
        opt.step()
    return mse.detach().tolist()
