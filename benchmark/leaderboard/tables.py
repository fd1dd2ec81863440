"""Records to tables: one ``Table`` per (domain, split, budget tier), one ``Row`` per (method,
overrides, selection), each cell a mean ± s.e. over seeds, with the paper's number where it has one."""

from __future__ import annotations

import functools
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from gsd_bench.display import reference_rank
from gsd_bench.metrics import KS
from gsd_bench.records import RunRecord, as_records, numerics_mode, read_records
from gsd_bench.statistics import mean_se

if TYPE_CHECKING:
    from gsd_bench.domains.base import ExtraMetric

TIER_ORDER = ("paper", "quick", "smoke")


def load_records(results: Path, *, warn: Callable[[str], None] | None = None) -> list[RunRecord]:
    """Every run record under ``results`` (``gsd_bench.records.load_records``); each file left
    out is reported through ``warn`` (default: stderr)."""
    return read_records(results, warn=warn)


@dataclass(frozen=True)
class Column:
    id: str
    """CSV column name."""
    label: str
    """Markdown header."""
    get: Callable[[RunRecord], float | None]
    lower_is_better: bool = True
    paper: tuple[str, int] | None = None
    """(statistic, K) of the paper's cell this column matches, if any."""
    kind: str = "metric"
    """``metric`` (mean ± s.e., best bolded), ``plain`` (mean ± s.e.), ``flag`` (how many seeds
    are flagged, of n), ``count`` (integer mean) or ``seconds``."""
    decimals: int | None = None
    """Decimals of a ``metric`` or ``plain`` cell (None: ``display.decimals`` of the mean)."""


def _recovery(key: str, stat: str, k: int) -> Callable[[RunRecord], float | None]:
    train = key == "train_recovery_error"
    return lambda r: r.error(stat, k, train=train)


def recovery_columns(prefix: str, key: str, *, paper: bool) -> list[Column]:
    return [Column(f"{prefix}_{stat}_k{k}", f"{'avg' if stat == 'average' else stat} K={k}",
                   _recovery(key, stat, k), paper=(stat, k) if paper else None)
            for stat in ("average", "worst") for k in KS]


@functools.cache
def declared_metrics(domain: str) -> dict[str, ExtraMetric]:
    """The domain's ``DomainSpec.extra_metric_info`` by name (none for a domain not registered
    here, e.g. records of a domain from another install)."""
    from gsd_bench.domains import UnknownDomainError, get_domain

    try:
        return {m.name: m for m in get_domain(domain).extra_metric_info}
    except UnknownDomainError:
        return {}


def main_columns(extras: list[str], domain: str | None = None) -> list[Column]:
    """Test recovery error, return, the domain's extra metrics (their direction and format as the
    domain declares them; an undeclared one is better high), collapse flags, cost."""
    cols = recovery_columns("test", "recovery_error", paper=True)
    cols.append(Column("normalized_return", "return", lambda r: r.normalized_return, lower_is_better=False))
    declared = declared_metrics(domain) if extras and domain else {}
    for name in extras:
        info = declared.get(name)
        cols.append(Column(name, (info.label if info and info.label else name.replace("_", " ")),
                           lambda r, n=name: r.extra_metrics.get(n),
                           lower_is_better=bool(info and info.lower_is_better),
                           decimals=info.decimals if info else None))
    cols.append(COLLAPSED)
    cols.append(NOT_PINNED)
    cols.append(DIRTY)
    cols.append(Column("env_steps", "env steps", lambda r: r.env_steps, kind="count"))
    cols.append(Column("wall_time_s", "wall s", lambda r: r.wall_time_s, kind="seconds"))
    return cols


def _collapsed(rec: RunRecord) -> float | None:
    flag = rec.factor_spread.get("collapsed")
    return None if flag is None else float(bool(flag))


COLLAPSED = Column("collapsed", "collapsed", _collapsed, kind="flag")
"""Seeds whose pool's 5–95 % factor range is below ``metrics.COLLAPSE_FRACTION`` of |Ω|."""


def is_dirty(rec: RunRecord) -> bool:
    """Made from an uncommitted tree: its code cannot be checked out again."""
    return bool(rec.git_commit) and str(rec.git_commit).endswith("-dirty")


DIRTY = Column("dirty_tree", "dirty tree", lambda r: float(is_dirty(r)), kind="flag")
"""Seeds made from an uncommitted tree (shown only with ``--allow-dirty``)."""

NOT_PINNED = Column("not_pinned", "not pinned", lambda r: float(numerics_mode(r) != "pinned"), kind="flag")
"""Seeds made without pinned numerics (native, defeated, or unrecorded): bit for bit only on their own CPU kind."""


