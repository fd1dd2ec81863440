"""``gsd-bench leaderboard``: Markdown and CSV tables, one per (domain, split), from run records only.

Every number in a table is a mean ± standard error over the seeds of real run records (s.e. =
sample std (ddof 1) / √n; one seed → no ±). Records of different budget tiers are never pooled:
each tier gets its own table. Where the paper (App. H, ``data/paper-recovery-errors.csv``)
reports the same cell — domain, split, average/worst, method, K — its number is shown in a
``paper`` row under ours. Each table states its tier, pool size, seeds, commits, package versions
and the commands that reproduce it. Records made with another config than their method's current
preset (stale, e.g. from before a preset changed) are left out with a warning
(``--include-stale`` keeps them).

Output (``--out``, default ``leaderboards``)::

    README.md                  index of the tables and figures
    <domain>-<split>.md/.csv   the tables (CSV: one row per budget tier × method)
    figures/*.png              recovery error vs K, recovery vs return (``gsd_bench.plots``)

The rooms, each doing one job (data flows one way: records → tables → text → files; lower rooms
never import higher ones, and the figures come from ``gsd_bench.plots``, which knows no tables):

============  ==================================================================================
``tables``    records → ``Table``/``Row``/``Column``: grouping and mean ± s.e. per cell
``commands``  the commands that reproduce a table (``sweep_command``, ``reproduce_commands``, …)
``render``    tables → Markdown pages, CSVs and the index
``write``     ``write_leaderboards``: a records folder → the output folder
``compare``   ``write_comparison``: a re-run's records against the same jobs' records (``gsd-bench compare``)
``cli``       ``add_parser``, ``cmd_leaderboard`` and ``cmd_compare``
============  ==================================================================================
"""

from __future__ import annotations

from gsd_bench.leaderboard.cli import add_parser, cmd_compare, cmd_leaderboard
from gsd_bench.leaderboard.commands import (checkpoint_figure_command, leaderboard_command, records_root,
                                            reproduce_commands, sweep_command)
from gsd_bench.leaderboard.render import GENERATED, fmt_cell, markdown_table, render_csv, render_index, render_markdown
from gsd_bench.leaderboard.tables import (COLLAPSED, TIER_ORDER, Column, Row, Table, build_tables, declared_metrics,
                                          diagnostic_columns, load_records, main_columns, recovery_columns)
from gsd_bench.leaderboard.write import write_leaderboards
from gsd_bench.staleness import drop_stale  # re-exported: tables and figures share it

__all__ = [
    "COLLAPSED", "GENERATED", "TIER_ORDER", "Column", "Row", "Table", "add_parser", "build_tables",
    "checkpoint_figure_command", "cmd_compare", "cmd_leaderboard", "declared_metrics", "diagnostic_columns", "drop_stale",
    "fmt_cell", "leaderboard_command", "load_records", "main_columns", "markdown_table", "records_root",
    "recovery_columns", "render_csv", "render_index", "render_markdown", "reproduce_commands", "sweep_command",
    "write_leaderboards",
]
