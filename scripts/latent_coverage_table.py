"""Mean ± s.e. over seeds of the latent-map coverage files that ``gsd-bench plot latent`` writes,
and which method's maps fail less or balance the test intervals better.

    python scripts/latent_coverage_table.py leaderboards/figures/latent-fetchpickplace-extrapolation-*.coverage.json

One block per (domain, split, method), all shares weighted by the prior (what fraction of the
behaviours drawn from N(0, I) succeed in that interval): the white share, each interval's share,
and the test balance, the smallest test interval's share over the largest one's, seed by seed
(1 = the test regions are represented equally, 0 = one is ignored: the paper's reading of its
Fig. 6). Then, per pair of methods of one domain and split, the probability of improvement
(as the leaderboards' matrices: a random seed of the first against a random seed of the second)
for a lower white share and a higher test balance, with its 95 % bootstrap interval.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections import defaultdict
from pathlib import Path

from gsd_bench.plots.from_checkpoints import LatentCoverage
from gsd_bench.statistics import improvement_ci, mean_se, verdict


def _cell(values: list[float]) -> str:
    m, se, _ = mean_se(values)
    return f"{m:.3f} ± {se:.3f}" if se is not None else f"{m:.3f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", help="<figure>.coverage.json files")
    args = p.parse_args(argv)
    groups: dict[tuple[str, str, str], list[tuple[int, LatentCoverage]]] = defaultdict(list)
    for f in args.files:
        try:
            d = json.loads(Path(f).read_text())
            groups[(d["domain"], d["split"], d["method"])].append((int(d["seed"]), LatentCoverage.from_dict(d)))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"error: {f} is not a coverage file from `gsd-bench plot latent`: {exc!r}", file=sys.stderr)
            return 2
    for (domain, split, method), runs in sorted(groups.items()):
        runs.sort(key=lambda run: run[0])
        covs = [c for _, c in runs]
        print(f"{domain}/{split} {method}, seeds {[seed for seed, _ in runs]} (prior-weighted shares)")
        print(f"  white (failed)          {_cell([c.failed[1] for c in covs])}")
        for k, role in enumerate(covs[0].roles):
            print(f"  I{k + 1} {role:<6}               {_cell([c.prior_share[k] for c in covs])}")
        balance = [c.test_balance for c in covs]
        print(f"  test balance (min/max)  {_cell(balance)}  per seed {', '.join(f'{b:.2f}' for b in balance)}")
    for (a, ra), (b, rb) in itertools.combinations(sorted(groups.items()), 2):
        if a[:2] != b[:2]:
            continue
        for what, value, lower in (("lower white share", lambda c: c.failed[1], True),
                                   ("higher test balance", lambda c: c.test_balance, False)):
            ci = improvement_ci([value(c) for _, c in ra], [value(c) for _, c in rb], lower_is_better=lower)
            shown = "–" if ci is None else f"{ci[0]:.2f} [{ci[1]:.2f}, {ci[2]:.2f}] {verdict(ci)}"
            print(f"P({a[2]} has a {what} than {b[2]}) = {shown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
