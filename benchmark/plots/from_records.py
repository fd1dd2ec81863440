"""Figures drawn from run records alone: recovery error vs K (paper Fig. 4), recovery error vs
normalised return (Fig. 5; Fig. 12 is this plot for GSD and the offline baselines), and two of a
domain's own metrics against each other (Fig. 7 right: TableTennis' success rate vs k-NN entropy)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from gsd_bench.display import reference_rank
from gsd_bench.metrics import KS
from gsd_bench.plots.style import pyplot, save
from gsd_bench.records import RunRecord, as_records
from gsd_bench.statistics import mean_se

REFERENCE_GREYS = ("0.2", "0.55")
"""Line colour of the reference rows (dotted), in their order; later ones take the last grey."""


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


VARIANT_STYLES = ("-", "--", "-.", (0, (5, 1, 1, 1)))
"""Line styles of one method's rows (presets, tuned selections, ``--set`` variants), in legend order."""


def method_colour(method: str):
    """One colour per method in every figure: the registered methods (reference rows aside) take
    the 20-colour palette's places in name order; any other method a place from its name's hash."""
    import zlib

    from gsd_bench.plugins import registered

    plt = pyplot()
    palette = plt.get_cmap("tab20")
    names = [n for n in registered() if reference_rank(n) is None]
    if method in names:
        return palette(names.index(method) % 20)
    return palette(zlib.crc32(method.encode()) % 20)


def _colors(labels: list[str], ranks: Mapping[str, int], method_of: Mapping[str, str]) -> dict[str, Any]:
    """Each row label's line: reference rows grey and dotted; a method's colour fixed by its name,
    its variants told apart by line style."""
    out = {m: dict(color=REFERENCE_GREYS[min(ranks[m], len(REFERENCE_GREYS) - 1)], linestyle=":")
           for m in labels if m in ranks}
    seen: dict[str, int] = {}
    for label in labels:
        if label in ranks:
            continue
        method = method_of.get(label, label)
        k = seen.get(method, 0)
        seen[method] = k + 1
        out[label] = dict(color=method_colour(method), linestyle=VARIANT_STYLES[k % len(VARIANT_STYLES)])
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
    plt = pyplot()
    cells = _cells(records)
    methods = _methods(records)
    style = _colors(methods, _reference_ranks(records), {r.label: r.method for r in records})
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
    return save(fig, out)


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

    def labels(ax) -> tuple[str, str]:
        log = _needs_log_axis(ax)
        return ("normalised return (higher is better)",
                f"{stat} recovery error, K = {k} (lower is better{', log scale' if log else ''})")

    fig = _scatter_panels(records, lambda r: r.normalized_return, lambda r: r.recovery_error[stat][str(k)], labels)
    fig.suptitle(f"{title or 'Recovery vs task performance'} — budget tier {budget}, mean ± s.e. over seeds",
                 fontsize=10)
    return save(fig, out)


