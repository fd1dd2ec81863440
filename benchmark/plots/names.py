"""A checkpoint figure's file name both ways: made from its checkpoint when ``gsd-bench plot latent``
or ``plot pointmaze`` writes it, and parsed back when the leaderboard's index says how to redraw it."""

from __future__ import annotations

import json
import re
from pathlib import Path

CHECKPOINT_FIGURES = {"latent": "latent", "pointmaze": "fig2"}
"""``gsd-bench plot`` subcommand → file-name prefix of the figure it draws from a checkpoint."""
_CHECKPOINT_FIGURE = re.compile(rf"^({'|'.join(CHECKPOINT_FIGURES.values())})-([a-z0-9_]+)-"
                                r"(interpolation|extrapolation)-(.+)-seed(\d+)$")


def checkpoint_figure_stem(plot: str, checkpoint: str | Path) -> str:
    """``<prefix>-<domain>-<split>-<method>-seed<N>``: the file stem of the figure that ``gsd-bench plot
    <plot>`` draws from ``checkpoint`` (a method's ``:`` becomes ``--`` and its ``/`` ``_``)."""
    from gsd_bench.runner import JobSpec, OutputError

    try:
        job = JobSpec(**json.loads((Path(checkpoint) / "job.json").read_text()))
    except (OSError, ValueError, TypeError) as exc:
        raise OutputError(f"{checkpoint} is not a checkpoint folder (no readable job.json): {exc}") from exc
    method = job.method.replace(":", "--").replace("/", "_")
    return f"{CHECKPOINT_FIGURES[plot]}-{job.domain}-{job.split}-{method}-seed{job.seed}"


def parse_checkpoint_figure(stem: str) -> tuple[str, str, str, str, str] | None:
    """Inverse of the checkpoint figures' names: (subcommand, domain, split, method, seed) of
    ``<prefix>-<domain>-<split>-<method>-seed<N>``, or None for another figure."""
    m = _CHECKPOINT_FIGURE.match(stem)
    if not m:
        return None
    prefix, domain, split, method, seed = m.groups()
    plot = next(cmd for cmd, p in CHECKPOINT_FIGURES.items() if p == prefix)
    return plot, domain, split, method, seed
