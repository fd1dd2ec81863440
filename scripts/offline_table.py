"""The offline-baselines table of docs/offline-baselines.md, printed from run records.

    python scripts/offline_table.py [--results leaderboards/records] [--domains pointmaze,drivelaneshift]
        [--extra evidence/offline/bc-vae-step:bc-vae/step ...]

For each domain and split: test-average recovery error at K = 10 and 50 (mean ± s.e. over seeds),
normalised return, the kept early-stopping step and the pool's 5–95 % factor range as a fraction
of Ω, for bc, the four offline baselines and GSD. ``--extra FOLDER:METHOD/LABEL`` adds a row from
another records folder (the variants of the docs).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gsd_bench.records import load_records
from gsd_bench.staleness import drop_stale

METHODS = ("gsd", "bc", "bc-vae", "ibc", "bet", "diffusion")


def _cell(values: list[float], digits: int = 3) -> str:
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return f"{v.mean():.{digits}f}" if len(v) else "—"
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1) / np.sqrt(len(v)):.{digits}f}"


def rows(records, label: str, domain: str, split: str, method: str) -> str | None:
    mine = [r for r in records if (r.domain, r.split, r.method, r.budget) == (domain, split, method, "quick")
            and not r.overrides]
    if not mine:
        return None
    k10 = [r.recovery_error["average"]["10"] for r in mine]
    k50 = [r.recovery_error["average"]["50"] for r in mine]
    ret = [r.normalized_return for r in mine]
    step = [r.diagnostics.get("best_step") for r in mine if r.diagnostics.get("best_step") is not None]
    spread = [r.factor_spread.get("range_90_fraction") for r in mine if r.factor_spread]
    steps = f"{np.mean(step):.0f}" if step else "—"
    return (f"| {label} | {len(mine)} | {_cell(k10)} | {_cell(k50)} | {_cell(ret)} | {steps} | "
            f"{np.mean(spread):.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="leaderboards/records")
    ap.add_argument("--domains", default="pointmaze,drivelaneshift")
    ap.add_argument("--extra", action="append", default=[], metavar="FOLDER:METHOD/LABEL")
    args = ap.parse_args()
    records, _ = load_records(Path(args.results))
    records = drop_stale(records, warn=lambda msg: None)  # as the leaderboard: today's presets only
    extras = []
    for spec in args.extra:
        folder, _, rest = spec.partition(":")
        method, _, label = rest.partition("/")
        recs, _ = load_records(Path(folder))
        extras.append((recs, method, f"{method} ({label})"))
    for domain in args.domains.split(","):
        for split in ("interpolation", "extrapolation"):
            print(f"\n**{domain}, {split}**\n")
            print("| method | n | K = 10 | K = 50 | return | kept step | 5–95 % range / Ω |")
            print("|---|---:|---:|---:|---:|---:|---:|")
            for m in METHODS:
                line = rows(records, m, domain, split, m)
                if line:
                    print(line)
            for recs, method, label in extras:
                for r in recs:  # variants are swept with --set; read them as their own rows
                    object.__setattr__(r, "overrides", {})
                line = rows(recs, label, domain, split, method)
                if line:
                    print(line)


if __name__ == "__main__":
    main()
