"""Sigmoid and softplus over member-batched tensors with each member's elements computed as its
single run computes them.

Why these two: ATen's CPU elementwise loops run the vectorised (SLEEF) kernel on blocks of 2 ×
the vector width and the scalar (libm) kernel on the remaining tail, and for ``sigmoid``,
``softplus`` and their backward functions the two kernels disagree in the last bit on a few
percent of inputs (measured; ``tanh``, ``exp``, ``log``, ``relu`` and plain arithmetic agree bit for
bit). On a (P, n) tensor that TensorIterator flattens to one loop, member k's last n mod 32
elements are vectorised where its single run's were the scalar tail. Writing the result into a
view of a (P, n + 1) buffer keeps TensorIterator from merging the member axis into the element
axis, so it runs one inner loop of n elements per member — the single run's loop — in one call.
Differentiable to second order (the gradient penalty differentiates D's input gradient), with
the backward formulas of torch's ``derivatives.yaml``. Off the CPU (no bit-exactness claimed)
these are the plain ops.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

_aten = torch.ops.aten


def _per_member(op, *args, out_name: str = "out", **kwargs) -> torch.Tensor:
    """``op(*args, **{out_name: view})`` with one inner loop per member (see the module docstring)."""
    x = args[0]
    members = x.shape[0]
    n = x.numel() // max(members, 1)
    out = torch.empty(members, n + 1, dtype=x.dtype, device=x.device)[:, :n]
    op(*(a.reshape(members, n) if torch.is_tensor(a) else a for a in args), **kwargs, **{out_name: out})
    return out.view(x.shape)


class _Sigmoid(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x):
        y = _per_member(_aten.sigmoid.out, x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad):
        (y,) = ctx.saved_tensors
        return _SigmoidBackward.apply(grad, y)


class _SigmoidBackward(torch.autograd.Function):
    """sigmoid_backward(grad_output, output), differentiable as derivatives.yaml says."""

    @staticmethod
    def forward(ctx, grad_output, output):
        ctx.save_for_backward(grad_output, output)
        return _per_member(_aten.sigmoid_backward.grad_input, grad_output, output, out_name="grad_input")

    @staticmethod
    def backward(ctx, grad):
        grad_output, output = ctx.saved_tensors
        d_grad_output = _SigmoidBackward.apply(grad, output) if ctx.needs_input_grad[0] else None
        d_output = grad * grad_output * (-2 * output + 1) if ctx.needs_input_grad[1] else None
        return d_grad_output, d_output


class _Softplus(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x):
        ctx.save_for_backward(x)
        return _per_member(_aten.softplus.out, x, 1, 20)

    @staticmethod
    def backward(ctx, grad):
        (x,) = ctx.saved_tensors
        if torch.is_grad_enabled():
            raise NotImplementedError("member-wise softplus is differentiable once (create_graph is not supported)")
        return _per_member(_aten.softplus_backward.grad_input, grad, x, 1, 20, out_name="grad_input")


BLOCK = 32
"""Elements per vectorised block of ATen's CPU loops for float32 (2 × 16 lanes under AVX-512; 2 ×
8 under AVX2 divides it): a member with a multiple of this many elements has no scalar tail, in
its single run or in the population, so the plain op is already member-exact."""


def _plain(x: torch.Tensor) -> bool:
    return x.device.type != "cpu" or (x.numel() // max(x.shape[0], 1)) % BLOCK == 0


def sigmoid(x: torch.Tensor) -> torch.Tensor:
    """σ(x) for x (P, …), member k's elements as ``torch.sigmoid`` of member k's alone."""
    return torch.sigmoid(x) if _plain(x) else _Sigmoid.apply(x)


def softplus(x: torch.Tensor) -> torch.Tensor:
    """softplus(x) (β = 1, threshold 20) for x (P, …), member-wise as ``sigmoid``."""
    return F.softplus(x) if _plain(x) else _Softplus.apply(x)
