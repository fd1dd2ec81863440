"""Learning curves and the demo-reproduction diagnostic: how a run's behaviours score *while* it
trains, and whether its policy reproduces its own demonstrations at their inferred latents.

An online method calls its ``RunContext.curve`` after each of ``curve_points`` evenly spaced
iterations (``gsd_bench.api.curve_iterations``); ``CurveRecorder`` then scores the method's
current behaviours on a pool of ``DomainSpec.curve_pool_size`` (default: the budget's whole pool)
with the run's evaluation seed, and keeps the point. Scoring only reads the model (greedy actions,
the decoder in eval mode), so a run with a curve trains to the same bits as one without
(``tests/test_curves.py``). Points are kept in ``curve.json`` in the checkpoint folder, so a
resumed run's curve is whole.

``demo_reproduction``: for each train demonstration, the policy is rolled out at the demo's
inferred latent z^ξ (``demo_latents``) and its factor compared with the demo's measured one —
mean absolute error in factor units, and how far apart the z^ξ are (a collapsed decoder puts them
all near the prior's origin and the policy at them averages the demonstrated modes).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from gsd_bench.api import method_diagnostics
from gsd_bench.domains.base import DomainSpec
from gsd_bench.evaluator import evaluate_pool, rollout_pool
from gsd_bench.io import atomic_write_json
from gsd_bench.types import Trajectory

CURVE_FILE = "curve.json"
CURVE_POINTS = 10
"""Points on every online run's curve: after 10 %, 20 %, … 100 % of its budget."""
CURVE_DIAGNOSTICS = ("log_q_gain", "lambda_final", "constraint_violation")
"""Training diagnostics kept at each curve point (mean over the last iterations; λ its last value)."""


def demo_reproduction(spec: DomainSpec, method: Any, demos: Sequence[Trajectory], factors: np.ndarray, *,
                      seed: int) -> dict[str, float] | None:
    """The policy at each demo's inferred latent vs the demo: None for a method without
    ``demo_latents`` and ``behaviors_for_latents``."""
    infer, act = getattr(method, "demo_latents", None), getattr(method, "behaviors_for_latents", None)
    if not (callable(infer) and callable(act)) or not demos:
        return None
    z = np.asarray(infer(demos), dtype=np.float64)
    if z.shape[0] != len(demos):
        raise ValueError(f"demo_latents returned {z.shape[0]} latents for {len(demos)} demos")
    reached, _, _ = rollout_pool(spec, act(z), len(demos), seed=seed, who="demo latents")
    norms = np.linalg.norm(z, axis=1)
    return {"mae": float(np.mean(np.abs(reached - factors))), "latent_norm_max": float(norms.max()),
            "latent_spread": float(np.mean(z.std(axis=0)))}


@dataclass
class CurveRecorder:
    """One run's learning curve: ``__call__(env_steps)`` scores ``method`` as it is now."""

    spec: DomainSpec
    split: str
    seed: int
    pool_size: int
    demos: Sequence[Trajectory]
    factors: np.ndarray
    """The train demos' measured factors (``DemoSet.train_factors``)."""
    method: Any = None
    path: Path | None = None
    """Where points are kept between attempts (``<checkpoint>/curve.json``)."""
    resume: bool = False
    points: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.spec.curve_pool_size is not None:
            self.pool_size = min(self.pool_size, self.spec.curve_pool_size)
        if self.resume and self.path is not None and self.path.is_file():
            try:
                kept = json.loads(self.path.read_text())
                self.points = [p for p in kept["points"] if isinstance(p, dict)] if isinstance(kept, dict) else []
            except (OSError, ValueError, KeyError, TypeError):  # an unreadable file: the curve starts again
                self.points = []

    def __call__(self, env_steps: int) -> None:
        result = evaluate_pool(self.spec, self.split, self.method.behaviors(self.pool_size, seed=self.seed),
                               self.pool_size, seed=self.seed, who="curve point")
        m = result.metrics
        diag = method_diagnostics(self.method)
        point = {
            "env_steps": int(env_steps),
            "pool_size": self.pool_size,
            "test": {k: m["recovery_error"]["average"][k] for k in ("10", "50")},
            "test_worst": {k: m["recovery_error"]["worst"][k] for k in ("10", "50")},
            "train": {k: m["train_recovery_error"]["average"][k] for k in ("10", "50")},
            "normalized_return": m["normalized_return"],
            "factor_mean": m["factor_summary"]["mean"] if "factor_summary" in m else float(np.mean(result.factors)),
            **{k: diag[k] for k in CURVE_DIAGNOSTICS if k in diag},
            "demo_reproduction": demo_reproduction(self.spec, self.method, self.demos, self.factors, seed=self.seed),
        }
        self.points = sorted([p for p in self.points if p.get("env_steps") != point["env_steps"]] + [point],
                             key=lambda p: p["env_steps"])
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(self.path, {"points": self.points}, strict=True)
