"""What the offline baselines cost: gradient steps per second and the sampler's time per env step.

    python scripts/bench_offline.py [--domain halfcheetah] [--tier paper] [--repeats 3]

Fits each method for a few gradient steps on the domain's extrapolation demos (timing them), then
times one env step of the whole evaluation pool (one batched ``act`` call) and projects the
sampler's share of the evaluation: per-step time × horizon × episodes per behaviour. BC's greedy
MLP is the yardstick; the ratio column is measured side by side in this run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from gsd_bench.api import Budget
from gsd_bench.demos import load
from gsd_bench.domains import get_domain
from gsd_bench.plugins import make_method
from gsd_bench.runner import get_budget, make_task

METHODS = ("bc", "bc-vae", "bet", "diffusion", "ibc")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default="halfcheetah")
    ap.add_argument("--tier", default="paper", choices=("smoke", "quick", "paper"))
    ap.add_argument("--steps", type=int, default=20, help="gradient steps timed per method")
    ap.add_argument("--repeats", type=int, default=3, help="timed act() calls (the median is kept)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    spec = get_domain(args.domain)
    budget = get_budget(spec, args.tier)
    train, val = load(args.domain).split("extrapolation")
    task = make_task(spec, "extrapolation", val)
    n = budget.pool_size
    env_steps = spec.horizon * spec.episodes_per_behavior
    obs = np.stack([d.obs[0] for d in train] * (n // len(train) + 1))[:n].astype(np.float32)
    warm = make_method("bc")  # the first fit pays torch's start-up costs; it is not reported
    warm.set_overrides({"grad_steps": "5"})
    warm.fit(task, train, budget=Budget(tier=args.tier, env_steps=0, pool_size=n), seed=0)
    rows = []
    for name in METHODS:
        m = make_method(name)
        m.set_overrides({"grad_steps": str(args.steps), "eval_every": str(10 * args.steps)})
        t0 = time.perf_counter()
        m.fit(task, train, budget=Budget(tier=args.tier, env_steps=0, pool_size=n), seed=0)
        fit_s = (time.perf_counter() - t0) / args.steps
        beh = m.behaviors(n, seed=0)
        beh.reset()
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            beh.act(obs)
            times.append(time.perf_counter() - t0)
        rows.append((name, fit_s, float(np.median(times))))
    base = rows[0][2]
    print(f"{args.domain}, tier {args.tier}: pool {n}, {env_steps} env steps per behaviour "
          f"({n * env_steps / 1e6:.2f}M evaluation steps), 1 torch thread")
    print(f"{'method':<10} {'ms/grad step':>13} {'ms/act (pool)':>14} {'× bc':>8} {'sampler s/eval':>15}")
    for name, fit_s, act_s in rows:
        print(f"{name:<10} {1e3 * fit_s:>13.1f} {1e3 * act_s:>14.2f} {act_s / base:>8.1f} {act_s * env_steps:>15.0f}")


if __name__ == "__main__":
    main()
