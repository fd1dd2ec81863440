"""Records folder to leaderboard folder: load and filter the records, build the tables, write every
page, CSV and figure (drawn through ``gsd_bench.plots``) and the index, each file atomically."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from gsd_bench.leaderboard.render import render_csv, render_index, render_markdown
from gsd_bench.leaderboard.tables import Table, build_tables, load_records
from gsd_bench.records import load_paper
from gsd_bench.staleness import drop_stale


def write_leaderboards(results: Path, out: Path, *, paper_csv: Path | None = None, figures: bool = True,
                       records_label: str | None = None, out_label: str | None = None,
                       include_stale: bool = False) -> list[Path]:
    """Write every table, its CSV, the figures and the index; returns the paths written.
    Stale records (see ``drop_stale``) are left out unless ``include_stale``."""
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
                                           from_records=set(figs)).encode())
    return [*written, *figs, index]
