"""The speed cost of pinned numerics: the online loop and the evaluation, per domain, pinned vs native.

    python scripts/bench_numerics.py [--domains pointmaze,drivelaneshift,...] [--steps 20000] [--pool 300] [--rounds 2]

Each measurement is a fresh process (the mode is fixed when gsd_bench loads): GSD trains for
``--steps`` environment steps, then its pool of ``--pool`` behaviours is rolled out and scored.
The modes alternate, ``--rounds`` times each, so both see the same machine load; the table gives
medians and the ratio pinned / native (above 1: pinned is slower). The loop is timed in CPU time of
the process (``time.process_time``: on a shared machine it counts the work done, not the waiting;
both modes train on one torch thread). The evaluation is timed in wall time: natively torch uses
every core there, and its idle threads' spinning would count as CPU time. The ratio is the figure;
absolute times drift.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time
import gsd_bench
from gsd_bench import demos, numerics
from gsd_bench.api import Budget
from gsd_bench.domains import get_domain
from gsd_bench.evaluator import evaluate_pool
from gsd_bench.plugins import make_method
from gsd_bench.runner import make_task
domain, steps, pool = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
spec = get_domain(domain)
train, val = demos.load(domain).split("extrapolation")
method = make_method("gsd")
numerics.enforce()
t0, c0 = time.perf_counter(), time.process_time()
method.fit(make_task(spec, "extrapolation", val), train, budget=Budget(tier="quick", env_steps=steps, pool_size=pool), seed=0)
t1, c1 = time.perf_counter(), time.process_time()
result = evaluate_pool(spec, "extrapolation", method.behaviors(pool, seed=0), pool, seed=0, who="gsd")
t2, c2 = time.perf_counter(), time.process_time()
print(json.dumps({"fit_s": c1 - c0, "eval_s": c2 - c1, "fit_wall_s": t1 - t0, "eval_wall_s": t2 - t1, "mode": numerics.provenance()["mode"],
                  "error": result.metrics["recovery_error"]["average"]["10"]}))
"""

DOMAINS = ("pointmaze", "drivelaneshift", "halfcheetah", "fetchpickplace", "tabletennis")


def measure(domain: str, mode: str, steps: int, pool: int) -> dict:
    env = {**os.environ, "GSD_BENCH_NUMERICS": mode}
    out = subprocess.run([sys.executable, "-c", CHILD, domain, str(steps), str(pool)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domains", default=",".join(DOMAINS))
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--pool", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    print("| domain | loop pinned (CPU s) | loop native (CPU s) | loop ratio | eval pinned (wall s) | eval native (wall s) "
          "| eval ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for domain in args.domains.split(","):
        runs: dict[str, list[dict]] = {"pinned": [], "native": []}
        for _ in range(args.rounds):
            for mode in ("pinned", "native"):
                got = measure(domain, mode, args.steps, args.pool)
                assert got["mode"] == ("native" if mode == "native" else "pinned"), got
                runs[mode].append(got)
        med = {m: {k: statistics.median(r[k] for r in rs) for k in ("fit_s", "eval_wall_s")} for m, rs in runs.items()}
        print(f"| {domain} | {med['pinned']['fit_s']:.1f} | {med['native']['fit_s']:.1f} | "
              f"{med['pinned']['fit_s'] / med['native']['fit_s']:.2f} | {med['pinned']['eval_wall_s']:.2f} | "
              f"{med['native']['eval_wall_s']:.2f} | {med['pinned']['eval_wall_s'] / med['native']['eval_wall_s']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
