"""A member-axis linear layer's kernel, chosen so each member gets exactly its single run's
numbers: one ``baddbmm`` where a probe finds that exact on this CPU at this shape, otherwise P
``F.linear`` calls (see ``gsd_bench.methods.population.ensemble``'s docstring for what was
measured where)."""

from __future__ import annotations

import functools
from typing import Callable, Sequence

import torch
import torch.nn.functional as F


def _per_member_linear(x: torch.Tensor, weights: Sequence[torch.Tensor], bias: torch.Tensor) -> torch.Tensor:
    # unbind, not x[k]: one backward node that stacks the slices' gradients, where P
    # SelectBackward nodes would each zero-fill a full-size gradient
    return torch.stack([F.linear(xk, wk, bk) for xk, wk, bk in zip(x.unbind(0), weights, bias.unbind(0))])


def _probe_grads(linear: Callable, x0, w0, b0, g0) -> list[torch.Tensor]:
    """Output, first-order gradients, and the gradients of a gradient-penalty-style second-order
    loss of ``linear(x, w, b)`` on copies of the given tensors."""
    out: list[torch.Tensor] = []
    for second_order in (False, True):
        x, w, b = (t.clone().requires_grad_() for t in (x0, w0, b0))
        h = torch.tanh(linear(x, w, b))
        loss = (h * g0).sum()
        if second_order:
            (gx,) = torch.autograd.grad(loss, x, create_graph=True)
            out.append(gx.detach())
            loss = gx.pow(2).sum() + loss
        else:
            out.append(h.detach())
        loss.backward()
        out += [x.grad, w.grad, b.grad]
    return out


@functools.lru_cache(maxsize=None)
def batched_linear_is_exact(members: int, rows: int, inp: int, out: int, dtype: torch.dtype, threads: int) -> bool:
    """Whether one ``baddbmm`` gives every member exactly what its own ``F.linear`` gives, on this
    CPU at this shape: output, input/weight/bias gradients, and second-order gradients.

    A GEMM's summation order depends on the shapes, the layouts, the thread count and the CPU's
    kernels — not on the values — so one probe on random data answers for the shape (cached per
    process). Measured: on an AVX-512 Intel machine ``baddbmm`` was exact at the presets' shapes
    except one-output layers and a few rows into few outputs; on an AVX2 AMD machine also not at
    5 → 16, 4 → 100 or 100 → 6. The reference is P single-run ``F.linear`` calls on tensors of
    their own, as in P single runs."""
    if min(members, rows, inp, out) == 0:
        return False
    with torch.inference_mode(False), torch.enable_grad():  # asked from rollouts under no_grad too
        return _probe(members, rows, inp, out, dtype)


def _probe(members: int, rows: int, inp: int, out: int, dtype: torch.dtype) -> bool:
    gen = torch.Generator().manual_seed(0)
    x0, w0, b0, g0 = (torch.randn(*shape, generator=gen, dtype=dtype) for shape in
                      ((members, rows, inp), (members, out, inp), (members, out), (members, rows, out)))
    batched = _probe_grads(lambda x, w, b: torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2)), x0, w0, b0, g0)
    for k in range(members):
        own = _probe_grads(F.linear, x0[k].clone(), w0[k].clone(), b0[k].clone(), g0[k].clone())
        if not all(torch.equal(a[k], c) for a, c in zip(batched, own)):
            return False
    return True


def _exact_here(x: torch.Tensor, out: int) -> bool:
    """``batched_linear_is_exact`` for input x (P, B, inp) into ``out`` features."""
    members, rows, inp = x.shape
    return batched_linear_is_exact(members, rows, inp, out, x.dtype, torch.get_num_threads())


def _linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, exact: bool) -> torch.Tensor:
    """x (P, B, inp) through member k's ``weight[k]`` (out, inp) and ``bias[k]``: one ``baddbmm``,
    or with ``exact`` P ``F.linear`` calls where the probe finds ``baddbmm`` inexact here."""
    if exact and not _exact_here(x, weight.shape[1]):  # see the module docstring
        return _per_member_linear(x, weight.unbind(0), bias)
    return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
