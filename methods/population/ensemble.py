"""Building blocks with a member axis: P networks of one shape as one set of stacked tensors.

Every ensembled module mirrors one single-run module of ``gsd_bench.methods`` — same parameter
names, each with a leading member dimension P — and is made from P already-built single-run
modules (``ensemble_of``), so member k starts from exactly the weights a single run with member
k's seed starts from, and ``member_state(k)`` is a state dict the single-run module loads.
Inputs and outputs carry the member axis first: (P, B, …).

Why the numbers match a single run bit for bit (measured on this torch, CPU; tests/test_population.py):

- a linear layer with ≥ 2 outputs is ``torch.baddbmm`` over the member axis, which on CPU runs
  member k's product as the same BLAS call as ``F.linear`` on member k's rows, forward and backward;
- a linear layer with one output (value heads, discriminators) is *not*: ``F.linear`` there is a
  matrix-vector product whose summation order ``baddbmm`` does not reproduce (differences of
  ~1e-7), so with ``exact=True`` (the CPU default) it is P ``F.linear`` calls on ``unbind`` views;
- reductions run along the contiguous last dimension, per member (``mean(-1)``, ``norm(dim=-1)``),
  the same kernel as a single run's reduction over its rows;
- ``sigmoid`` and ``softplus`` go through ``elementwise`` (their vectorised and scalar CPU kernels
  round differently, and batching moves a member's scalar tail into the vectorised body), and the
  optimiser steps each member's slice as its own tensor (``optim.MemberAdam``, same reason);
- per-member constants are float32 tensors made from the double a single run computes in Python
  (``1 - λ_I`` is computed in double, then cast), because ``x * c`` casts c to float32 first.

With ``exact=False`` (the default off the CPU) every linear layer is one ``baddbmm``.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize

from gsd_bench.methods.blocks import MLP
from gsd_bench.methods.constraints import LagrangeMultiplier
from gsd_bench.methods.decoder import LOG_STD_MAX, LOG_STD_MIN, GaussianDecoder, gaussian_log_prob
from gsd_bench.methods.discriminators import ConditionedDistillation, Discriminator
from gsd_bench.methods.population.elementwise import sigmoid
from gsd_bench.methods.ppo import GaussianPolicy

_ACTIVATIONS: dict[type[nn.Module], Callable[[torch.Tensor], torch.Tensor]] = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}


class UnsupportedModule(TypeError):
    """A single-run module the population has no ensembled twin for (e.g. a spectral-normalised
    decoder): the method cannot be trained as a population."""


def _stack(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
    return torch.stack([t.detach() for t in tensors]).clone()


class Ensemble(nn.Module):
    """Base: a module whose every parameter and persistent buffer has the member axis first."""

    @property
    def members(self) -> int:
        return next(iter(self.state_dict().values())).shape[0]

    def member_state(self, k: int) -> dict[str, torch.Tensor]:
        """Member k's state dict, keyed as the single-run module's (CPU copies)."""
        return {name: t[k].detach().cpu().clone() for name, t in self.state_dict().items()}

    def load_members(self, modules: Sequence[nn.Module]) -> None:
        """Stack the single-run modules' state dicts into this one (same keys)."""
        states = [m.state_dict() for m in modules]
        mine = self.state_dict()
        if set(states[0]) != set(mine):
            raise UnsupportedModule(f"{type(self).__name__}: state keys {sorted(states[0])} != {sorted(mine)}")
        with torch.no_grad():
            for name, t in mine.items():
                t.copy_(_stack([s[name] for s in states]).to(t.device))


