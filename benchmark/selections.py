"""Leaderboard rows chosen by ``gsd-bench tune``: which records enter the tables as selected
points, the tuning-grid table, and the ``tune`` command that reproduces them."""

from __future__ import annotations

import dataclasses
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from gsd_bench.display import fmt
from gsd_bench.records import RunRecord

if TYPE_CHECKING:
    from gsd_bench.leaderboard import Row


def tuning_root(row: Row, records_dir: str) -> str:
    """The ``gsd-bench tune --out`` folder of a selected row (``<root>/<point>/<domain>/…``)."""
    from gsd_bench.tuning_rules import FRESH_FOLDER

    root = row.records[0].path.parents[4]
    if root.name == FRESH_FOLDER:  # <root>/fresh/<point>/<domain>/…
        root = root.parent
    for base in (Path(records_dir), Path(records_dir).resolve()):
        try:
            return f"{records_dir}/{root.relative_to(base).as_posix()}"
        except ValueError:
            continue
    return root.as_posix()


def apply_selections(records: list[RunRecord], results: Path,
                     *, warn: Callable[[str], None] | None = None
                     ) -> tuple[list[RunRecord], list[dict], list[RunRecord]]:
    """Records under a ``gsd-bench tune`` folder (one with ``selection.json``) enter the tables only
    as the points their rules selected, one copy per rule (its ``selection`` set to the rule); all
    of them are the grid. Returns (records for the tables, the selection entries, the grid's records)."""
    from gsd_bench.tuning_rules import SELECTION_FILE, TuneError, load_selection

    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    roots, entries, grid = [], [], []
    for path in sorted(Path(results).rglob(SELECTION_FILE)):
        try:
            found = load_selection(path)
        except TuneError as exc:
            warn(str(exc))
            continue
        roots.append(path.parent.resolve())
        entries += [dict(e, _root=str(path.parent)) for e in found]
    from gsd_bench.commandlines import format_seeds
    from gsd_bench.tuning_rules import FRESH_FOLDER

    out, by_entry, fresh_by_entry = [], defaultdict(list), defaultdict(list)
    for rec in records:
        where = rec.path.resolve() if rec.path is not None else None
        root = None if where is None else next((r for r in roots if r in where.parents), None)
        if root is None:
            out.append(rec)
            continue
        fresh = where.relative_to(root).parts[0] == FRESH_FOLDER
        if not fresh:
            grid.append(rec)
        for i, e in enumerate(entries):
            if (Path(e["_root"]).resolve() == root and (e["method"], e["domain"], e["split"], e["budget"])
                    == (rec.method, rec.domain, rec.split, rec.budget)
                    and e["overrides"] == rec.overrides):
                if not fresh:
                    by_entry[i].append(dataclasses.replace(rec, selection=e["rule"]))
                elif rec.seed not in (e.get("seeds") or []):
                    label = f"{e['rule']}, fresh seeds (selected on {format_seeds(e.get('seeds') or [])})"
                    fresh_by_entry[i].append(dataclasses.replace(rec, selection=label))
    for i in range(len(entries)):  # a selected row is scored on fresh seeds where they exist
        out += fresh_by_entry[i] or by_entry[i]
    return out, entries, grid


def tuning_table(entries: list[dict], grid: list[RunRecord], domain: str, split: str,
                 budget: str) -> str | None:
    """The whole tuning grid of one table, from its records: every point's mean errors, return
    and diagnostics over seeds, and which rule selected it."""
    from gsd_bench.tuning_rules import score_points

    mine = [e for e in entries if (e["domain"], e["split"], e["budget"]) == (domain, split, budget)]
    if not mine:
        return None
    chosen: dict[tuple[str, str], list[str]] = defaultdict(list)
    for e in mine:
        chosen[(e["method"], json.dumps(e["overrides"], sort_keys=True))].append(e["rule"])
    scores = score_points(r for r in grid if (r.domain, r.split, r.budget) == (domain, split, budget))
    lines = ["| method | point | seeds | train avg K=10 | test avg K=10 | return | log-q gain | λ max | violated pairs "
             "| collapsed | selected by |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for (method, *_), points in sorted(scores.items()):
        for p in points:
            opts = ", ".join(f"{k}={v}" for k, v in sorted(p.overrides.items())) or "preset"
            rules = ", ".join(chosen.get((method, json.dumps(p.overrides, sort_keys=True)), [])) or ""
            lines.append(f"| `{method}` | {opts} | {len(p.seeds)} | {fmt(p.train_k10)} | {fmt(p.test_k10)} "
                         f"| {fmt(p.normalized_return)} | {fmt(p.log_q_gain)} | {fmt(p.lambda_max)} "
                         f"| {fmt(p.constraint_violation)} | {p.collapsed}/{len(p.seeds)} | {rules} |")
    return "\n".join(lines)
