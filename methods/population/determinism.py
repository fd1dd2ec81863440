"""The kernel settings a population trains under off the CPU (process-wide while it fits)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def deterministic_kernels(device: torch.device) -> Iterator[None]:
    """Off the CPU: torch's deterministic algorithms and full-precision float32 matrix products,
    for the duration of the block, then the caller's settings back.

    Seeding alone does not make CUDA runs repeat: several kernels (``index_add_``, the backward of
    indexing and of ``gather``) add floats with atomics in no fixed order, and TF32 matrix products would
    round differently from the float32 the CPU computes. ``warn_only``: a kernel with no
    deterministic CUDA version warns (naming itself) instead of stopping a long run; the device
    check (scripts/device_population.sh) re-runs a sweep into a fresh folder and compares.
    On the CPU nothing is changed, so CPU records keep their numbers: the deterministic mode
    swaps some CPU kernels too (``index_put_`` with accumulate, the backward of indexing), which
    could move them."""
    if device.type == "cpu":
        yield
        return
    was = (torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled(),
           torch.get_float32_matmul_precision())
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.set_float32_matmul_precision("highest")
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was[0], warn_only=was[1])
        torch.set_float32_matmul_precision(was[2])
