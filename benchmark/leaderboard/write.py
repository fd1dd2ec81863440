"""Records folder to leaderboard folder: load and filter the records, build the tables, write every
page, CSV and figure (drawn through ``gsd_bench.plots``) and the index, each file atomically."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from gsd_bench.leaderboard.render import render_csv, render_index, render_markdown
from gsd_bench.leaderboard.tables import Table, build_tables, is_dirty, load_records
from gsd_bench.records import load_paper
from gsd_bench.staleness import drop_stale


ALLOW_DIRTY_ENV = "GSD_BENCH_ALLOW_DIRTY"


def write_leaderboards(results: Path, out: Path, *, paper_csv: Path | None = None, figures: bool = True,
                       records_label: str | None = None, out_label: str | None = None,
                       include_stale: bool = False, allow_dirty: bool | None = None) -> list[Path]:
    """Write every table, its CSV, the figures and the index; returns the paths written.
    Stale records (see ``drop_stale``) are left out unless ``include_stale``; records made from
    an uncommitted tree (``git_commit`` ``…-dirty``) are refused, nothing written, unless
    ``allow_dirty`` (the tables count them per row and the index says so; None: the environment's
    ``GSD_BENCH_ALLOW_DIRTY=1``, for a developer's work in progress and the test suite)."""
    import os

    if allow_dirty is None:
        allow_dirty = os.environ.get(ALLOW_DIRTY_ENV) == "1"
    from gsd_bench.io import atomic_write_bytes

    results, out = Path(results), Path(out)
    records_label = records_label or results.as_posix()
    out_label = out_label or out.as_posix()
    records = load_records(results)
    if not include_stale:
        records = drop_stale(records)
    from gsd_bench.selections import apply_selections

    records, selections, grid_records = apply_selections(records, results)
    if not records:
        raise FileNotFoundError(f"no run records under {results}; run `gsd-bench sweep … --out {results}` first")
    dirty = [r for r in records if is_dirty(r)]
    if dirty and not allow_dirty:
        from gsd_bench.runner import ConfigError

        raise ConfigError(f"{len(dirty)} of {len(records)} records were made from an uncommitted tree (git_commit "
                          f"…-dirty), e.g. {dirty[0].path}: their code cannot be checked out. Re-make them from a "
                          f"clean checkout, or pass --allow-dirty to show them, counted per row as 'dirty tree'")
    paper = load_paper(paper_csv)
    tables = build_tables(records, paper)
    by_cell: dict[tuple[str, str], list[Table]] = defaultdict(list)
    for t in tables:
        by_cell[(t.domain, t.split)].append(t)
    written, files = [], []
    for (domain, split), cell_tables in sorted(by_cell.items()):
        stem = f"{domain}-{split}"
        md = render_markdown(domain, split, cell_tables, paper, records_label, out_label, selections, grid_records)
        for path, text in ((out / f"{stem}.md", md), (out / f"{stem}.csv", render_csv(cell_tables))):
            atomic_write_bytes(path, text.encode())
            written.append(path)
        files.append((stem, md, cell_tables))
    figs: list[Path] = []
    if figures:
        from gsd_bench.plots import plot_recovery, plot_tradeoff

        fig_dir = out / "figures"
        for tier in dict.fromkeys(t.budget for t in tables):
            figs.append(plot_recovery(records, fig_dir / f"recovery-{tier}.png", budget=tier, paper=paper))
            figs.append(plot_tradeoff(records, fig_dir / f"tradeoff-{tier}.png", budget=tier))
    listed = sorted(set(figs) | set((out / "figures").glob("*.png")))
    index = out / "README.md"
    atomic_write_bytes(index, render_index(files, listed, out, records_label, out_label,
                                           from_records=set(figs), dirty=len(dirty)).encode())
    return [*written, *figs, index]
