"""``gsd-bench plot``: the subcommands' options, which records they read and the files they write."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gsd_bench.plots.from_checkpoints import LatentCoverage, plot_latent, plot_pointmaze
from gsd_bench.plots.from_records import plot_curves, plot_metrics, plot_recovery, plot_tradeoff
from gsd_bench.plots.names import checkpoint_figure_stem
from gsd_bench.records import RunRecord, load_paper, read_records

FIG12_METHODS = ("gsd", "bc", "bc-vae", "ibc", "bet", "diffusion")
"""Paper Fig. 12's methods: GSD against the offline baselines of App. D."""


def _record_args(s) -> None:
    """The options of every figure drawn from run records."""
    s.add_argument("--results", default="results", help="records folder (default: results)")
    s.add_argument("--out", default="figures", help="output folder (default: figures)")
    s.add_argument("--budget", help="budget tier (needed when the records mix tiers)")


def _cell_args(s) -> None:
    """Which table cell a return-vs-error figure plots."""
    s.add_argument("--k", type=int, default=50, help="K (default: 50)")
    s.add_argument("--stat", default="average", choices=("average", "worst"))


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="figures: recovery, tradeoff, curves (from records), latent, pointmaze (from a checkpoint)",
        description="Figures from run records (recovery, tradeoff, offline) or from a checkpoint (latent, pointmaze).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  gsd-bench plot recovery --results leaderboards/records --budget quick --out figures\n"
               "  gsd-bench plot offline --results leaderboards/records --budget quick --out figures\n"
               "  gsd-bench plot latent --checkpoint results/pointmaze/extrapolation/gsd/seed0.ckpt")
    sub = p.add_subparsers(dest="plot", required=True)

    s = sub.add_parser("recovery", help="recovery error vs K with standard-error bands (paper Fig. 4)")
    _record_args(s)
    s.add_argument("--train", action="store_true", help="train-interval midpoints instead of test")
    s.add_argument("--methods", help="comma-separated methods (default: all)")
    s.set_defaults(func=cmd_recovery)

    s = sub.add_parser("tradeoff", help="recovery error vs normalised return (paper Fig. 5)")
    _record_args(s)
    _cell_args(s)
    s.add_argument("--methods", help="comma-separated methods (default: all)")
    s.set_defaults(func=cmd_tradeoff)

    s = sub.add_parser("offline", help="paper Fig. 12: the offline baselines vs GSD (preset rows), return vs recovery error")
    _record_args(s)
    _cell_args(s)
    s.add_argument("--methods", default=",".join(FIG12_METHODS),
                   help=f"comma-separated methods (default: {','.join(FIG12_METHODS)})")
    s.set_defaults(func=cmd_offline)

    s = sub.add_parser("metrics", help="two of a domain's own metrics against each other (paper Fig. 7 right: "
                                       "TableTennis success rate vs k-NN entropy)")
    _record_args(s)
    s.add_argument("--x", default="knn_entropy", help="extra metric on the x axis (default: knn_entropy)")
    s.add_argument("--y", default="success_rate", help="extra metric on the y axis (default: success_rate)")
    s.set_defaults(func=cmd_metrics)

    s = sub.add_parser("curves", help="learning curves of online runs: test / train recovery error, return, demo "
                                      "reproduction, log-q gain and λ against env steps, seed bands")
    _record_args(s)
    s.add_argument("--methods", help="comma-separated methods (default: every method with a curve)")
    s.set_defaults(func=cmd_curves)

    for name, help_ in (("latent", "latent space coloured by the produced factor (paper Fig. 6), and the share of "
                                   "its cells in each factor interval (<figure>.coverage.json)"),
                        ("pointmaze", "paper Fig. 2: latent map and rolled-out paths coloured by latent")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--checkpoint", required=True, help="a …/seed<N>.ckpt folder of a latent method")
        s.add_argument("--out", default="figures", help="output folder (default: figures)")
        s.add_argument("--extent", type=float, default=3.0, help="latent grid over [−E, E]² (default: 3)")
        s.add_argument("--resolution", type=int, default=51, help="grid points per axis (default: 51)")
        s.add_argument("--min-return", type=float, default=0.5,
                       help="white below this normalised return (default: 0.5)")
        s.add_argument("--seed", type=int, default=0, help="rollout / latent sampling seed (default: 0)")
        s.add_argument("--method", help="a checkpoint of a package.module:Class method (not registered) is "
                                        "loaded only when you name that method here")
        if name == "pointmaze":
            s.add_argument("--trajectories", type=int, default=50, help="paths drawn (default: 50)")
        s.set_defaults(func=cmd_latent if name == "latent" else cmd_pointmaze)


def _records(results: str) -> list[RunRecord]:
    from gsd_bench.runner import OutputError

    recs = read_records(Path(results))
    if not recs:
        raise OutputError(f"no run records under {results}; run `gsd-bench sweep … --out {results}` first")
    return recs


def _only(recs: list[RunRecord], methods: str | None) -> list[RunRecord]:
    """The records of ``--methods`` (all when not given); none left is bad input."""
    if not methods:
        return recs
    from gsd_bench.runner import ConfigError

    wanted = [m.strip() for m in methods.split(",") if m.strip()]
    kept = [r for r in recs if r.method in wanted]
    if not kept:
        raise ConfigError(f"no records of --methods {','.join(wanted)}; methods in these records: "
                          f"{', '.join(sorted({r.method for r in recs}))}")
    return kept


def cmd_recovery(args: argparse.Namespace) -> int:
    recs = _only(_records(args.results), args.methods)
    key = "train_recovery_error" if args.train else "recovery_error"
    name = "recovery-train" if args.train else "recovery"
    tier = args.budget or (sorted({r.budget for r in recs})[0] if len({r.budget for r in recs}) == 1 else None)
    path = plot_recovery(recs, Path(args.out) / f"{name}-{tier or 'all'}.png", budget=args.budget, key=key,
                         paper=load_paper())
    print(f"wrote {path}")
    return 0


def cmd_tradeoff(args: argparse.Namespace) -> int:
    recs = _only(_records(args.results), args.methods)
    tiers = sorted({r.budget for r in recs})
    tier = args.budget or (tiers[0] if len(tiers) == 1 else "all")
    path = plot_tradeoff(recs, Path(args.out) / f"tradeoff-{tier}.png", budget=args.budget, k=args.k, stat=args.stat)
    print(f"wrote {path}")
    return 0


def cmd_offline(args: argparse.Namespace) -> int:
    from gsd_bench.staleness import drop_stale

    # each method's current preset row: tuning-grid points, --set variants and records made with an
    # older preset would crowd the panels (the leaderboard leaves the stale ones out the same way)
    recs = drop_stale([r for r in _records(args.results) if not r.overrides])
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    tiers = sorted({r.budget for r in recs if r.method in methods})
    tier = args.budget or (tiers[0] if len(tiers) == 1 else "all")
    path = plot_tradeoff(recs, Path(args.out) / f"fig12-offline-{tier}.png", budget=args.budget, k=args.k,
                         stat=args.stat, methods=methods, title="Offline baselines vs GSD (paper Fig. 12)")
    print(f"wrote {path}")
    return 0


def cmd_metrics(args: argparse.Namespace) -> int:
    recs = _records(args.results)
    tier = args.budget or "all"
    path = plot_metrics(recs, Path(args.out) / f"metrics-{args.y}-vs-{args.x}-{tier}.png", x=args.x, y=args.y,
                        budget=args.budget)
    print(f"wrote {path}")
    return 0


def cmd_curves(args: argparse.Namespace) -> int:
    recs = _records(args.results)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
    tiers = sorted({r.budget for r in recs if r.extra.get("curve")})
    tier = args.budget or (tiers[0] if len(tiers) == 1 else "all")
    path = plot_curves(recs, Path(args.out) / f"curves-{tier}.png", budget=args.budget, methods=methods)
    print(f"wrote {path}")
    return 0


def cmd_latent(args: argparse.Namespace) -> int:
    stem = Path(args.out) / checkpoint_figure_stem("latent", args.checkpoint)
    coverage = stem.with_name(f"{stem.name}.coverage.json")
    path = plot_latent(Path(args.checkpoint), stem.with_name(f"{stem.name}.png"), extent=args.extent,
                       resolution=args.resolution, min_return=args.min_return, seed=args.seed, coverage_out=coverage,
                       method=args.method)
    print(LatentCoverage.from_dict(json.loads(coverage.read_text())).table())
    print(f"wrote {path} and {coverage}")
    return 0


def cmd_pointmaze(args: argparse.Namespace) -> int:
    out = Path(args.out) / f"{checkpoint_figure_stem('pointmaze', args.checkpoint)}.png"
    path = plot_pointmaze(Path(args.checkpoint), out,
                          n_trajectories=args.trajectories, extent=args.extent, resolution=args.resolution,
                          min_return=args.min_return, seed=args.seed, method=args.method)
    print(f"wrote {path}")
    return 0
