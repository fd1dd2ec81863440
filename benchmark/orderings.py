"""Leaderboard sections on how sure an ordering is: bootstrap intervals per row and the
probability-of-improvement matrices (``gsd_bench.statistics`` does the statistics)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gsd_bench.display import fmt, fmt_pm, is_reference

if TYPE_CHECKING:
    from gsd_bench.leaderboard import Column, Row, Table

HEADLINE_KS = (10, 50)


def seed_values(row: Row, col_id: str, columns: list[Column]) -> list[float]:
    col = next(c for c in columns if c.id == col_id)
    return [float(v) for v in (col.get(r) for r in row.records) if v is not None]


def interval_table(table: Table) -> str:
    """Mean, s.e. and the 95 % bootstrap interval over seeds of the test-average error."""
    from gsd_bench.statistics import bootstrap_ci

    ids = [f"test_average_k{k}" for k in HEADLINE_KS]
    lines = ["| method | seeds | " + " | ".join(f"avg K={k}: mean ± s.e. | 95 % CI" for k in HEADLINE_KS) + " |",
             "|---|---:|" + "---:|---|" * len(HEADLINE_KS)]
    for row in table.rows:
        cells = []
        for col_id in ids:
            values = seed_values(row, col_id, table.columns)
            if not values:
                cells += ["–", "–"]
                continue
            ci = bootstrap_ci(values)
            cells += [fmt_pm(*row.stats[col_id][:2]), "–" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]"]
        lines.append(f"| `{row.label}` | {len(row.seeds)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def improvement_matrix(table: Table, column: Column, selection: str | None = None) -> str | None:
    """P(row's method is better on ``column`` than the column's method — lower or higher, as the
    column declares), over seed pairs, with its 95 % bootstrap interval; *better*/*worse* when the
    interval excludes 0.5. Rows are compared only with rows chosen the same way (``selection``:
    None = the presets, else a rule)."""
    from gsd_bench.statistics import improvement_ci, verdict

    lower = column.lower_is_better
    candidates = [r for r in table.rows if not is_reference(r.method) and r.selection == selection]
    values = {id(r): seed_values(r, column.id, table.columns) for r in candidates}
    rows = [r for r in candidates if len(values[id(r)]) >= 2]
    if len(rows) < 2:
        return None
    lines = [f"| P(row {'<' if lower else '>'} column) | " + " | ".join(f"`{r.label}`" for r in rows) + " |",
             "|---|" + "---|" * len(rows)]
    for a in rows:
        cells = []
        for b in rows:
            if a is b:
                cells.append("")
                continue
            ci = improvement_ci(values[id(a)], values[id(b)], lower_is_better=lower)
            v = verdict(ci)
            text = f"{ci[0]:.2f} [{ci[1]:.2f}, {ci[2]:.2f}]"
            cells.append(f"**{text} {v}**" if v != "n.s." else f"{text} n.s.")
        lines.append(f"| `{a.label}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)
