"""``gsd-bench sweep``: the subcommand's options and what it prints."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gsd_bench import numerics
from gsd_bench.sweep.driver import print_summary, sweep
from gsd_bench.sweep.grid import (SweepError, check_jobs, device_arg, expand_grid, job_label, number_arg, parse_overrides,
                                  parse_seeds, population_arg, split_list)
from gsd_bench.sweep.jobs import is_finished, should_resume


def add_parser(subparsers) -> None:
    from gsd_bench.api import TIERS

    s = subparsers.add_parser(
        "sweep", help="run a method × domain × split × seed grid (local processes or Ray), idempotently",
        description="Run every unfinished job of the grid; finished records are skipped, interrupted "
                    "runs resume from their checkpoints, failures are retried and recorded.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  gsd-bench sweep --methods gsd,ig --domains pointmaze --seeds 0-4 --out results\n"
               "  gsd-bench sweep --methods gsd --budget paper --set gsd:lambda_c=1.0 --out results/paper "
               "--backend ray --address auto")
    s.add_argument("--methods", required=True, help="comma-separated method names (see `gsd-bench list`)")
    s.add_argument("--domains", default="pointmaze", help="comma-separated domains (default: pointmaze)")
    s.add_argument("--splits", default="interpolation,extrapolation", help="comma-separated splits (default: both)")
    s.add_argument("--seeds", default="0-4", type=parse_seeds, help="seeds, e.g. 0-4 or 0,2,5-7 (default: 0-4)")
    s.add_argument("--budget", default="quick", choices=TIERS, help="budget tier (default: quick)")
    s.add_argument("--set", action="append", metavar="[METHOD:]KEY=VALUE",
                   help="config override for every method, or for one with METHOD: (repeatable)")
    s.add_argument("--backend", default="local", choices=("local", "ray"), help="where jobs run (default: local)")
    s.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    s.add_argument("--workers", type=number_arg(int, 1, high=4096),
                   help="local worker processes / local Ray CPUs (default: CPU count)")
    s.add_argument("--cpus-per-job", type=number_arg(float, 0, inclusive=False, high=4096), default=1,
                   help="CPUs (torch threads) per job (default: 1)")
    s.add_argument("--gpus-per-job", type=number_arg(float, 0, high=64), default=0,
                   help="GPUs per job, Ray only (default: 0)")
    s.add_argument("--out", default="results", help="results folder (default: results)")
    s.add_argument("--retries", type=number_arg(int, 0, high=100), default=1,
                   help="retries of a failed job (default: 1)")
    s.add_argument("--timeout", type=number_arg(float, 0, inclusive=False), metavar="SECONDS",
                   help="kill a job attempt running longer than this")
    s.add_argument("--population", type=population_arg, default="auto", metavar="P",
                   help="train up to P jobs that differ only in seed as one batched population, each still "
                        "with its own record, on CPU bit for bit its single run's (online methods ig, ig-con, "
                        "ig-condist, gsd, ig-lipz, ig-condist-lipz); auto: ⌈pending jobs / workers⌉ (at most "
                        "16), so no worker idles; 1: single runs (default: auto)")
    s.add_argument("--device", default="cpu", type=device_arg,
                   help="where the online methods train: cpu, cuda or cuda:<index>; off the CPU every such job is a "
                        "population (of 1 if alone) there (default: cpu; recorded per record)")
    s.add_argument("--force", action="store_true",
                   help="re-run finished jobs too, from scratch (after changing code or presets)")
    s.add_argument("--dry-run", action="store_true", help="print the plan (run / resume / skip) and exit")
    s.add_argument("--summary-json", metavar="PATH", help="also write the summary as JSON to PATH")
    s.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    numerics.add_argument(s)
    s.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from gsd_bench.io import atomic_write_json

    methods = split_list(args.methods)
    domains, splits = split_list(args.domains), split_list(args.splits)
    for name, values in (("--methods", methods), ("--domains", domains), ("--splits", splits)):
        if not values:
            raise argparse.ArgumentTypeError(f"{name} lists nothing")
    jobs = expand_grid(methods, domains, splits, args.seeds, args.budget, parse_overrides(args.set, methods))
    check_jobs(jobs)
    if args.device != "cpu":
        from gsd_bench.population import supports

        on_cpu = sorted({j.method for j in jobs if not supports(j.method)})
        if on_cpu:
            print(f"note: --device {args.device} trains the online methods' populations; "
                  f"{', '.join(on_cpu)} run on the CPU", file=sys.stderr)
    out = Path(args.out)
    if args.dry_run:
        for job in jobs:
            state = "run" if args.force else (
                "skip" if is_finished(job, out) else ("resume" if should_resume(job, out) else "run"))
            print(f"{state:6} {job_label(job)}  key {job.key()}  → {job.record_path(out)}")
        todo = [j for j in jobs if args.force or not is_finished(j, out)]
        size = args.population
        if size == "auto":
            from gsd_bench.sweep.backends import default_workers
            from gsd_bench.sweep.population import auto_size

            size = auto_size(len(todo), default_workers(args.workers, args.cpus_per_job, len(todo)))
        if size > 1 or args.device != "cpu":
            from gsd_bench.population import group_jobs
            from gsd_bench.sweep.population import as_population, resume_points

            for group in group_jobs(todo, size, resume_points(todo, out, force=args.force)):
                if as_population(len(group), group[0].method, args.device):
                    print(f"population of {len(group)} on {args.device}: " + ", ".join(job_label(j) for j in group))
        return 0
    try:
        summary = sweep(jobs, out, backend=args.backend, workers=args.workers, retries=args.retries,
                        cpus_per_job=args.cpus_per_job, gpus_per_job=args.gpus_per_job, address=args.address,
                        timeout_s=args.timeout, progress=not args.no_progress, force=args.force,
                        population=args.population, device=args.device)
    except SweepError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    print_summary(summary)
    if args.summary_json:
        atomic_write_json(Path(args.summary_json), summary.to_json())
    return 1 if summary.failed else 0
