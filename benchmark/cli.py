"""The ``gsd-bench`` command line.

Subcommands: ``list``, ``generate-demos``, ``evaluate``, ``train-expert`` (here) and ``sweep``,
``leaderboard``, ``plot`` (each defined next to its implementation through ``add_parser``).
Bad input exits with code 2 and a message naming the problem and the fix.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from gsd_bench import numerics
from gsd_bench.api import TIERS
from gsd_bench.domains import domain_ids
from gsd_bench.splits import SPLITS

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
LOG_DIR_ENV = "GSD_BENCH_LOG_DIR"
ENVIRONMENT_ERRNOS = {28, 122, 30, 13, 17, 20, 21}
"""OSErrors that are the machine's, not the code's: ENOSPC, EDQUOT, EROFS, EACCES, EEXIST, ENOTDIR, EISDIR."""
"""Where crash logs go (default: ``<temp dir>/gsd-bench-logs``)."""
# Modules that define their own subcommands: ``add_parser(subparsers)`` registers one and sets
# ``func`` to a callable taking the parsed args and returning an exit code.
SUBCOMMAND_MODULES = ("gsd_bench.sweep", "gsd_bench.tune", "gsd_bench.leaderboard", "gsd_bench.plots",
                      "gsd_bench.export", "gsd_bench.verify")


def parse_overrides(pairs: list[str] | None) -> dict[str, str]:
    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = value.strip()
    return out


def _input_errors() -> tuple[type[BaseException], ...]:
    from gsd_bench.api import ResumeError  # --resume of a state that is unreadable or of another config
    from gsd_bench.demos import DemoFileError
    from gsd_bench.domains import UnknownDomainError
    from gsd_bench.export import ExportError
    from gsd_bench.plugins import PluginError, UnknownMethodError
    from gsd_bench.rollout import BehaviorError
    from gsd_bench.runner import BudgetError, ConfigError, OutputError
    from gsd_bench.splits import UnknownSplitError
    from gsd_bench.tune import TuneError

    return (ResumeError, DemoFileError, UnknownDomainError, ExportError, PluginError, UnknownMethodError, BehaviorError,
            BudgetError, ConfigError, OutputError, UnknownSplitError, TuneError, argparse.ArgumentTypeError)


def cmd_list(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from gsd_bench.domains import get_domain
    from gsd_bench.plugins import registered

    console = Console()
    t = Table(title="domains")
    for col in ("id", "gymnasium id", "factor ω", "Ω", "horizon", "E"):
        t.add_column(col, no_wrap=col != "factor ω")
    notes = []
    for d in domain_ids():
        try:
            s = get_domain(d)
        except ImportError as exc:  # a domain whose optional simulator is not installed
            notes.append(f"{d}: unavailable ({exc})")
            continue
        t.add_row(s.id, s.gym_id, s.factor_name, f"[{s.factor_range[0]:g}, {s.factor_range[1]:g}]",
                  str(s.horizon), str(s.episodes_per_behavior))
        if s.notes:
            notes.append(f"{s.id}: {s.notes}")
    console.print(t)
    console.print("E = episodes per behaviour at evaluation", *notes, sep="\n", soft_wrap=True)
    m = Table(title="methods (entry-point group gsd_bench.methods)")
    m.add_column("name", no_wrap=True)
    m.add_column("target", no_wrap=True)
    m.add_column("distribution")
    for name, ep in registered().items():
        dist = getattr(ep, "dist", None)
        m.add_row(name, ep.value, dist.name if dist is not None else "")
    console.print(m)
    return 0


def cmd_generate_demos(args: argparse.Namespace) -> int:
    from gsd_bench import demos

    targets = [args.domain] if args.domain else domain_ids()
    out = Path(args.out) if args.out else demos.default_demos_dir()
    if args.check:
        from gsd_bench.runner import cpu_kind

        allowed = ("identical",) if args.strict else ("identical", "round-off")
        failed = False
        for r in demos.regenerate(targets, out):
            ok = r.verdict in allowed
            failed |= not ok
            print(f"{'ok' if ok else 'MISMATCH'} {r.domain_id}: {r.verdict}: {r.detail}",
                  file=sys.stdout if ok else sys.stderr)
        if failed and args.strict:
            print("demos are not bit-identical to what is shipped (--strict); on another kind of CPU "
                  "round-off is expected (docs/reproducibility.md) — do not regenerate the shipped demos "
                  "to make this pass", file=sys.stderr)
            return 1
        if failed:
            print("demos differ from what is shipped beyond another CPU's round-off: restore the shipped "
                  f"files with `git checkout -- {out}`, or, if the generator changed on purpose, "
                  "regenerate them with `gsd-bench generate-demos`", file=sys.stderr)
            return 1
        cpu = cpu_kind()
        print(f"ok: {', '.join(targets)} demos regenerate {'bit for bit' if args.strict else 'as shipped'} "
              f"on this CPU ({cpu['model']}, torch {cpu['torch_capability']})")
        return 0
    for d in targets:
        path = demos.write(d, out)
        print(f"wrote {path}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from gsd_bench.report import print_record
    from gsd_bench.runner import JobSpec, rescore, rescore_into_record, run

    command = ["gsd-bench", *args.argv]
    if args.tensorboard and Path(args.tensorboard).exists() and not Path(args.tensorboard).is_dir():
        from gsd_bench.runner import ConfigError

        raise ConfigError(f"--tensorboard {args.tensorboard} is a file, not a folder; choose a folder")
    if args.checkpoint and args.replace_record:
        path, record, changed = rescore_into_record(Path(args.checkpoint), command=command)
        print(f"replaced {', '.join(changed) or 'nothing (the re-score matches)'} in {path}; the old values are "
              f"under 'rescored.previous'")
    elif args.checkpoint:
        record = rescore(Path(args.checkpoint), Path(args.out), command=command, method=args.method)
    else:
        job = JobSpec(method=args.method, domain=args.domain, split=args.split, seed=args.seed,
                      budget=args.budget, overrides=parse_overrides(args.set))
        path = job.record_path(Path(args.out))
        previous = _existing_job_key(path)
        if previous is not None and previous != job.key() and not args.force:
            from gsd_bench.runner import ConfigError

            raise ConfigError(f"{path} holds the record of another job (key {previous}: another budget or --set "
                              f"options); choose another --out, or pass --force to replace it")
        record = run(job, Path(args.out), resume=args.resume,
                     tensorboard_dir=Path(args.tensorboard) if args.tensorboard else None,
                     progress=not args.no_progress, command=command)
        print(f"record: {path}" + (" (replaced this job's earlier record)" if previous == job.key() else
                                   " (replaced another job's record: --force)" if previous else ""))
    print_record(record)
    return 0


def _existing_job_key(path: Path) -> str | None:
    """The job key of the record already at ``path`` ("?" for a file that is not a readable
    record), or None when there is none."""
    import json

    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        key = data.get("job_key") if isinstance(data, dict) else None
    except (OSError, ValueError):
        return "?"
    return key if isinstance(key, str) else "?"


def cmd_train_expert(args: argparse.Namespace) -> int:
    from gsd_bench.experts import TRAINERS

    module, attr = TRAINERS[args.domain].split(":")
    train = getattr(importlib.import_module(module), attr)
    path = train(Path(args.out), total_steps=args.steps, seed=args.seed, resume=args.resume)
    print(f"expert written to {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gsd-bench", description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  gsd-bench list\n  gsd-bench evaluate --method gsd --domain pointmaze\n"
               "  gsd-bench sweep --methods gsd,ig --domains pointmaze --seeds 0-4 --out results\n"
               "  gsd-bench leaderboard --results results --out leaderboards\n\n"
               "exit codes: 0 success, 2 bad input (nothing written), 130 interrupted, 1 other failures "
               "(traceback in a crash log; see README)")
    p.add_argument("--debug", action="store_true",
                   help="on an unexpected error, print the traceback too (it always goes to the crash log)")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="domains and methods (plug-ins included)",
                       description="The registered domains and methods, plug-ins included.", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  gsd-bench list")
    s.set_defaults(func=cmd_list)

    s = sub.add_parser("generate-demos", help="generate (or --check) the shipped demonstration sets",
                       description="Regenerate the shipped demonstration sets deterministically, or check "
                                   "that they reproduce bit for bit.", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  gsd-bench generate-demos --check\n"
                              "  gsd-bench generate-demos --domain pointmaze --out /tmp/demos")
    s.add_argument("--domain", choices=domain_ids(), help="one domain (default: all)")
    s.add_argument("--out", help="demos folder (default: the repository's demos/)")
    s.add_argument("--check", action="store_true",
                   help="regenerate into a temp dir and compare: bit-identical, or the same up to another "
                        "CPU's round-off (see docs/reproducibility.md)")
    s.add_argument("--strict", action="store_true", help="with --check: demand bit-identity")
    s.set_defaults(func=cmd_generate_demos)

    s = sub.add_parser("evaluate", help="train (if the method learns), evaluate, write one record",
                       description="Train a method (if it learns) on one domain and split, sample a pool of "
                                   "behaviours, score the protocol's metrics and write one run record.",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  gsd-bench evaluate --method gsd\n"
                              "  gsd-bench evaluate --method bc --domain drivelaneshift --split interpolation "
                              "--seed 3 --set lr=3e-4\n"
                              "  gsd-bench evaluate --checkpoint results/pointmaze/extrapolation/bc/seed0.ckpt")
    s.add_argument("--method", help="registered name or package.module:ClassName")
    s.add_argument("--domain", default="pointmaze", choices=domain_ids())
    s.add_argument("--split", default="extrapolation", choices=list(SPLITS))
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--budget", default="quick", choices=TIERS)
    s.add_argument("--out", default="results", help="results folder (default: results)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="method config override (repeatable)")
    s.add_argument("--checkpoint", help="re-score a saved model folder (…/seed<N>.ckpt) without retraining")
    s.add_argument("--replace-record", action="store_true",
                   help="with --checkpoint: write the re-score into the training record beside the checkpoint "
                        "(after a metric changed; the replaced values are kept under 'rescored')")
    s.add_argument("--resume", action="store_true", help="resume an interrupted run from its checkpoint")
    s.add_argument("--tensorboard", metavar="DIR", help="write TensorBoard scalars to DIR")
    s.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    s.add_argument("--force", action="store_true",
                   help="replace a record of another job (another budget or --set options) at the same path")
    numerics.add_argument(s)
    s.set_defaults(func=cmd_evaluate)

    from gsd_bench.experts import TRAINERS  # lazy strings only: nothing heavy is imported here

    s = sub.add_parser("train-expert", help="train a learned expert (HalfCheetah's SAC)",
                       description="Train a domain's learned expert (resumable).", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  gsd-bench train-expert --domain halfcheetah --out runs/expert --steps 2000000")
    s.add_argument("--domain", required=True, choices=sorted(TRAINERS))
    s.add_argument("--out", default="runs/expert", help="training folder (checkpoints, logs)")
    s.add_argument("--steps", type=int, default=1_000_000, help="total environment steps")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    s.set_defaults(func=cmd_train_expert)

    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:  # a broken subcommand must not just vanish from --help
            raise RuntimeError(f"gsd-bench: the subcommand module {name} failed to import: {exc}") from exc
        module.add_parser(sub)
    return p


def _numerics_choice(argv: list[str]) -> str | None:
    """The ``--numerics`` value on a command line, read before argparse (and before torch loads)."""
    for i, arg in enumerate(argv):
        if arg == "--numerics" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--numerics="):
            return arg.split("=", 1)[1]
    return None


def _switch_numerics(argv: list[str] | None) -> int | None:
    """Run this command line in the mode its ``--numerics`` asks for: the mode is fixed when
    ``gsd_bench`` loads, so a command asking for the other one starts again as a fresh process in
    it (``gsd_bench.numerics``). None: this process's mode is the one asked for."""
    choice = _numerics_choice(list(sys.argv[1:] if argv is None else argv))
    if choice is None or choice not in numerics.MODES or choice == numerics.requested():
        return None  # argparse reports a bad value
    if argv is not None:  # called in-process (tests, scripts): this interpreter cannot change mode
        print(f"gsd-bench: error: this Python process runs {numerics.requested()} numerics, fixed when gsd_bench "
              f"was imported; set {numerics.MODE_ENV}={choice} before starting it", file=sys.stderr)
        return EXIT_BAD_INPUT
    import os

    sys.stdout.flush()
    os.execve(sys.executable, [sys.executable, "-m", "gsd_bench.cli", *sys.argv[1:]], numerics.environment_for(choice))
    return None  # pragma: no cover - execve does not return


