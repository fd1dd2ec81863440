"""Reference rows that calibrate every table (README "The protocol").

- ``oracle-full``: the expert with ω drawn uniformly from all of Ω — the floor a method can reach.
- ``oracle-train``: the expert with ω drawn uniformly from the train intervals only — a perfect
  imitator that does not generalise. A method below it on the test split truly generalises.

Oracles are the one place that sees ω: they are the domain's own expert, not an imitation method.
They take the domain and split from the task in ``fit``, which trains nothing.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from gsd_bench.api import Behaviors, Budget, Task
from gsd_bench.domains import get_domain
from gsd_bench.splits import check_split, intervals, uniform_over
from gsd_bench.types import Trajectory


class _Oracle:
    train_only: bool = False

    def __init__(self) -> None:
        self._spec = None
        self._split: str | None = None

    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget, seed: int) -> None:
        self._spec = get_domain(task.domain_id)
        self._split = task.split
        self.env_steps_used = 0

    def _support(self) -> np.ndarray:
        iv = intervals(self._spec.factor_range)
        if self.train_only:
            return iv[list(check_split(self._split)[0])]
        return np.array([[iv[0, 0], iv[-1, 1]]])

    def behaviors(self, n: int, *, seed: int) -> Behaviors:
        if self._spec is None:
            raise RuntimeError("call fit() before behaviors()")
        rng = np.random.default_rng(seed)
        omega = uniform_over(self._support(), n, rng)
        command = self._spec.demo_omegas(omega) if self._spec.demo_omegas else omega
        return self._spec.make_expert(command, seed)

    def config(self) -> dict:
        return {"support": self._support().tolist() if self._spec else None}


class OracleFull(_Oracle):
    """The expert with ω ~ U(Ω)."""

    train_only = False
    reference_row = 0
    """A reference row of every table and figure, shown first (``gsd_bench.display``)."""


class OracleTrain(_Oracle):
    """The expert with ω ~ U(train intervals)."""

    train_only = True
    reference_row = 1
    """A reference row, shown after ``oracle-full``."""
