"""``gsd-bench tune``: the paper's tuning protocol (App. C.3) as a feature.

Each method's sweep lists come from its domain preset (``"sweeps"`` in
``methods/presets/<domain>.json``: a key's list, or one list per split); only keys that are fields
of the method's config count, so IG sweeps λ_I while GSD and the Lipz variants sweep λ_I × λ_C.
Every grid point's records live in its own folder ``<out>/<point>/`` (a folder holds one record
per method and seed); the whole grid is one sweep (each job names its point's folder), so
resuming, retries and staleness work as in ``gsd-bench sweep``, and ``--population`` batches a
method's points as well as its seeds.

Then one config per (method, domain, split, tier) is selected by a declared rule:

- ``train`` (the default, never looks at the test intervals): the least mean over seeds of the
  *train*-midpoint average recovery error at K = 10, among the points whose mean normalised
  return is within ``RETURN_TOLERANCE`` of the best point's (so a point cannot win by giving up
  the task);
- ``paper`` (App. C.3, **selection on the test split**): the least mean over seeds of the *test*
  average recovery error at K = 10. Its numbers are optimistic by construction, and every table
  that shows them says so.

The selection is written to ``<out>/selection.json``; ``gsd-bench leaderboard`` reads it and
shows each selected point as its own row (``method [rule]``) plus the whole grid as a table.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from pathlib import Path
from typing import Any

from gsd_bench import numerics

from gsd_bench.tuning_rules import (FRESH_FOLDER, RETURN_TOLERANCE, RULE_DOCS, RULES, SELECTION_FILE, PointScore,  # noqa: F401
                                     TuneError, load_selection, score_points, select, selection)


def sweep_lists(method: str, domain: str, split: str) -> dict[str, list[Any]]:
    """The preset's sweep lists that apply to ``method`` on this domain and split (typed)."""
    from gsd_bench.methods import configs
    from gsd_bench.plugins import make_method

    data = configs.load_preset_file(domain) or {}
    config_cls = getattr(make_method(method), "Config", None)
    if config_cls is None or not dataclasses.is_dataclass(config_cls):
        return {}
    fields = {f.name for f in dataclasses.fields(config_cls)}
    out = {}
    for key, values in (data.get("sweeps") or {}).items():
        if key not in fields:
            continue
        if isinstance(values, dict):
            values = values.get(split)
        if isinstance(values, list) and values:
            out[key] = [configs.typed_values(config_cls, {key: v}, where=f"preset {domain} sweeps")[key] for v in values]
    return out


def grid_points(method: str, domain: str, split: str) -> list[dict[str, str]]:
    """Every combination of the sweep lists, as ``--set`` overrides (one empty point if none)."""
    lists = sweep_lists(method, domain, split)
    keys = sorted(lists)
    return [{k: _text(v) for k, v in zip(keys, combo)} for combo in itertools.product(*(lists[k] for k in keys))]


def _text(value: Any) -> str:
    return json.dumps(list(value)) if isinstance(value, tuple) else str(value)


def point_label(overrides: dict[str, str]) -> str:
    """A grid point's folder name, e.g. ``lambda_c=0.5,lambda_i=0.99`` (``preset`` for none)."""
    return ",".join(f"{k}={v}" for k, v in sorted(overrides.items())) or "preset"


def fresh_jobs(chosen: list[dict[str, Any]], seeds: list[int]) -> list:
    """Each selected point (of every rule, once) on the fresh ``seeds``, in ``<out>/fresh/<point>/``."""
    from gsd_bench.runner import JobSpec

    jobs = {}
    for e in chosen:
        for seed in seeds:
            job = JobSpec(method=e["method"], domain=e["domain"], split=e["split"], seed=seed, budget=e["budget"],
                          overrides=dict(e["overrides"]), folder=f"{FRESH_FOLDER}/{point_label(e['overrides'])}")
            jobs[(job.key(), job.folder)] = job
    return list(jobs.values())


def grid_jobs(methods: list[str], domains: list[str], splits: list[str], seeds: list[int], budget: str) -> list:
    """Every job of the grids, each in its point's folder (``JobSpec.folder``): one sweep runs
    them all, so ``--population`` can batch a method's grid points together (the points differ
    only in numbers in the losses). Ordered domain, split, method, point, seed — a population
    groups consecutive jobs."""
    from gsd_bench.sweep import expand_grid

    jobs = []
    for d in domains:
        for s in splits:
            for m in methods:
                for point in grid_points(m, d, s):
                    label = point_label(point)
                    jobs += [dataclasses.replace(j, folder=label)
                             for j in expand_grid([m], [d], [s], seeds, budget, {m: point})]
    return jobs


