"""Speed of the evaluator: a 1500-behaviour pool on a domain, and a quick-tier BC run.

    python scripts/bench_evaluate.py [--domain pointmaze] [--pool 1500] [--repeats 5]

Prints the wall time of rolling out and scoring the pool with the expert (oracle-full), the
median over repeats, and the time of `gsd-bench evaluate --method bc --budget quick` in-process.
Target (issue 2): pool evaluation well under 5 s; the BC quick run under a minute.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from gsd_bench.domains import get_domain
from gsd_bench.evaluator import evaluate_pool
from gsd_bench.runner import JobSpec, run
from gsd_bench.splits import intervals, uniform_over


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", default="pointmaze")
    ap.add_argument("--pool", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-bc", action="store_true")
    args = ap.parse_args()
    spec = get_domain(args.domain)
    iv = intervals(spec.factor_range)
    times = []
    for r in range(args.repeats):
        omega = uniform_over(np.array([[iv[0, 0], iv[-1, 1]]]), args.pool, np.random.default_rng(r))
        t0 = time.perf_counter()
        evaluate_pool(spec, "extrapolation", spec.make_expert(omega, r), args.pool, seed=r, who="expert")
        times.append(time.perf_counter() - t0)
    steps = args.pool * spec.horizon * spec.episodes_per_behavior
    med = statistics.median(times)
    print(f"{args.domain}: pool {args.pool} × {spec.episodes_per_behavior} episodes × {spec.horizon} steps: "
          f"median {med:.3f} s over {args.repeats} (min {min(times):.3f}, max {max(times):.3f}); "
          f"{steps / med:,.0f} env steps/s")
    if not args.skip_bc:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rec = run(JobSpec(method="bc", domain=args.domain, budget="quick"), Path(tmp), progress=False)
            print(f"gsd-bench evaluate --method bc --budget quick: {time.perf_counter() - t0:.1f} s "
                  f"(fit {rec['fit_time_s']:.1f} s, evaluate {rec['eval_time_s']:.2f} s)")


if __name__ == "__main__":
    main()