def diagnostic_columns() -> list[Column]:
    """What a method's training did inside (``diagnostics``) and how diverse its pool is
    (``factor_spread``): a dead diversity term shows as a log-q gain near 0 and collapsed seeds."""
    def diag(key: str) -> Callable[[RunRecord], float | None]:
        return lambda r: r.diagnostics.get(key)

    def spread(key: str) -> Callable[[RunRecord], float | None]:
        return lambda r: r.factor_spread.get(key)

    return [
        Column("log_q_gain", "log-q gain (nats)", diag("log_q_gain"), kind="plain"),
        Column("decoder_log_q", "log q", diag("decoder_log_q"), kind="plain"),
        Column("lambda_final", "λ final", diag("lambda_final"), kind="plain"),
        Column("lambda_max", "λ max", diag("lambda_max"), kind="plain"),
        Column("constraint_violation", "violated pairs", diag("constraint_violation"), kind="plain"),
        Column("factor_std", "ω̂ std", spread("std"), kind="plain"),
        Column("range_90_fraction", "ω̂ 5–95 % / Ω width", spread("range_90_fraction"), kind="plain"),
        # its own id: the App. E.2 `knn_entropy` of a domain's extra metrics is a main-table column
        Column("spread_knn_entropy", "ω̂ k-NN entropy", spread("knn_entropy"), kind="plain"),
        COLLAPSED,
    ]


@dataclass
class Row:
    method: str
    overrides: dict[str, str]
    records: list[RunRecord]
    stats: dict[str, tuple[float, float | None, int]] = field(default_factory=dict)
    paper: dict[str, tuple[float, float]] = field(default_factory=dict)
    selection: str | None = None
    """The tuning rule that selected this row's config (``gsd-bench tune``), if any."""

    @property
    def seeds(self) -> list[int]:
        return sorted(r.seed for r in self.records)

    @property
    def label(self) -> str:
        opts = ", ".join(f"{k}={v}" for k, v in sorted(self.overrides.items()))
        rule, _, scored = (self.selection or "").partition(", ")
        name = f"{self.method} [{rule}-selected{', ' + scored if scored else ''}]" if self.selection else self.method
        return f"{name} ({opts})" if opts else name


@dataclass
class Table:
    domain: str
    split: str
    budget: str
    rows: list[Row]
    columns: list[Column]
    train_columns: list[Column]
    diagnostic_columns: list[Column] = field(default_factory=list)

    @property
    def records(self) -> list[RunRecord]:
        return [r for row in self.rows for r in row.records]


def _sort_key(row: Row) -> tuple:
    rank = reference_rank(row.method)
    if rank is not None:
        return (0, rank, 0.0, row.label)
    headline = row.stats.get("test_average_k50", (math.inf,))[0]
    return (1, 0, headline, row.label)


def build_tables(records: list[RunRecord], paper: dict | None = None) -> list[Table]:
    """Group records by (domain, split, budget tier) and (method, overrides); aggregate over seeds.
    Record dicts are validated into ``RunRecord``s first."""
    paper = paper or {}
    groups: dict[tuple[str, str, str], dict[tuple[str, str], list[RunRecord]]] = defaultdict(lambda: defaultdict(list))
    for rec in as_records(records):
        sig = json.dumps([rec.overrides, rec.selection], sort_keys=True)
        groups[(rec.domain, rec.split, rec.budget)][(rec.method, sig)].append(rec)
    tables = []
    for (domain, split, budget), by_method in groups.items():
        extras = sorted({k for recs in by_method.values() for r in recs for k in r.extra_metrics})
        columns = main_columns(extras, domain)
        train_columns = recovery_columns("train", "train_recovery_error", paper=False)
        diag_columns = diagnostic_columns()
        rows = []
        for (method, sig), recs in by_method.items():
            overrides, selected = json.loads(sig)
            row = Row(method=method, overrides=overrides, records=sorted(recs, key=lambda r: r.seed),
                      selection=selected)
            for col in columns + train_columns + diag_columns:
                values = [v for v in (col.get(r) for r in recs) if v is not None]
                if values:
                    row.stats[col.id] = mean_se(values)
                if col.paper and not row.overrides and not row.selection:
                    cell = paper.get((domain, split, col.paper[0], method, col.paper[1]))
                    if cell is not None:
                        row.paper[col.id] = cell
            rows.append(row)
        rows.sort(key=_sort_key)
        tables.append(Table(domain, split, budget, rows, columns, train_columns, diag_columns))
    tier_rank = {t: i for i, t in enumerate(TIER_ORDER)}
    tables.sort(key=lambda t: (t.domain, t.split, tier_rank.get(t.budget, len(TIER_ORDER)), t.budget))
    return tables
