"""``gsd-bench verify``: re-run a sample of records and say, per record, whether it reproduced bit
for bit — and if not, which difference in provenance explains it.

A record's job is rebuilt from its validated fields (method, domain, split, seed, budget,
overrides), never from its ``command`` text: a record is data. Only methods registered here are
re-run (a ``package.module:Class`` name in a file is not imported). Each job runs as a fresh
``gsd-bench evaluate`` process in the record's numerics mode; a population member is re-run as
its single run, which it equals bit for bit on the CPU (docs/population.md).

Verdicts: ``bit-identical`` (every number the old record has is the same), ``different``,
``stale`` (the method's config today is not the record's: a preset changed since), ``skipped``
(with the reason: a record made natively on another CPU kind, a method not installed, an inexact
population) and ``failed`` (the re-run raised). The exit status is 0 only when every pinned
record sampled is bit-identical.
"""

from __future__ import annotations

import argparse
import json
import random
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gsd_bench import numerics
from gsd_bench.records import RunRecord, load_records, numerics_mode
from gsd_bench.runner import JobSpec, cpu_kind, cpu_label, git_commit

COMPARED = ("recovery_error", "train_recovery_error", "normalized_return", "extra_metrics", "factor_summary",
            "factor_spread", "env_steps", "diagnostics", "demo_reproduction", "curve")
"""The numbers a re-run must repeat (those of them the old record has)."""
KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass
class Verdict:
    path: str
    verdict: str
    mode: str
    reason: str = ""
    differs: list[str] = field(default_factory=list)
    """The compared keys whose values differ."""
    provenance: list[str] = field(default_factory=list)
    """What differs between the record's making and this machine's re-run."""

    @property
    def fails(self) -> bool:
        return self.mode == "pinned" and self.verdict != "bit-identical"


def _job(rec: RunRecord) -> JobSpec:
    overrides = dict(rec.overrides)
    for key, value in overrides.items():
        if not KEY.match(str(key)) or not isinstance(value, str) or "\n" in value:
            raise ValueError(f"override {key!r}={value!r} is not a plain key=value option")
    return JobSpec(method=rec.method, domain=rec.domain, split=rec.split, seed=rec.seed, budget=rec.budget,
                   overrides=overrides)


def provenance_differences(rec: RunRecord, new: dict[str, Any]) -> list[str]:
    """What differs between how ``rec`` was made and how its re-run ``new`` was."""
    out = []
    old_host, new_host = rec.extra.get("host") or {}, new.get("host") or {}
    old_cpu = old_host.get("cpu") if isinstance(old_host, dict) else None
    new_cpu = new_host.get("cpu") or {}
    if cpu_label(old_cpu) != cpu_label(new_cpu):
        out.append(f"CPU: {cpu_label(old_cpu)}, now {cpu_label(new_cpu)}")
    old_mode, new_mode = numerics_mode(rec), (new.get("numerics") or {}).get("mode")
    if old_mode != new_mode:
        out.append(f"numerics: {old_mode}, now {new_mode}")
    old_versions, new_versions = rec.versions or {}, new.get("versions") or {}
    for pkg in sorted(set(old_versions) | set(new_versions)):
        if pkg != "gsd-bench" and old_versions.get(pkg) != new_versions.get(pkg):
            out.append(f"{pkg}: {old_versions.get(pkg)}, now {new_versions.get(pkg)}")
    old_commit, new_commit = rec.git_commit, new.get("git_commit")
    if old_commit != new_commit:
        out.append(f"commit: {old_commit}, now {new_commit}")
    return out


def record_cpu(rec: RunRecord) -> str:
    host = rec.extra.get("host") or {}
    return cpu_label(host.get("cpu") if isinstance(host, dict) else None)


def rerun(job: JobSpec, mode: str, out: Path) -> dict[str, Any]:
    """``job`` as a fresh ``gsd-bench evaluate`` process in numerics ``mode``; its record."""
    args = [sys.executable, "-m", "gsd_bench.cli", "evaluate", "--method", job.method, "--domain", job.domain,
            "--split", job.split, "--seed", str(job.seed), "--budget", job.budget, "--out", str(out), "--no-progress"]
    for key, value in sorted(job.overrides.items()):
        args += ["--set", f"{key}={value}"]
    done = subprocess.run(args, env=numerics.environment_for(mode), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}")
    return json.loads(job.record_path(out).read_text())


