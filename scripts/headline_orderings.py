"""The paper's headline orderings, tested on our records: P(GSD has the lower test-average error
at K) against IG and against IG+ConDist, per (domain, split, tier) and per way of choosing the
configs (presets, or a `gsd-bench tune` rule), with 95 % bootstrap intervals (rliable's
probability of improvement; `gsd_bench.statistics`).

    python scripts/headline_orderings.py [--results leaderboards/records] [--k 10]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gsd_bench.leaderboard import build_tables, drop_stale
from gsd_bench.orderings import seed_values
from gsd_bench.records import load_records
from gsd_bench.selections import apply_selections
from gsd_bench.statistics import improvement_ci, verdict

PAIRS = (("gsd", "ig"), ("gsd", "ig-condist"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="leaderboards/records")
    ap.add_argument("--k", type=int, default=10)
    args = ap.parse_args()
    records, _ = load_records(Path(args.results))
    records = drop_stale(records, warn=lambda _: None)
    records, _, _ = apply_selections(records, Path(args.results), warn=lambda _: None)
    col = f"test_average_k{args.k}"
    print("| domain | split | tier | configs | pair | seeds | means | P(GSD lower), 95 % CI | verdict |")
    print("|---|---|---|---|---|---|---|---|---|")
    for table in build_tables(records):
        groups = sorted({r.selection for r in table.rows}, key=lambda s: (s is not None, s or ""))
        for sel in groups:
            rows = {r.method: r for r in table.rows if r.selection == sel}
            for a, b in PAIRS:
                if a not in rows or b not in rows:
                    continue
                x, y = seed_values(rows[a], col, table.columns), seed_values(rows[b], col, table.columns)
                ci = improvement_ci(x, y)
                if ci is None:
                    continue
                how = "presets" if sel is None else f"`{sel}` rule"
                means = f"{sum(x) / len(x):.3g} vs {sum(y) / len(y):.3g}"
                print(f"| {table.domain} | {table.split} | {table.budget} | {how} | {a} vs {b} | {len(x)} / {len(y)} "
                      f"| {means} | {ci[0]:.2f} [{ci[1]:.2f}, {ci[2]:.2f}] | {verdict(ci)} |")


if __name__ == "__main__":
    main()
