"""Evidence for the online methods on PointMaze: train, score, tabulate, and check the paper's
qualitative claim (Fig. 2: GSD's behaviours pass through waypoints all along x = 0 and still reach
the goal; IG's clump).

    python scripts/online_evidence.py --out results --seeds 0 1 2 [--methods gsd ig] [--plot fig.png]

Runs every (method, split, seed) at the quick tier through ``gsd_bench.runner.run`` (skipping runs
whose record exists), then prints mean ± standard error over seeds of the average recovery error
(K = 10, 50, test and train midpoints), normalised return and success rate, and for each run the
share of the pool that reaches the goal with its x = 0 crossing in each factor interval I1..I5.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gsd_bench.domains import get_domain
from gsd_bench.domains.pointmaze import GOAL, SUCCESS_RADIUS
from gsd_bench.plugins import make_method
from gsd_bench.rollout import collect
from gsd_bench.runner import JobSpec, make_task, run
from gsd_bench.splits import intervals

ONLINE = ["ig", "ig-lipz", "ig-con", "ig-condist", "ig-condist-lipz", "gsd"]
SPLITS = ["interpolation", "extrapolation"]


def train_all(out: Path, methods, splits, seeds, overrides) -> None:
    for split in splits:
        for seed in seeds:
            for m in methods:
                job = JobSpec(method=m, domain="pointmaze", split=split, seed=seed, budget="quick", overrides=overrides)
                if job.record_path(out).exists():
                    continue
                rec = run(job, out, progress=False, command=["scripts/online_evidence.py"])
                print(f"{split:13s} seed {seed} {m:16s} fit {rec['fit_time_s']:5.1f}s "
                      f"K10 {rec['recovery_error']['average']['10']:.3f}", flush=True)


def pool(out: Path, method: str, split: str, seed: int, n: int = 1500):
    """(factor (n,), success (n,) bool, obs (n, T+1, 2)) of a trained run's pool (greedy, seed = run seed)."""
    spec = get_domain("pointmaze")
    m = make_method(method)
    m.load(JobSpec(method=method, split=split, seed=seed).checkpoint_dir(out), make_task(spec, split, ()))
    ro = collect(spec.make_env(n, seed), m.behaviors(n, seed=seed), horizon=spec.horizon, act_dim=2,
                 action_low=spec.action_low, action_high=spec.action_high, seed=seed)
    success = np.linalg.norm(ro.obs[:, -1] - GOAL, axis=1) < SUCCESS_RADIUS
    return spec.measure_factor(ro), success, ro.obs


def interval_shares(factor: np.ndarray, success: np.ndarray) -> list[float]:
    """Share of the pool that succeeds with its factor in each of I1..I5 (outside Ω counts nowhere)."""
    iv = intervals((-1.0, 1.0))
    return [float(np.mean(success & (factor >= lo) & (factor <= hi))) for lo, hi in iv]


def mean_se(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
    return f"{v.mean():.3f} ± {se:.3f}"


def table(out: Path, methods, splits, seeds) -> dict:
    rows = {}
    print("\n| split | method | avg err K=10 (test) | avg err K=50 (test) | avg err K=10 (train) | norm. return | success |")
    print("|---|---|---|---|---|---|---|")
    for split in splits:
        for m in methods:
            recs = [json.loads(JobSpec(method=m, split=split, seed=s).record_path(out).read_text()) for s in seeds]
            cols = [
                [r["recovery_error"]["average"]["10"] for r in recs],
                [r["recovery_error"]["average"]["50"] for r in recs],
                [r["train_recovery_error"]["average"]["10"] for r in recs],
                [r["normalized_return"] for r in recs],
                [r["extra_metrics"]["success_rate"] for r in recs],
            ]
            rows[(split, m)] = cols
            print(f"| {split} | {m} | " + " | ".join(mean_se(c) for c in cols) + " |")
    return rows


def coverage(out: Path, methods, splits, seeds) -> None:
    print("\nshare of the pool that reaches the goal with its x = 0 crossing in I1..I5 (mean over seeds)")
    print("| split | method | I1 | I2 | I3 | I4 | I5 | intervals with ≥ 2% |")
    print("|---|---|---|---|---|---|---|---|")
    for split in splits:
        for m in methods:
            shares = np.mean([interval_shares(*pool(out, m, split, s)[:2]) for s in seeds], axis=0)
            print(f"| {split} | {m} | " + " | ".join(f"{x:.2f}" for x in shares) + f" | {int((shares >= 0.02).sum())} |")


def plot(out: Path, methods, split: str, seed: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(methods), figsize=(3.2 * len(methods), 3.2), sharey=True)
    for ax, m in zip(np.atleast_1d(axes), methods):
        factor, success, obs = pool(out, m, split, seed, n=200)
        for i in range(len(obs)):
            ax.plot(obs[i, :, 0], obs[i, :, 1], lw=0.6, alpha=0.6, color="tab:blue" if success[i] else "tab:red")
        ax.axvline(0, color="k", lw=0.5)
        ax.set_title(f"{m} ({split}, seed {seed})", fontsize=8)
        ax.set_xlim(-2.3, 2.5)
        ax.set_ylim(-2, 2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--methods", nargs="+", default=ONLINE)
    ap.add_argument("--splits", nargs="+", default=SPLITS)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--set", nargs="*", default=[], help="key=value overrides for every run")
    ap.add_argument("--plot", type=Path, help="trajectory plot of seed 0, extrapolation")
    ap.add_argument("--no-coverage", action="store_true")
    args = ap.parse_args()
    overrides = dict(kv.split("=", 1) for kv in args.set)
    train_all(args.out, args.methods, args.splits, args.seeds, overrides)
    table(args.out, args.methods, args.splits, args.seeds)
    if not args.no_coverage:
        coverage(args.out, args.methods, args.splits, args.seeds)
    if args.plot:
        plot(args.out, args.methods, args.splits[-1], args.seeds[0], args.plot)


if __name__ == "__main__":
    main()
