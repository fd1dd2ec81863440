"""``gsd-bench plot``: the paper's figures from run records and checkpoints (matplotlib, Agg, PNG).

- ``plot recovery``  recovery error vs K with standard-error bands, one panel per
  (domain, split) × (average, worst) — paper Fig. 4 (the paper's numbers dashed where it has them);
- ``plot tradeoff``  recovery error at one K vs normalised return, with error bars — Fig. 5;
- ``plot latent``    a latent method's latent space coloured by the factor each latent produces,
  white where the task fails — Fig. 6 / Fig. 2 top;
- ``plot pointmaze`` Fig. 2 for any latent method: the latent map on top, ~50 rolled-out paths
  coloured by their latent (hue = angle, saturation = radius) with the demos, start and goal below.

Figures of records use only what is in the records; latent figures load a checkpoint folder
(``…/seed<N>.ckpt``) and roll its behaviours out with the protocol's evaluator.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from gsd_bench.display import reference_rank
from gsd_bench.metrics import KS
from gsd_bench.records import RunRecord, as_records, load_paper, read_records
from gsd_bench.runner import LoadedModel, load_checkpoint
from gsd_bench.statistics import mean_se

REFERENCE_GREYS = ("0.2", "0.55")
"""Line colour of the reference rows (dotted), in their order; later ones take the last grey."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    from gsd_bench.io import atomic_write_bytes

    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)


# ----------------------------------------------------------------------------- record figures


def _select_tier(records: list[RunRecord], budget: str | None) -> tuple[list[RunRecord], str]:
    from gsd_bench.runner import ConfigError

    tiers = sorted({r.budget for r in records})
    if budget is None:
        if len(tiers) != 1:
            raise ConfigError(f"records of several budget tiers ({', '.join(tiers)}); pick one with --budget")
        budget = tiers[0]
    chosen = [r for r in records if r.budget == budget]
    if not chosen:
        raise ConfigError(f"no records of budget tier {budget!r} (found: {', '.join(tiers) or 'none'})")
    return chosen, budget


def _reference_ranks(records: list[RunRecord]) -> dict[str, int]:
    """Curves that are reference rows (their method's declared rank): a reference method's
    records run as it is, not tuned or with ``--set`` options."""
    out = {}
    for r in records:
        rank = reference_rank(r.method) if r.label == r.method else None
        if rank is not None:
            out[r.label] = rank
    return out


def _methods(records: list[RunRecord]) -> list[str]:
    """Curves in legend order: the reference rows in their order, then the rest by name."""
    names = sorted({r.label for r in records})
    ranks = _reference_ranks(records)
    return sorted((m for m in names if m in ranks), key=ranks.get) + [m for m in names if m not in ranks]


def _colors(methods: list[str], ranks: Mapping[str, int]) -> dict[str, Any]:
    plt = _pyplot()
    cycle = plt.get_cmap("tab10")
    others = [m for m in methods if m not in ranks]
    out = {m: dict(color=REFERENCE_GREYS[min(ranks[m], len(REFERENCE_GREYS) - 1)], linestyle=":")
           for m in methods if m in ranks}
    out.update({m: dict(color=cycle(i % 10), linestyle="-") for i, m in enumerate(others)})
    return out


def _cells(records: list[RunRecord]) -> dict[tuple[str, str], list[RunRecord]]:
    cells: dict[tuple[str, str], list[RunRecord]] = defaultdict(list)
    for r in records:
        cells[(r.domain, r.split)].append(r)
    return dict(sorted(cells.items()))