def add_parser(subparsers) -> None:
    from gsd_bench.api import TIERS
    from gsd_bench.sweep.grid import device_arg, number_arg, population_arg

    s = subparsers.add_parser(
        "tune", help="run each method's preset sweep lists and select one config per rule (paper App. C.3)",
        description="Expand each method's sweep lists from its domain preset into a grid, sweep every point "
                    "into <out>/<point>/ (resumable), and select one config per (method, domain, split) by "
                    "each rule: 'train' (never looks at the test intervals) and 'paper' (App. C.3: test split).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  gsd-bench tune --methods gsd,ig --domains pointmaze --splits extrapolation "
               "--seeds 0-4 --out results/tuning")
    s.add_argument("--methods", required=True, help="comma-separated method names")
    s.add_argument("--domains", default="pointmaze", help="comma-separated domains (default: pointmaze)")
    s.add_argument("--splits", default="interpolation,extrapolation", help="comma-separated splits (default: both)")
    s.add_argument("--seeds", default="0-4", help="seeds, e.g. 0-4 (default: 0-4, as the paper)")
    s.add_argument("--budget", default="quick", choices=TIERS, help="budget tier (default: quick)")
    s.add_argument("--out", default="results/tuning", help="tuning folder (default: results/tuning)")
    s.add_argument("--workers", type=number_arg(int, 1, high=4096), help="local worker processes (default: CPU count)")
    s.add_argument("--backend", default="local", choices=("local", "ray"), help="where jobs run (default: local)")
    s.add_argument("--address", help="Ray cluster address")
    s.add_argument("--retries", type=number_arg(int, 0, high=100), default=1, help="retries of a failed job (default: 1)")
    s.add_argument("--population", type=population_arg, default="auto", metavar="P",
                   help="train up to P jobs of a method (its seeds and grid points) as one batched population, auto, or 1 "
                        "for single runs (gsd-bench sweep --population; default: auto)")
    s.add_argument("--device", default="cpu", type=device_arg,
                   help="where the online methods train: cpu, cuda or cuda:<index> (gsd-bench sweep --device; "
                        "default: cpu)")
    s.add_argument("--dry-run", action="store_true", help="print the grid and exit")
    s.add_argument("--select-only", action="store_true", help="do not run anything; select from existing records")
    s.add_argument("--fresh-seeds", metavar="SEEDS",
                   help="then run each selected point on these seeds too (e.g. 5-9, none of --seeds) into "
                        "<out>/fresh/<point>/: the leaderboard scores a selected row on them, not on the seeds "
                        "that chose it")
    s.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    numerics.add_argument(s)
    s.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    from gsd_bench.io import atomic_write_json
    from gsd_bench.records import read_records as load_records
    from gsd_bench.sweep import check_jobs, parse_seeds, print_summary, split_list, sweep

    methods, domains, splits = split_list(args.methods), split_list(args.domains), split_list(args.splits)
    for name, values in (("--methods", methods), ("--domains", domains), ("--splits", splits)):
        if not values:
            raise argparse.ArgumentTypeError(f"{name} lists nothing")
    seeds = parse_seeds(args.seeds)
    fresh = parse_seeds(args.fresh_seeds) if args.fresh_seeds else []
    if set(fresh) & set(seeds):
        raise TuneError(f"--fresh-seeds {args.fresh_seeds} shares seeds with --seeds {args.seeds}; fresh seeds are "
                        f"ones the selection never saw (e.g. --seeds 0-4 --fresh-seeds 5-9)")
    out = Path(args.out)
    jobs = grid_jobs(methods, domains, splits, seeds, args.budget)
    check_jobs(jobs)
    if args.dry_run:
        by_point: dict[str, list] = {}
        for j in jobs:
            by_point.setdefault(j.folder, []).append(j)
        for label, js in by_point.items():
            print(f"{label}: {len(js)} jobs ({', '.join(sorted({j.method for j in js}))}) → {out / label}")
        return 0
    failed = 0
    if not args.select_only:
        summary = sweep(jobs, out, backend=args.backend, workers=args.workers, retries=args.retries,
                        address=args.address, progress=not args.no_progress, population=args.population,
                        device=args.device)
        print_summary(summary)
        failed = len(summary.failed)
    wanted = {(j.method, j.domain, j.split, j.budget, json.dumps(j.overrides, sort_keys=True)) for j in jobs}
    records = [r for r in load_records(out) if r["seed"] in seeds and (r["method"], r["domain"], r["split"], r["budget"],
                                                json.dumps(r.get("overrides") or {}, sort_keys=True)) in wanted]
    if not records:
        raise TuneError(f"no finished records of this grid under {out}; run without --select-only first")
    chosen = selection(records)
    previous = load_selection(out / SELECTION_FILE) if (out / SELECTION_FILE).exists() else []
    mine = {(e["method"], e["domain"], e["split"], e["budget"], e["rule"]) for e in chosen}
    kept = [e for e in previous if (e["method"], e["domain"], e["split"], e["budget"], e["rule"]) not in mine]
    atomic_write_json(out / SELECTION_FILE, {"rules": RULE_DOCS, "selected": kept + chosen})
    for e in chosen:
        print(f"{e['domain']}/{e['split']}/{e['method']} [{e['rule']}]: {point_label(e['overrides'])}")
    print(f"wrote {out / SELECTION_FILE}")
    if fresh and not args.select_only:
        summary = sweep(fresh_jobs(chosen, fresh), out, backend=args.backend, workers=args.workers,
                        retries=args.retries, address=args.address, progress=not args.no_progress,
                        population=args.population, device=args.device)
        print_summary(summary)
        failed += len(summary.failed)
    return 1 if failed else 0
