"""The commands a leaderboard prints to reproduce itself: the sweeps and tunes behind a table, the
leaderboard over the records, and the ``gsd-bench plot`` that redraws a checkpoint's figure."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path

from gsd_bench.leaderboard.tables import Row, Table


def sweep_command(table: Table, rows: list[Row], *, out: str | None = None) -> str:
    """The ``gsd-bench sweep`` that makes ``rows`` of ``table`` (rows sharing seeds): their methods
    in order, every row's overrides as ``--set method:key=value``, and ``--out`` when given."""
    from gsd_bench.commandlines import sweep_command as command

    return command([r.method for r in rows], table.domain, table.split, rows[0].seeds, table.budget,
                   [(r.method, k, v) for r in rows for k, v in sorted(r.overrides.items())], out)


def leaderboard_command(records_dir: str, out_dir: str, *, allow_dirty: bool = False) -> str:
    return f"gsd-bench leaderboard --results {records_dir} --out {out_dir}" + (" --allow-dirty" if allow_dirty else "")


def records_root(table: Table, records_dir: str) -> str:
    """The folder the table's records were swept into (``--out`` of their sweep).

    A record lives at ``<out>/<domain>/<split>/<method>/seed<N>.json`` and one folder holds one
    record per (domain, split, method, seed), so tiers other than the default one are swept into a
    sub-folder of ``records_dir`` (e.g. ``leaderboards/records/paper``); ``records_dir`` itself
    when the records are spread over several."""
    roots = {r.path.parents[3] for row in table.rows if not row.selection
             for r in row.records if r.path is not None}
    if len(roots) != 1:
        return records_dir
    try:
        rel = roots.pop().relative_to(records_dir)
    except ValueError:
        return records_dir
    return records_dir if rel == Path(".") else f"{records_dir}/{rel.as_posix()}"


def reproduce_commands(table: Table, records_dir: str, out_dir: str, sweep_out: str) -> list[str]:
    """One ``gsd-bench sweep`` per group of rows sharing seeds and overrides into ``sweep_out``
    (the folder the records are in, ``records_root``), then the leaderboard over ``records_dir``."""
    from gsd_bench.commandlines import format_seeds

    groups: dict[tuple[str, str], list[Row]] = defaultdict(list)
    tuned: dict[tuple[str, str], list[str]] = defaultdict(list)
    for row in table.rows:
        if row.selection:
            from gsd_bench.selections import tuning_root

            root = tuning_root(row, records_dir)
            picked = re.search(r"fresh seeds \(selected on ([0-9,-]*)\)", row.selection)
            seeds = (f"{picked.group(1)} --fresh-seeds {format_seeds(row.seeds)}" if picked
                     else format_seeds(row.seeds))
            if row.method not in tuned[(root, seeds)]:
                tuned[(root, seeds)].append(row.method)
            continue
        groups[(format_seeds(row.seeds), json.dumps(row.overrides, sort_keys=True))].append(row)
    cmds = [sweep_command(table, rows, out=sweep_out) for _, rows in sorted(groups.items())]
    for (root, seeds), methods in sorted(tuned.items()):
        cmds.append(f"gsd-bench tune --methods {','.join(methods)} --domains {table.domain} --splits {table.split} "
                    f"--seeds {seeds} --budget {table.budget} --out {root}")
    cmds.append(leaderboard_command(records_dir, out_dir))
    return cmds


def checkpoint_figure_command(fig: Path, records_dir: str, out_dir: str) -> str | None:
    """The ``gsd-bench plot`` command that redraws a latent figure from its (uncommitted) checkpoint."""
    from gsd_bench.plots import parse_checkpoint_figure

    parsed = parse_checkpoint_figure(fig.stem)
    if parsed is None:
        return None
    plot, domain, split, method, seed = parsed
    return (f"gsd-bench plot {plot} --checkpoint {records_dir}/{domain}/{split}/{method}/seed{seed}.ckpt "
            f"--out {out_dir}/figures")