def verify_record(rec: RunRecord) -> Verdict:
    from gsd_bench.plugins import registered
    from gsd_bench.staleness import check_stale

    mode = numerics_mode(rec)
    path = str(rec.path)
    if rec.method not in registered():
        return Verdict(path, "skipped", mode, f"method {rec.method!r} is not a registered method here (install its "
                                              "plug-in); a name from a file is never imported")
    try:
        job = _job(rec)
    except ValueError as exc:
        return Verdict(path, "skipped", mode, str(exc))
    if rec.job_key and rec.job_key != job.key():
        return Verdict(path, "skipped", mode, f"its job key {rec.job_key} is not its fields' ({job.key()}): made by "
                                              "another version of gsd-bench, or edited")
    population = rec.extra.get("population")
    if isinstance(population, dict) and population.get("exact") is False:
        return Verdict(path, "skipped", mode, "an inexact population member (--fast): not its single run's numbers")
    if mode != "pinned" and record_cpu(rec) != cpu_label(cpu_kind()):
        return Verdict(path, "skipped", mode, f"made with {mode} numerics on {record_cpu(rec)}: verifiable only "
                                              f"on that CPU kind (this is {cpu_label(cpu_kind())})")
    stale = check_stale(job, rec)
    if stale.stale:
        return Verdict(path, "stale", mode, stale.reason or "the method's config today is not the record's "
                                                            "(a preset changed since it was made)")
    with tempfile.TemporaryDirectory(prefix="gsd-bench-verify-") as tmp:
        try:
            new = rerun(job, "native" if mode == "native" else "pinned", Path(tmp))
        except (RuntimeError, OSError, ValueError) as exc:
            return Verdict(path, "failed", mode, str(exc))
    differs = [k for k in COMPARED if _old(rec, k) is not None and _old(rec, k) != new.get(k)]
    verdict = "different" if differs else "bit-identical"
    return Verdict(path, verdict, mode, differs=differs,
                   provenance=provenance_differences(rec, new) if differs else [])


def _old(rec: RunRecord, key: str) -> Any:
    value = getattr(rec, key, None) if key in RunRecord.__dataclass_fields__ else rec.extra.get(key)
    if value is None:
        return None
    return json.loads(json.dumps(value))  # the JSON form, as the re-run's record is read


def sample_records(target: Path, n: int | None, seed: int, budget: str | None) -> list[RunRecord]:
    if target.is_file():
        folder, name = target.parent, target.name
        records = [r for r in load_records(folder)[0] if r.path is not None and r.path.name == name
                   and r.path.resolve() == target.resolve()]
    else:
        records = load_records(target)[0]
    if budget is not None:
        records = [r for r in records if r.budget == budget]
    records.sort(key=lambda r: str(r.path))
    if n is not None and n < len(records):
        records = sorted(random.Random(seed).sample(records, n), key=lambda r: str(r.path))
    return records


def add_parser(subparsers) -> None:
    s = subparsers.add_parser("verify", help="re-run records and check they reproduce bit for bit",
                              description="Re-run a sample of run records through their jobs (rebuilt from the "
                                          "records' fields) and report, per record, bit-identical or not, with what "
                                          "differs in provenance. Exit 0 only when every pinned record reproduces.",
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="examples:\n  gsd-bench verify evidence/verification --sample 3\n"
                                     "  gsd-bench verify leaderboards/records --sample 5 --budget quick")
    s.add_argument("target", help="a record file (seed<N>.json) or a folder of records")
    s.add_argument("--sample", type=int, help="re-run this many records, drawn at random (default: all)")
    s.add_argument("--seed", type=int, default=0, help="the draw's seed (default 0)")
    s.add_argument("--budget", help="only records of this budget tier (e.g. quick: paper-tier runs take hours)")
    s.add_argument("--report", help="also write the verdicts as JSON here")
    s.set_defaults(func=cmd_verify)


def cmd_verify(args: argparse.Namespace) -> int:
    from gsd_bench.runner import ConfigError

    target = Path(args.target)
    if not target.exists():
        raise ConfigError(f"{target} does not exist; pass a record file or a folder of records")
    if args.sample is not None and args.sample < 1:
        raise ConfigError(f"--sample must be at least 1, got {args.sample}")
    records = sample_records(target, args.sample, args.seed, args.budget)
    if not records:
        raise ConfigError(f"no run records under {target}" + (f" of budget {args.budget!r}" if args.budget else ""))
    minutes = sum(r.wall_time_s or 0.0 for r in records) / 60
    print(f"verify: {len(records)} record(s), about {minutes:.0f} min as they were made; this machine: "
          f"{cpu_label(cpu_kind())}, commit {git_commit()}", flush=True)
    verdicts = []
    for rec in records:
        v = verify_record(rec)
        verdicts.append(v)
        line = f"{v.verdict:13s} {v.mode:10s} {v.path}"
        if v.reason:
            line += f"\n    {v.reason}"
        if v.differs:
            line += f"\n    differs: {', '.join(v.differs)}"
            line += "".join(f"\n    made with {p}" for p in v.provenance) or "\n    same provenance: a code change"
        print(line, flush=True)
    if args.report:
        from gsd_bench.io import atomic_write_json

        atomic_write_json(Path(args.report), {"machine": cpu_kind(), "commit": git_commit(),
                                              "verdicts": [v.__dict__ for v in verdicts]}, strict=True)
    failing = [v for v in verdicts if v.fails]
    counts = {k: sum(v.verdict == k for v in verdicts) for k in ("bit-identical", "different", "stale", "skipped",
                                                                  "failed")}
    pinned = sum(v.mode == "pinned" for v in verdicts)
    outcome = (f"{len(failing)} of {pinned} pinned record(s) did not reproduce" if failing else
               f"every pinned record reproduced ({pinned})" if pinned else
               "no pinned record in the sample: the native ones repeat only on the CPU kind they name")
    print("verify: " + ", ".join(f"{n} {k}" for k, n in counts.items() if n) + "; " + outcome)
    return 1 if failing else 0
