"""``gsd-bench leaderboard`` and ``gsd-bench compare``: the subcommands' options."""

from __future__ import annotations

import argparse
from pathlib import Path

from gsd_bench.leaderboard.write import write_leaderboards


def add_parser(subparsers) -> None:
    s = subparsers.add_parser("leaderboard", help="Markdown + CSV tables (and figures) from run records",
                              description="Build leaderboards/<domain>-<split>.md/.csv, figures and an index "
                                          "from the run records under --results.",
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="example:\n  gsd-bench leaderboard --results leaderboards/records "
                                     "--out leaderboards")
    s.add_argument("--results", default="results", help="records folder (default: results)")
    s.add_argument("--out", default="leaderboards", help="output folder (default: leaderboards)")
    s.add_argument("--paper-csv", help="the paper's numbers (default: the copy shipped in the package)")
    s.add_argument("--no-figures", action="store_true", help="tables only")
    s.add_argument("--include-stale", action="store_true",
                   help="keep records made with another config than the method's current preset (left out by default)")
    s.add_argument("--allow-dirty", action="store_true",
                   help="show records made from an uncommitted tree (refused by default, or set "
                        "GSD_BENCH_ALLOW_DIRTY=1), counted per row")
    s.set_defaults(func=cmd_leaderboard)
    c = subparsers.add_parser("compare", help="a re-run's records against the records of the same jobs (statistically the same?)",
                              description="Compare the records under --against with those of the same jobs under --results: "
                                          "per method and headline metric, both sides' bootstrap intervals, whether they "
                                          "overlap, P(re-run better) and how many seeds were reproduced bit for bit.",
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="example:\n  gsd-bench compare --results leaderboards/records "
                                     "--against evidence/population-rerun --out leaderboards/population-rerun.md")
    c.add_argument("--results", required=True, help="the reference records folder (e.g. the committed records)")
    c.add_argument("--against", required=True, help="the re-run's records folder")
    c.add_argument("--out", required=True, help="the Markdown page to write")
    c.add_argument("--include-stale", action="store_true", help="keep records made with another config than the "
                                                                 "method's current preset (left out by default)")
    c.set_defaults(func=cmd_compare)


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from gsd_bench.runner import OutputError

    try:
        paths = write_leaderboards(Path(args.results), Path(args.out),
                                   paper_csv=Path(args.paper_csv) if args.paper_csv else None,
                                   figures=not args.no_figures, include_stale=args.include_stale,
                                   allow_dirty=True if args.allow_dirty else None)
    except FileNotFoundError as exc:
        raise OutputError(str(exc)) from exc
    for p in paths:
        print(f"wrote {p}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from gsd_bench.leaderboard.compare import write_comparison
    from gsd_bench.runner import OutputError

    try:
        path = write_comparison(Path(args.results), Path(args.against), Path(args.out),
                                include_stale=args.include_stale)
    except FileNotFoundError as exc:
        raise OutputError(str(exc)) from exc
    print(f"wrote {path}")
    return 0