def _scatter_panels(records: list[RunRecord], x_of, y_of, labels,
                    missing: Mapping[tuple[str, str], Mapping[tuple[str, str], int]] | None = None):
    """One panel per (domain, split): each method's mean ± s.e. over seeds of (x_of, y_of), named
    beside its point; ``labels(ax)`` → (x label, y label), asked once the points are drawn;
    ``missing`` (``_missing``): seeds that could not be drawn, named at the panel's foot and
    counted beside their method's point ("(n=3 of 5)")."""
    plt = pyplot()
    cells = _cells(records)
    methods = _methods(records)
    style = _colors(methods, _reference_ranks(records), {r.label: r.method for r in records})
    fig, axes = plt.subplots(1, len(cells), figsize=(4.6 * len(cells) + 1.6, 4.2), squeeze=False,
                             layout="constrained")
    for ax, ((domain, split), recs) in zip(axes[0], cells.items()):
        for m in methods:
            mine = [r for r in recs if r.label == m]
            if not mine:
                continue
            x, xe, _ = mean_se(x_of(r) for r in mine)
            y, ye, _ = mean_se(y_of(r) for r in mine)
            ax.errorbar(x, y, xerr=xe or 0.0, yerr=ye or 0.0, fmt="o", capsize=3, color=style[m]["color"],
                        label=m)
            lacking = sum(n for (label, _), n in (missing or {}).get((domain, split), {}).items() if label == m)
            name = f"{m} (n={len(mine)} of {len(mine) + lacking})" if lacking else m
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        xlabel, ylabel = labels(ax)
        notes = _foot_lines((missing or {}).get((domain, split), {}))
        if notes:
            ax.text(0.02, 0.02, "\n".join(notes), transform=ax.transAxes, fontsize=7, va="bottom",
                    color="0.35")
        ax.set_title(f"{domain} / {split}", fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    _figure_legend(fig, axes)
    return fig


def _missing(records: list[RunRecord], x: str, y: str, budget: str) -> dict[tuple[str, str], dict[tuple[str, str], int]]:
    """Per (domain, split): how many seeds of each (method, metric lacked) of ``budget`` hold only
    one of the two metrics, which a scatter cannot draw (TableTennis leaves its entropy out where
    < 2 latents succeed)."""
    missing: dict[tuple[str, str], dict[tuple[str, str], int]] = defaultdict(lambda: defaultdict(int))
    for r in records:
        if r.budget == budget and (x in r.extra_metrics) != (y in r.extra_metrics):
            lacked = y if x in r.extra_metrics else x
            missing[(r.domain, r.split)][(r.label, lacked.replace("_", " "))] += 1
    return missing


def _foot_lines(missing: Mapping[tuple[str, str], int]) -> list[str]:
    """One panel's ``_missing`` as lines for its foot, so that a method never vanishes unsaid."""
    return [f"not shown: {m}, {n} seed{'s' if n > 1 else ''} without {what}" for (m, what), n in sorted(missing.items())]


def plot_metrics(records: Iterable[RunRecord | Mapping[str, Any]], out: Path, *, x: str, y: str,
                 budget: str | None = None) -> Path:
    """Two of the domains' ``extra_metrics`` against each other, mean ± s.e. over seeds per method;
    one panel per (domain, split) whose records hold both. Paper Fig. 7 (right) is
    ``x="knn_entropy", y="success_rate"`` on TableTennis."""
    from gsd_bench.runner import ConfigError

    every = as_records(records)
    records = [r for r in every if x in r.extra_metrics and y in r.extra_metrics]
    if not records:
        raise ConfigError(f"no records hold both extra metrics {x!r} and {y!r}")
    records, budget = _select_tier(records, budget)
    fig = _scatter_panels(records, lambda r: r.extra_metrics[x], lambda r: r.extra_metrics[y],
                          lambda ax: (x.replace("_", " "), y.replace("_", " ")), _missing(every, x, y, budget))
    fig.suptitle(f"{y} vs {x} — budget tier {budget}, mean ± s.e. over seeds", fontsize=10)
    return save(fig, out)


CURVE_PANELS = (
    ("test K=10", lambda p: p["test"]["10"], "test avg recovery error, K = 10"),
    ("test K=50", lambda p: p["test"]["50"], "test avg recovery error, K = 50"),
    ("train K=10", lambda p: p["train"]["10"], "train avg recovery error, K = 10"),
    ("return", lambda p: p["normalized_return"], "normalised return"),
    ("demo MAE", lambda p: (p.get("demo_reproduction") or {}).get("mae"), "demo reproduction: |ω(z^ξ) − ω_demo|"),
    ("log-q gain", lambda p: p.get("log_q_gain"), "decoder log-q gain (nats)"),
    ("λ", lambda p: p.get("lambda_final"), "λ (GSD)"),
)
"""The learning-curve figure's columns: (short name, value of a curve point, axis label)."""


def plot_curves(records: Iterable[RunRecord | Mapping[str, Any]], out: Path, *, budget: str | None = None,
                methods: Sequence[str] | None = None) -> Path:
    """Each online record's learning curve (``curve``: env steps against the scores at 10 points of
    its budget), mean ± s.e. band over seeds per method; one row per (domain, split)."""
    from gsd_bench.runner import ConfigError

    records = [r for r in as_records(records) if r.extra.get("curve")
               and (methods is None or r.method in methods)]
    if not records:
        raise ConfigError("no record of these has a learning curve (online runs record one: `gsd-bench evaluate "
                          "--method gsd`)")
    records, budget = _select_tier(records, budget)
    plt = pyplot()
    cells, names = _cells(records), _methods(records)
    style = _colors(names, _reference_ranks(records), {r.label: r.method for r in records})
    panels = [p for p in CURVE_PANELS if any(p[1](pt) is not None for r in records for pt in r.extra["curve"])]
    fig, axes = plt.subplots(len(cells), len(panels), figsize=(3.2 * len(panels), 2.9 * len(cells)), squeeze=False,
                             layout="constrained")
    for row, ((domain, split), recs) in enumerate(cells.items()):
        for col, (name, value, label) in enumerate(panels):
            ax = axes[row, col]
            for m in names:
                by_steps: dict[int, list[float]] = defaultdict(list)
                mine = [r for r in recs if r.label == m]
                for r in mine:
                    for pt in r.extra["curve"]:
                        v = value(pt)
                        if v is not None:
                            by_steps[int(pt["env_steps"])].append(float(v))
                if not by_steps:
                    continue
                steps = sorted(by_steps)
                stats = [mean_se(by_steps[s]) for s in steps]
                mean, se = np.array([s[0] for s in stats]), np.array([s[1] or 0.0 for s in stats])
                ax.plot(steps, mean, marker="o", ms=2.5, label=f"{m} (n={len(mine)})", **style[m])
                ax.fill_between(steps, mean - se, mean + se, color=style[m]["color"], alpha=0.2, lw=0)
            if name == "λ" and ax.has_data():
                ax.set_yscale("log")
            ax.set_title(f"{domain} / {split} — {name}", fontsize=8)
            ax.set_xlabel("env steps", fontsize=8)
            ax.set_ylabel(label, fontsize=7)
            ax.grid(alpha=0.3)
    _figure_legend(fig, axes)
    pools = sorted({pt["pool_size"] for r in records for pt in r.extra["curve"]})
    fig.suptitle(f"Learning curves — budget tier {budget}, mean ± s.e. over seeds (pool of "
                 f"{'/'.join(map(str, pools))} behaviours per point)", fontsize=10)
    return save(fig, out)