def plot_recovery(records: Iterable[RunRecord | Mapping[str, Any]], out: Path, *, budget: str | None = None,
                  key: str = "recovery_error", paper: dict | None = None) -> Path:
    """Recovery error vs K, mean ± s.e. band over seeds per method; one row per (domain, split).
    ``records``: ``RunRecord``s (or record dicts, validated into them)."""
    records, budget = _select_tier(as_records(records), budget)
    plt = _pyplot()
    cells = _cells(records)
    methods = _methods(records)
    style = _colors(methods, _reference_ranks(records))
    fig, axes = plt.subplots(len(cells), 2, figsize=(11, 3.4 * len(cells)), squeeze=False, layout="constrained")
    for row, ((domain, split), recs) in enumerate(cells.items()):
        for col, stat in enumerate(("average", "worst")):
            ax = axes[row, col]
            for m in methods:
                mine = [r for r in recs if r.label == m]
                if not mine:
                    continue
                stats = [mean_se(getattr(r, key)[stat][str(k)] for r in mine) for k in KS]
                mean = np.array([s[0] for s in stats])
                se = np.array([s[1] or 0.0 for s in stats])
                ax.plot(KS, mean, marker="o", ms=3, label=f"{m} (n={len(mine)})", **style[m])
                ax.fill_between(KS, mean - se, mean + se, color=style[m]["color"], alpha=0.2, lw=0)
                cell = [(paper or {}).get((domain, split, stat, m, k)) for k in KS] if key == "recovery_error" else []
                if cell and all(c is not None for c in cell):
                    ax.plot(KS, [c[0] for c in cell], color=style[m]["color"], linestyle="--", alpha=0.7,
                            marker="x", ms=3, label=f"{m} (paper)")
            where = "test" if key == "recovery_error" else "train"
            log = _needs_log_axis(ax)
            ax.set_title(f"{domain} / {split} — {stat} ({where} midpoints)", fontsize=9)
            ax.set_xlabel("K (behaviours searched)")
            ax.set_ylabel("recovery error" + (" (log scale)" if log else ""))
            ax.set_xticks(KS)
            ax.grid(alpha=0.3)
    _figure_legend(fig, axes)
    fig.suptitle(f"Recovery error vs K — budget tier {budget}, mean ± s.e. over seeds", fontsize=10)
    return _save(fig, out)


LOG_AXIS_RATIO = 20.0
"""A panel whose largest plotted error is this many times its smallest gets a log y axis, so one
row orders of magnitude worse than the rest (BC on DriveLaneshift) does not flatten the others."""


def _needs_log_axis(ax) -> bool:
    ys = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()] or [np.zeros(0)])
    ys = ys[np.isfinite(ys) & (ys > 0)]
    if len(ys) and ys.max() / ys.min() > LOG_AXIS_RATIO:
        ax.set_yscale("log")
        return True
    return False


def _figure_legend(fig, axes) -> None:
    """One legend for all panels (a method has the same colour everywhere), outside the plots."""
    handles: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside right upper", fontsize=8)