class EnsembleLinear(Ensemble):
    """P ``nn.Linear(inp, out)``: weight (P, out, inp), bias (P, out); x (P, B, inp) → (P, B, out)."""

    def __init__(self, members: int, inp: int, out: int, *, exact: bool = True) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(members, out, inp))
        self.bias = nn.Parameter(torch.zeros(members, out))
        self.exact = exact

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.exact and self.weight.shape[1] == 1:  # see the module docstring
            # unbind, not x[k]: one backward node that stacks the slices' gradients, where P
            # SelectBackward nodes would each zero-fill a full-size gradient
            return torch.stack([F.linear(xk, wk, bk) for xk, wk, bk in
                                zip(x.unbind(0), self.weight.unbind(0), self.bias.unbind(0))])
        return torch.baddbmm(self.bias.unsqueeze(1), x, self.weight.transpose(1, 2))


def _linear_of(layers: Sequence[nn.Module], exact: bool) -> EnsembleLinear:
    first = layers[0]
    if not isinstance(first, nn.Linear) or any(parametrize.is_parametrized(m) for m in layers):
        raise UnsupportedModule(f"cannot ensemble {type(first).__name__} (parametrised layers, e.g. spectral "
                                "norm, have no batched twin)")
    lin = EnsembleLinear(len(layers), first.in_features, first.out_features, exact=exact)
    lin.load_members(layers)
    return lin