def main(argv: list[str] | None = None) -> int:
    switched = _switch_numerics(argv)
    if switched is not None:
        return switched
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.debug:
        import os

        os.environ[DEBUG_ENV] = "1"
    args.argv = list(sys.argv[1:] if argv is None else argv)  # what a record says it was made by
    if args.command == "generate-demos" and args.strict and not args.check:
        parser.error("--strict only qualifies --check; run `gsd-bench generate-demos --check --strict`")
    if args.command == "evaluate" and args.replace_record and not args.checkpoint:
        parser.error("--replace-record only qualifies --checkpoint: `gsd-bench evaluate --checkpoint …/seed<N>.ckpt "
                     "--replace-record`")
    if args.command == "evaluate" and not (args.method or args.checkpoint):
        parser.error("evaluate needs --method M (see `gsd-bench list`) or --checkpoint PATH")
    try:
        return int(args.func(args) or 0)
    except _input_errors() as exc:
        print(f"gsd-bench: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        if exc.errno not in ENVIRONMENT_ERRNOS:
            return _crash(exc)
        # the machine, not the code: a full disk, a read-only or forbidden folder, a file where a folder goes
        print(f"gsd-bench: error: {exc.strerror or exc} ({exc.filename or 'a file'}); nothing partial was kept — "
              f"free space, fix the permissions or choose another path, then run again", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # one line, not a traceback; records are written atomically, so none is half-written
        print("gsd-bench: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # not bad input: a bug here or in a plug-in; the traceback goes to a file
        return _crash(exc)


DEBUG_ENV = "GSD_BENCH_DEBUG"


def _crash(exc: BaseException) -> int:
    """Exit 1 with one paragraph; the traceback goes to a crash log whose path is printed, and to
    stderr as well with ``--debug`` (or ``GSD_BENCH_DEBUG=1``)."""
    import os

    log = _write_crash_log(exc)
    if os.environ.get(DEBUG_ENV) == "1":
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    print(f"gsd-bench: unexpected error: {type(exc).__name__}: {exc}. This is not a problem with your "
          f"input but a failure inside gsd-bench or a plug-in method; no partial record was written. "
          f"The full traceback is in {log} — please include it when you report the problem.", file=sys.stderr)
    return EXIT_FAILURE


def _write_crash_log(exc: BaseException) -> Path:
    """Save the traceback of an unexpected failure, with the command line, and return the log's path."""
    import os
    import tempfile
    import time
    import traceback

    folder = Path(os.environ.get(LOG_DIR_ENV) or Path(tempfile.gettempdir()) / "gsd-bench-logs")
    text = (f"command: gsd-bench {' '.join(sys.argv[1:])}\ntime: {time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n\n"
            + "".join(traceback.format_exception(exc)))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
        path.write_text(text)
        return path
    except OSError:  # an unwritable log folder must not hide the error itself
        print(text, file=sys.stderr)
        return Path("(stderr above: the log folder was not writable)")


if __name__ == "__main__":
    sys.exit(main())
