"""What an online run shows while and after it trains: the diagnosed metrics it keeps for the run
record, and the progress bar / TensorBoard scalars a user asked for."""

from __future__ import annotations

from typing import Any

import numpy as np

from gsd_bench.api import RunContext

DIAGNOSED = {"charts/log_q_gain": "log_q_gain", "losses/decoder_log_q": "decoder_log_q",
             "charts/lambda": "lambda_final", "charts/constraint_violation": "constraint_violation"}
"""Iteration metrics reported in the run record's ``diagnostics`` (mean over the last iterations)."""
DIAGNOSTIC_WINDOW = 10
DIAGNOSTICS_FILE = "diagnostics.json"


class Trace:
    """The diagnosed metrics of the last ``DIAGNOSTIC_WINDOW`` iterations and λ's running maximum."""

    def __init__(self, recent: dict[str, list[float]] | None = None, lambda_max: float | None = None) -> None:
        self.recent = {k: list(v) for k, v in (recent or {}).items()}
        self.lambda_max = lambda_max

    def add(self, metrics: dict[str, float]) -> None:
        for key, name in DIAGNOSED.items():
            if key in metrics:
                self.recent[name] = (self.recent.get(name, []) + [float(metrics[key])])[-DIAGNOSTIC_WINDOW:]
        if "charts/lambda" in metrics:
            self.lambda_max = max(self.lambda_max or 0.0, float(metrics["charts/lambda"]))

    def summary(self) -> dict[str, float]:
        out = {name: float(np.mean(v)) for name, v in self.recent.items() if v}
        if "lambda_final" in self.recent:
            out["lambda_final"] = self.recent["lambda_final"][-1]
        if self.lambda_max is not None:
            out["lambda_max"] = self.lambda_max
        return out

    def to_json(self) -> dict[str, Any]:
        return {"recent": self.recent, "lambda_max": self.lambda_max}

    @classmethod
    def from_json(cls, data: dict[str, Any] | None) -> Trace:
        data = data or {}
        return cls(data.get("recent"), data.get("lambda_max"))


class Reporter:
    """Progress bar (rich) and TensorBoard scalars, each only when the run context asks."""

    def __init__(self, ctx: RunContext, *, total: int, start: int) -> None:
        self.writer = self.progress = None
        if ctx.tensorboard_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(ctx.tensorboard_dir), purge_step=start or None)
        if ctx.progress:
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self.progress = Progress(TextColumn("[bold]train"), BarColumn(),
                                     TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                                     TextColumn("{task.fields[rate]:,.0f} steps/s"), TimeRemainingColumn(),
                                     TextColumn("{task.fields[info]}"))
            self.progress.start()
            self.task = self.progress.add_task("train", total=total, completed=start, rate=0.0, info="")

    def update(self, steps: int, metrics: dict[str, float]) -> None:
        if self.writer is not None:
            for k, v in metrics.items():
                self.writer.add_scalar(k, v, steps)
        if self.progress is not None:
            info = " ".join(f"{k.split('/')[-1]}={metrics[k]:.3g}" for k in
                            ("losses/discriminator", "losses/decoder_log_q", "losses/policy") if k in metrics)
            self.progress.update(self.task, completed=steps, rate=metrics["charts/env_steps_per_s"], info=info)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        if self.progress is not None:
            self.progress.stop()