class EnsembleMLP(Ensemble):
    """P ``blocks.MLP``s of one shape (``Linear, act, …``), with the same state-dict keys; like
    ``blocks.MLP`` its forward calls the layers' ``forward`` directly (no module dispatch)."""

    def __init__(self, mlps: Sequence[MLP], *, exact: bool = True) -> None:
        super().__init__()
        self._order: list[tuple[str, Callable | None]] = []
        for i, layer in enumerate(mlps[0]):
            if isinstance(layer, nn.Linear):
                self.add_module(str(i), _linear_of([m[i] for m in mlps], exact))
                self._order.append((str(i), None))
            elif type(layer) in _ACTIVATIONS:
                self._order.append(("", _ACTIVATIONS[type(layer)]))
            else:
                raise UnsupportedModule(f"cannot ensemble an MLP layer of type {type(layer).__name__}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for name, act in self._order:
            x = act(x) if act is not None else self._modules[name].forward(x)
        return x


class EnsembleGaussianPolicy(Ensemble):
    """P ``ppo.GaussianPolicy``s: tanh-squashed mean, state-independent log-std (P, act_dim)."""

    def __init__(self, policies: Sequence[GaussianPolicy], *, exact: bool = True) -> None:
        super().__init__()
        self.body = EnsembleMLP([p.body for p in policies], exact=exact)
        self.log_std = nn.Parameter(_stack([p.log_std for p in policies]))
        self.register_buffer("action_center", _stack([p.action_center for p in policies]))
        self.register_buffer("action_half", _stack([p.action_half for p in policies]))

    def mean(self, x: torch.Tensor) -> torch.Tensor:
        return self.action_center.unsqueeze(1) + self.action_half.unsqueeze(1) * torch.tanh(self.body.forward(x))

    def log_prob(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """(P, B): log-density of the Gaussian around the squashed mean, summed over action dims."""
        z = (a - self.mean(x)) * torch.exp(-self.log_std).unsqueeze(1)
        return (-0.5 * z.pow(2) - self.log_std.unsqueeze(1) - 0.5 * math.log(2 * math.pi)).sum(-1)

    def entropy(self) -> torch.Tensor:
        """(P,)."""
        return (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum(-1)


class EnsembleDiscriminator(Ensemble):
    """P ``discriminators.Discriminator``s: logit (P, B) of x (P, B, inp)."""

    def __init__(self, discs: Sequence[Discriminator], *, exact: bool = True) -> None:
        super().__init__()
        self.net = EnsembleMLP([d.net for d in discs], exact=exact)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net.forward(x).squeeze(-1)


class EnsembleConditionedDistillation(Ensemble):
    """P ``ConditionedDistillation``s: D = σ(λ_S [f + g] + b), λ_S per member."""

    def __init__(self, discs: Sequence[ConditionedDistillation], *, exact: bool = True) -> None:
        super().__init__()
        if len({d.sa_dim for d in discs}) != 1:
            raise UnsupportedModule("members' discriminators disagree on sa_dim")
        self.sa_dim = discs[0].sa_dim
        self.f_net = EnsembleMLP([d.f_net for d in discs], exact=exact)
        self.g_net = EnsembleMLP([d.g_net for d in discs], exact=exact)
        self.bias = nn.Parameter(_stack([d.bias for d in discs]))
        # a Python float in the single run: float32(λ_S) per member, not saved (it is config)
        self.register_buffer("lambda_s", torch.tensor([d.lambda_s for d in discs], dtype=torch.float32).unsqueeze(1),
                             persistent=False)

    def task_relevance(self, sa: torch.Tensor) -> torch.Tensor:
        return sigmoid(self.f_net.forward(sa[..., : self.sa_dim])).squeeze(-1)

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        return sigmoid(self.g_net.forward(x)).squeeze(-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lambda_s * (self.task_relevance(x) + self.residual(x)) + self.bias.unsqueeze(1)


class EnsembleDecoder(Ensemble):
    """P unconstrained ``GaussianDecoder``s q(z | s, a) (the Lipschitz ones are not supported)."""

    def __init__(self, decoders: Sequence[GaussianDecoder], *, exact: bool = True) -> None:
        super().__init__()
        if any(d.input_scale != 1.0 for d in decoders):
            raise UnsupportedModule("a λ_C-Lipschitz (spectral-normalised) decoder has no batched twin")
        self.body = EnsembleMLP([d.body for d in decoders], exact=exact)
        self.mean_head = _linear_of([d.mean_head for d in decoders], exact)
        self.log_std_head = _linear_of([d.log_std_head for d in decoders], exact)

    def forward(self, sa: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body.forward(sa)  # the single run's ``sa * 1.0`` is the identity, bit for bit
        return self.mean_head.forward(h), torch.clamp(self.log_std_head.forward(h), LOG_STD_MIN, LOG_STD_MAX)

    def log_prob(self, z: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        mu, log_std = self(sa)
        return gaussian_log_prob(z, mu, log_std)


class EnsembleMultiplier(Ensemble):
    """P ``LagrangeMultiplier``s λ = exp(log λ) (P,), each with its own optional upper bound."""

    def __init__(self, multipliers: Sequence[LagrangeMultiplier]) -> None:
        super().__init__()
        self.log_value = nn.Parameter(_stack([m.log_value for m in multipliers]))
        log_max = [math.inf if m.log_max is None else m.log_max for m in multipliers]
        self.register_buffer("log_max", torch.tensor(log_max, dtype=torch.float32), persistent=False)
        self.bounded = any(m.log_max is not None for m in multipliers)

    @property
    def value(self) -> torch.Tensor:
        return torch.exp(self.log_value)


def ensemble_of(modules: Sequence[nn.Module], *, exact: bool = True) -> Ensemble:
    """The ensembled twin of P single-run modules of one type (``UnsupportedModule`` if none)."""
    kinds = {type(m) for m in modules}
    if len(kinds) != 1:
        raise UnsupportedModule(f"members' modules differ in type: {sorted(k.__name__ for k in kinds)}")
    kind = kinds.pop()
    if kind is GaussianPolicy:
        return EnsembleGaussianPolicy(modules, exact=exact)
    if kind is MLP:
        return EnsembleMLP(modules, exact=exact)
    if kind is Discriminator:
        return EnsembleDiscriminator(modules, exact=exact)
    if kind is ConditionedDistillation:
        return EnsembleConditionedDistillation(modules, exact=exact)
    if kind is GaussianDecoder:
        return EnsembleDecoder(modules, exact=exact)
    if kind is LagrangeMultiplier:
        return EnsembleMultiplier(modules)
    raise UnsupportedModule(f"no ensembled twin of {kind.__name__}")
