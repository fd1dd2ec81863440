"""Mean ± s.e. over seeds of the latent-map coverage files that ``gsd-bench plot latent`` writes.

    python scripts/latent_coverage_table.py leaderboards/figures/latent-fetchpickplace-extrapolation-*.coverage.json

One row per (domain, split, method): the white share of the map, the prior-weighted share of each
interval (what fraction of behaviours drawn from the prior succeed there) and the smallest test
interval's share over the largest one's, seed by seed (1 = the test regions are represented
equally, 0 = one is ignored; the paper's reading of its Fig. 6).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def _mean_se(x: list[float]) -> str:
    a = np.asarray(x, dtype=np.float64)
    se = a.std(ddof=1) / np.sqrt(len(a)) if len(a) > 1 else float("nan")
    return f"{a.mean():.3f} ± {se:.3f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", help="<figure>.coverage.json files")
    args = p.parse_args(argv)
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for f in args.files:
        try:
            d = json.loads(Path(f).read_text())
            groups[(d["domain"], d["split"], d["method"])].append(d)
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {f} is not a coverage file from `gsd-bench plot latent`: {exc}", file=sys.stderr)
            return 2
    for (domain, split, method), runs in sorted(groups.items()):
        roles = runs[0]["roles"]
        test = [k for k, r in enumerate(roles) if r == "test"]
        seeds = sorted(int(d["seed"]) for d in runs)
        print(f"{domain}/{split} {method}, seeds {seeds} (prior-weighted shares)")
        print(f"  white (failed)          {_mean_se([d['failed'][1] for d in runs])}")
        for k, role in enumerate(roles):
            print(f"  I{k + 1} {role:<6}               {_mean_se([d['prior_share'][k] for d in runs])}")
        balance = [min(d["prior_share"][k] for k in test) / max(max(d["prior_share"][k] for k in test), 1e-12)
                   for d in runs]
        print(f"  test balance (min/max)  {_mean_se(balance)}  per seed {', '.join(f'{b:.2f}' for b in balance)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
