"""Readable terminal output of a run record."""

from __future__ import annotations

from typing import Any

from gsd_bench.metrics import KS


def print_record(record: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    title = (f"{record['method']} on {record['domain']} / {record['split']} — seed {record['seed']}, "
             f"budget {record['budget']}, pool {record['pool_size']}")
    t = Table(title=title)
    t.add_column("recovery error")
    for k in KS:
        t.add_column(f"K={k}", justify="right")
    for label, key in (("test average", "recovery_error"), ("test worst", "recovery_error"),
                       ("train average", "train_recovery_error"), ("train worst", "train_recovery_error")):
        stat = "worst" if "worst" in label else "average"
        t.add_row(label, *(f"{record[key][stat][str(k)]:.3f}" for k in KS))
    console.print(t)
    extras = ", ".join(f"{k} {v:.3f}" for k, v in record.get("extra_metrics", {}).items())
    console.print(
        f"normalised return {record['normalized_return']:.3f}" + (f", {extras}" if extras else "")
        + f" | env steps {record['env_steps']:,} | wall time {record['wall_time_s']:.1f} s"
        + f" (fit {record['fit_time_s']:.1f} s, evaluate {record['eval_time_s']:.1f} s)"
    )
    console.print(f"desired test values {', '.join(f'{v:.3g}' for v in record['desired']['test'])}")
    spread = record.get("factor_spread") or {}
    if spread:
        console.print(f"factor spread: std {spread['std']:.3g}, 5–95 % range {spread['range_90_fraction']:.0%} of Ω, "
                      f"k-NN entropy {spread['knn_entropy']:.2f}"
                      + (" — [bold red]collapsed[/]: the pool does one thing whatever its latent"
                         if spread.get("collapsed") else ""))
    diag = record.get("diagnostics") or {}
    if "log_q_gain" in diag:
        line = f"decoder: log q gain over the prior {diag['log_q_gain']:.2f} nats"
        if "lambda_max" in diag:
            line += (f"; λ final {diag['lambda_final']:.3g} (max {diag['lambda_max']:.3g}), "
                     f"violated pairs {diag.get('constraint_violation', float('nan')):.0%}")
        console.print(line)
