"""The command lines that make records, as text: a seed list's shortest spelling and the
``gsd-bench sweep`` line for a set of jobs. Pure formatting, below everything that prints a
command (sweeps, staleness warnings, leaderboard tables), so none of those imports another."""

from __future__ import annotations

import shlex


def format_seeds(seeds: list[int]) -> str:
    """Inverse of the sweep's seed parser (``gsd_bench.sweep.parse_seeds``): [0, 1, 2, 4] → ``"0-2,4"``."""
    seeds = sorted(set(seeds))
    parts, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def sweep_command(methods: list[str], domain: str, split: str, seeds: list[int], budget: str,
                  sets: list[tuple[str, str, str]] = (), out: str | None = None) -> str:
    """The one ``gsd-bench sweep`` command line that makes records (tables print it to reproduce
    themselves, stale-record warnings to refresh one): ``sets`` are (method, key, value) as
    ``--set method:key=value``; ``--out`` when given."""
    args = ["gsd-bench", "sweep", "--methods", ",".join(dict.fromkeys(methods)), "--domains", domain, "--splits",
            split, "--seeds", format_seeds(seeds), "--budget", budget]
    for m, k, v in sets:
        args += ["--set", f"{m}:{k}={v}"]
    if out is not None:
        args += ["--out", out]
    return shlex.join(args)  # values from records are quoted: pasting the line runs one command