def plot_tradeoff(records: Iterable[RunRecord | Mapping[str, Any]], out: Path, *, budget: str | None = None,
                  k: int = 50, stat: str = "average", methods: Sequence[str] | None = None,
                  title: str | None = None) -> Path:
    """Recovery error at K vs normalised return (mean ± s.e. both ways); one panel per (domain, split).
    ``methods``: only these methods' records (paper Fig. 12 is this plot for GSD and the offline ones)."""
    records = as_records(records)
    if k not in KS:
        from gsd_bench.runner import ConfigError

        raise ConfigError(f"--k must be one of {', '.join(map(str, KS))}, got {k}")
    if methods is not None:
        from gsd_bench.runner import ConfigError

        records = [r for r in records if r.method in set(methods)]
        if not records:
            raise ConfigError(f"no records of the methods {', '.join(methods)}")
    records, budget = _select_tier(records, budget)
    plt = _pyplot()
    cells = _cells(records)
    methods = _methods(records)
    style = _colors(methods, _reference_ranks(records))
    fig, axes = plt.subplots(1, len(cells), figsize=(4.6 * len(cells) + 1.6, 4.2), squeeze=False,
                             layout="constrained")
    for ax, ((domain, split), recs) in zip(axes[0], cells.items()):
        for m in methods:
            mine = [r for r in recs if r.label == m]
            if not mine:
                continue
            x, xe, _ = mean_se(r.normalized_return for r in mine)
            y, ye, _ = mean_se(r.recovery_error[stat][str(k)] for r in mine)
            ax.errorbar(x, y, xerr=xe or 0.0, yerr=ye or 0.0, fmt="o", capsize=3, color=style[m]["color"],
                        label=m)
            ax.annotate(m, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        log = _needs_log_axis(ax)
        ax.set_title(f"{domain} / {split}", fontsize=9)
        ax.set_xlabel("normalised return (higher is better)")
        ax.set_ylabel(f"{stat} recovery error, K = {k} (lower is better{', log scale' if log else ''})")
        ax.grid(alpha=0.3)
    _figure_legend(fig, axes)
    fig.suptitle(f"{title or 'Recovery vs task performance'} — budget tier {budget}, mean ± s.e. over seeds",
                 fontsize=10)
    return _save(fig, out)


# ---------------------------------------------------------------------------- latent figures


def _latent_dim(model: LoadedModel) -> int:
    from gsd_bench.runner import ConfigError

    m = model.method
    if not callable(getattr(m, "behaviors_for_latents", None)):
        raise ConfigError(f"method {model.job.method!r} has no behaviors_for_latents(z); latent plots need a "
                          "latent method (latent_dim and behaviors_for_latents, see the method API)")
    dim = int(getattr(m, "latent_dim", 2))
    if dim < 2:
        raise ConfigError(f"method {model.job.method!r} has latent_dim {dim}; latent maps need at least 2")
    return dim


def latent_grid(model: LoadedModel, *, extent: float = 3.0, resolution: int = 51,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Factor and normalised return of the behaviour at each latent of a resolution² grid over
    [−extent, extent]² (latent dims beyond the first two held at 0). Returns (axis, factor, return),
    the maps with shape (resolution, resolution) indexed [z1, z0]."""
    from gsd_bench.evaluator import rollout_pool

    dim = _latent_dim(model)
    axis = np.linspace(-extent, extent, resolution)
    z0, z1 = np.meshgrid(axis, axis)
    z = np.zeros((resolution * resolution, dim), dtype=np.float32)
    z[:, 0], z[:, 1] = z0.ravel(), z1.ravel()
    behaviors = model.method.behaviors_for_latents(z)
    factors, returns, _ = rollout_pool(model.spec, behaviors, len(z), seed=seed, who=f"method {model.job.method!r}")
    return axis, factors.reshape(resolution, resolution), returns.reshape(resolution, resolution)


COLOR_RADIUS = 2.0
"""Latent radius at full saturation (≈ 86 % of N(0, I) samples in 2-d lie inside it)."""


def latent_colors(z: np.ndarray, radius: float = COLOR_RADIUS) -> np.ndarray:
    """A 2-d colour wheel: hue = angle of (z0, z1), saturation = radius / ``radius`` (clipped)."""
    from matplotlib.colors import hsv_to_rgb

    z = np.asarray(z, dtype=np.float64)
    hue = (np.arctan2(z[:, 1], z[:, 0]) / (2 * np.pi)) % 1.0
    sat = np.clip(np.hypot(z[:, 0], z[:, 1]) / radius, 0.0, 1.0)
    return hsv_to_rgb(np.stack([hue, sat, np.full_like(hue, 0.9)], axis=1))


def _draw_latent_map(fig, ax, model: LoadedModel, axis, factors, returns, min_return: float) -> None:
    plt = _pyplot()
    cmap = plt.get_cmap("viridis").with_extremes(bad="white")
    lo, hi = model.spec.factor_range
    shown = np.ma.masked_where(returns < min_return, factors)
    ext = (axis[0], axis[-1], axis[0], axis[-1])
    im = ax.imshow(shown, origin="lower", extent=ext, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
    fig.colorbar(im, ax=ax, label=f"factor ω ({model.spec.factor_name})")
    ax.set_xlabel("z₀")
    ax.set_ylabel("z₁")
    failed = float(np.mean(returns < min_return))
    ax.set_title(f"{model.job.method} on {model.job.domain}/{model.job.split} (seed {model.job.seed}): "
                 f"latent → factor; white: return < {min_return:g} ({failed:.0%})", fontsize=9)


def plot_latent(checkpoint: Path, out: Path, *, extent: float = 3.0, resolution: int = 51,
                min_return: float = 0.5, seed: int = 0) -> Path:
    model = load_checkpoint(checkpoint)
    axis, factors, returns = latent_grid(model, extent=extent, resolution=resolution, seed=seed)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    _draw_latent_map(fig, ax, model, axis, factors, returns, min_return)
    return _save(fig, out)


def plot_pointmaze(checkpoint: Path, out: Path, *, n_trajectories: int = 50, extent: float = 3.0,
                   resolution: int = 51, min_return: float = 0.5, seed: int = 0) -> Path:
    """Paper Fig. 2 for any latent method trained on PointMaze."""
    from gsd_bench import demos as demos_mod
    from gsd_bench.domains.pointmaze import GOAL, START
    from gsd_bench.rollout import collect
    from gsd_bench.runner import ConfigError
    from gsd_bench.splits import check_split, test_midpoints

    model = load_checkpoint(checkpoint)
    if model.job.domain != "pointmaze":
        raise ConfigError(f"plot pointmaze needs a PointMaze checkpoint; this one is {model.job.domain!r} "
                          "(use `gsd-bench plot latent` for other domains)")
    dim = _latent_dim(model)
    axis, factors, returns = latent_grid(model, extent=extent, resolution=resolution, seed=seed)
    z = np.zeros((n_trajectories, dim), dtype=np.float32)
    z[:] = np.random.default_rng(seed).standard_normal((n_trajectories, dim))
    spec = model.spec
    ro = collect(spec.make_env(n_trajectories, seed), model.method.behaviors_for_latents(z), horizon=spec.horizon,
                 act_dim=spec.act_dim, action_low=spec.action_low, action_high=spec.action_high, seed=seed,
                 who=f"method {model.job.method!r}")
    colors = latent_colors(z)

    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.5, 10), gridspec_kw={"height_ratios": [1, 1]})
    _draw_latent_map(fig, top, model, axis, factors, returns, min_return)
    top.scatter(z[:, 0], z[:, 1], c=colors, s=18, edgecolors="k", linewidths=0.5, label="latents rolled out below")
    top.legend(fontsize=7, loc="upper right")

    demo_set = demos_mod.load("pointmaze")
    _, test_iv = check_split(model.job.split)
    labelled: set[str] = set()
    for i in range(len(demo_set.obs)):
        held_out = int(demo_set.interval[i]) in test_iv
        label = "held-out demos" if held_out else "train demos"
        bottom.plot(demo_set.obs[i, :, 0], demo_set.obs[i, :, 1], color="0.5" if held_out else "k",
                    linestyle="--" if held_out else "-", lw=0.9, alpha=0.8, zorder=3,
                    label=None if label in labelled else label)
        labelled.add(label)
    for i in range(n_trajectories):
        bottom.plot(ro.obs[i, :, 0], ro.obs[i, :, 1], color=colors[i], lw=1.3, alpha=0.9, zorder=2)
    bottom.scatter(*START, marker="o", s=80, color="tab:green", zorder=4, label="start")
    bottom.scatter(*GOAL, marker="*", s=160, color="tab:red", zorder=4, label="goal")
    want = test_midpoints(spec.factor_range, model.job.split)
    bottom.scatter(np.zeros_like(want), want, marker="x", s=70, color="tab:purple", zorder=4,
                   label="desired ω (test midpoints)")
    bottom.axvline(0.0, color="0.8", lw=0.8, zorder=1)
    bottom.set_aspect("equal")
    bottom.set_xlabel("x")
    bottom.set_ylabel("y")
    bottom.set_title(f"{n_trajectories} behaviours, z ~ N(0, I), coloured by latent (hue = angle, "
                     "saturation = radius); demos in black / grey", fontsize=9)
    bottom.legend(fontsize=7, loc="lower left")
    _draw_wheel(bottom)
    return _save(fig, out)


def _draw_wheel(ax, radius: float = COLOR_RADIUS) -> None:
    """A small colour-wheel key (z₀ right, z₁ up, full saturation at ``radius``) in a corner of ``ax``."""
    inset = ax.inset_axes([0.83, 0.74, 0.16, 0.24])
    g = np.linspace(-radius, radius, 101)
    gx, gy = np.meshgrid(g, g)
    rgb = latent_colors(np.stack([gx.ravel(), gy.ravel()], axis=1), radius).reshape(101, 101, 3)
    alpha = (np.hypot(gx, gy) <= radius).astype(float)[..., None]
    inset.imshow(np.concatenate([rgb, alpha], axis=2), origin="lower", extent=(-radius, radius, -radius, radius))
    inset.set_xticks([])
    inset.set_yticks([])
    inset.text(0.5, -0.12, f"z key (|z| = {radius:g} saturated)", transform=inset.transAxes, ha="center",
               va="top", fontsize=6)
    for s in inset.spines.values():
        s.set_visible(False)


# ------------------------------------------------------------------------------------------ CLI


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="figures: recovery, tradeoff (from records), latent, pointmaze (from a checkpoint)",
        description="Figures from run records (recovery, tradeoff, offline) or from a checkpoint (latent, pointmaze).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  gsd-bench plot recovery --results leaderboards/records --budget quick --out figures\n"
               "  gsd-bench plot offline --results leaderboards/records --budget quick --out figures\n"
               "  gsd-bench plot latent --checkpoint results/pointmaze/extrapolation/gsd/seed0.ckpt")
    sub = p.add_subparsers(dest="plot", required=True)

    s = sub.add_parser("recovery", help="recovery error vs K with standard-error bands (paper Fig. 4)")
    s.add_argument("--results", default="results", help="records folder (default: results)")
    s.add_argument("--out", default="figures", help="output folder (default: figures)")
    s.add_argument("--budget", help="budget tier (needed when the records mix tiers)")
    s.add_argument("--train", action="store_true", help="train-interval midpoints instead of test")
    s.set_defaults(func=cmd_recovery)

    s = sub.add_parser("tradeoff", help="recovery error vs normalised return (paper Fig. 5)")
    s.add_argument("--results", default="results", help="records folder (default: results)")
    s.add_argument("--out", default="figures", help="output folder (default: figures)")
    s.add_argument("--budget", help="budget tier (needed when the records mix tiers)")
    s.add_argument("--k", type=int, default=50, help="K (default: 50)")
    s.add_argument("--stat", default="average", choices=("average", "worst"))
    s.set_defaults(func=cmd_tradeoff)

    s = sub.add_parser("offline", help="paper Fig. 12: the offline baselines vs GSD (preset rows), return vs recovery error")
    s.add_argument("--results", default="results", help="records folder (default: results)")
    s.add_argument("--out", default="figures", help="output folder (default: figures)")
    s.add_argument("--budget", help="budget tier (needed when the records mix tiers)")
    s.add_argument("--k", type=int, default=50, help="K (default: 50)")
    s.add_argument("--stat", default="average", choices=("average", "worst"))
    s.add_argument("--methods", default=",".join(FIG12_METHODS),
                   help=f"comma-separated methods (default: {','.join(FIG12_METHODS)})")
    s.set_defaults(func=cmd_offline)

    for name, help_ in (("latent", "latent space coloured by the produced factor (paper Fig. 6)"),
                        ("pointmaze", "paper Fig. 2: latent map and rolled-out paths coloured by latent")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--checkpoint", required=True, help="a …/seed<N>.ckpt folder of a latent method")
        s.add_argument("--out", default="figures", help="output folder (default: figures)")
        s.add_argument("--extent", type=float, default=3.0, help="latent grid over [−E, E]² (default: 3)")
        s.add_argument("--resolution", type=int, default=51, help="grid points per axis (default: 51)")
        s.add_argument("--min-return", type=float, default=0.5,
                       help="white below this normalised return (default: 0.5)")
        s.add_argument("--seed", type=int, default=0, help="rollout / latent sampling seed (default: 0)")
        if name == "pointmaze":
            s.add_argument("--trajectories", type=int, default=50, help="paths drawn (default: 50)")
        s.set_defaults(func=cmd_latent if name == "latent" else cmd_pointmaze)


def _records(results: str) -> list[RunRecord]:
    from gsd_bench.runner import OutputError

    recs = read_records(Path(results))
    if not recs:
        raise OutputError(f"no run records under {results}; run `gsd-bench sweep … --out {results}` first")
    return recs


CHECKPOINT_FIGURES = {"latent": "latent", "pointmaze": "fig2"}
"""``gsd-bench plot`` subcommand → file-name prefix of the figure it draws from a checkpoint."""
_CHECKPOINT_FIGURE = re.compile(rf"^({'|'.join(CHECKPOINT_FIGURES.values())})-([a-z0-9_]+)-"
                                r"(interpolation|extrapolation)-(.+)-seed(\d+)$")


def _stem(checkpoint: str) -> str:
    """``<domain>-<split>-<method>-seed<N>`` of a checkpoint's figure (after its prefix)."""
    from gsd_bench.runner import JobSpec, OutputError

    try:
        job = JobSpec(**json.loads((Path(checkpoint) / "job.json").read_text()))
    except (OSError, ValueError, TypeError) as exc:
        raise OutputError(f"{checkpoint} is not a checkpoint folder (no readable job.json): {exc}") from exc
    return f"{job.domain}-{job.split}-{job.method.replace(':', '--').replace('/', '_')}-seed{job.seed}"


def parse_checkpoint_figure(stem: str) -> tuple[str, str, str, str, str] | None:
    """Inverse of the checkpoint figures' names: (subcommand, domain, split, method, seed) of
    ``<prefix>-<domain>-<split>-<method>-seed<N>``, or None for another figure."""
    m = _CHECKPOINT_FIGURE.match(stem)
    if not m:
        return None
    prefix, domain, split, method, seed = m.groups()
    plot = next(cmd for cmd, p in CHECKPOINT_FIGURES.items() if p == prefix)
    return plot, domain, split, method, seed


def cmd_recovery(args: argparse.Namespace) -> int:
    recs = _records(args.results)
    key = "train_recovery_error" if args.train else "recovery_error"
    name = "recovery-train" if args.train else "recovery"
    tier = args.budget or (sorted({r.budget for r in recs})[0] if len({r.budget for r in recs}) == 1 else None)
    path = plot_recovery(recs, Path(args.out) / f"{name}-{tier or 'all'}.png", budget=args.budget, key=key,
                         paper=load_paper())
    print(f"wrote {path}")
    return 0


def cmd_tradeoff(args: argparse.Namespace) -> int:
    recs = _records(args.results)
    tiers = sorted({r.budget for r in recs})
    tier = args.budget or (tiers[0] if len(tiers) == 1 else "all")
    path = plot_tradeoff(recs, Path(args.out) / f"tradeoff-{tier}.png", budget=args.budget, k=args.k, stat=args.stat)
    print(f"wrote {path}")
    return 0


FIG12_METHODS = ("gsd", "bc", "bc-vae", "ibc", "bet", "diffusion")
"""Paper Fig. 12's methods: GSD against the offline baselines of App. D."""


def cmd_offline(args: argparse.Namespace) -> int:
    from gsd_bench.sweep.stale import drop_stale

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


def cmd_latent(args: argparse.Namespace) -> int:
    path = plot_latent(Path(args.checkpoint), Path(args.out) / f"{CHECKPOINT_FIGURES['latent']}-{_stem(args.checkpoint)}.png",
                       extent=args.extent, resolution=args.resolution, min_return=args.min_return, seed=args.seed)
    print(f"wrote {path}")
    return 0


def cmd_pointmaze(args: argparse.Namespace) -> int:
    path = plot_pointmaze(Path(args.checkpoint), Path(args.out) / f"{CHECKPOINT_FIGURES['pointmaze']}-{_stem(args.checkpoint)}.png",
                          n_trajectories=args.trajectories, extent=args.extent, resolution=args.resolution,
                          min_return=args.min_return, seed=args.seed)
    print(f"wrote {path}")
    return 0
