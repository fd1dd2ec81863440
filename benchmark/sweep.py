"""``gsd-bench sweep``: fan a method × domain × split × seed grid out over worker processes or Ray.

Every job is a pure function from its ``JobSpec`` to one record (``gsd_bench.runner.run``), so a
sweep is idempotent and can be interrupted and re-run at any time:

- a job whose record exists with the same ``job_key`` is skipped (its files are not touched),
  unless the record is *stale*: its stored config differs from what the method would use now
  (a preset changed), so it is re-run from scratch;
- a job with a checkpoint folder but no record is resumed (``runner.run(resume=True)``) unless the
  checkpoint provably belongs to another job (e.g. the same path at another budget tier);
- a failed job (an exception, or its worker process dying) is retried ``--retries`` times; every
  attempt's traceback or exit code goes to ``seed<N>.failed.json``, which a later success removes;
- one job's failure never stops the others: each local worker is its own process, and a dying
  worker is replaced (``ProcessPoolExecutor`` would mark the whole pool broken and kill the
  innocent jobs running beside it, without saying which job crashed or with what exit code).

Files next to a job's record (layout in ``gsd_bench.runner``)::

    seed<N>.json           the record (runner.run writes it atomically)
    seed<N>.ckpt/          the model and resumable training state
    seed<N>.running.json   the attempt in progress (job_key, attempt, pid, host)
    seed<N>.failed.json    the job's failed attempts, with tracebacks (removed on success)
    <out>/.locks/…lock     an advisory lock held while a job runs, so two sweeps sharing a results
                           folder never run the same job at once (released by the OS if a worker dies)

Heavy imports (torch, ray, the runner) happen inside functions so ``gsd-bench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import socket
import sys
import time
import traceback
from collections import deque
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

if TYPE_CHECKING:
    from gsd_bench.runner import JobSpec

DONE, SKIPPED, FAILED, BUSY = "done", "skipped", "failed", "busy"
POLL_S = 0.25


class SweepError(ValueError):
    """Bad sweep input (seeds, overrides, backend options)."""


# ---------------------------------------------------------------------------------------- grid


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"0,2,7-8"`` → [0, 2, 7, 8] (sorted, duplicates dropped)."""
    from gsd_bench.runner import SEED_MAX

    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            if sep:
                a, b = int(lo), int(hi)
                if b < a or a < 0 or b - a >= MAX_SWEEP_SEEDS or b > SEED_MAX:
                    raise ValueError
                seeds.update(range(a, b + 1))
            else:
                seeds.add(int(part))
            if min(seeds) < 0 or max(seeds) > SEED_MAX or len(seeds) > MAX_SWEEP_SEEDS:
                raise ValueError
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--seeds expects integers in [0, {SEED_MAX}] and ranges like 0-4 or 0,2,5-7 (at most "
                f"{MAX_SWEEP_SEEDS} seeds), got {text!r}"
            ) from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"--seeds selects no seed: {text!r}")
    return sorted(seeds)


MAX_SWEEP_SEEDS = 10_000
"""At most this many seeds per sweep (a typo like 0-99999999 must not allocate a huge grid)."""


def format_seeds(seeds: list[int]) -> str:
    """Inverse of :func:`parse_seeds`: [0, 1, 2, 4] → ``"0-2,4"``."""
    seeds = sorted(set(seeds))
    parts, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def split_list(text: str | None) -> list[str]:
    return [t.strip() for t in (text or "").split(",") if t.strip()]


def parse_overrides(pairs: list[str] | None, methods: list[str]) -> dict[str, dict[str, str]]:
    """``--set KEY=VALUE`` applies to every method; ``--set METHOD:KEY=VALUE`` to one.

    The method part is everything before the last ``:`` of the key, so plug-ins named
    ``pkg.module:Class`` scope as ``pkg.module:Class:lr=0.01``.
    """
    out: dict[str, dict[str, str]] = {m: {} for m in methods}
    for pair in pairs or []:
        lhs, sep, value = pair.partition("=")
        if not sep or not lhs.strip():
            raise argparse.ArgumentTypeError(f"--set expects [METHOD:]KEY=VALUE, got {pair!r}")
        scope, colon, key = lhs.strip().rpartition(":")
        if not colon:
            for m in methods:
                out[m][key] = value.strip()
        elif scope in out:
            out[scope][key] = value.strip()
        else:
            raise argparse.ArgumentTypeError(
                f"--set {pair!r} names method {scope!r}, which is not in --methods ({', '.join(methods)})"
            )
    return out


def expand_grid(
    methods: list[str], domains: list[str], splits: list[str], seeds: list[int], budget: str,
    overrides: dict[str, dict[str, str]] | None = None,
) -> list["JobSpec"]:
    """The grid in a stable order (domain, split, method, seed)."""
    from gsd_bench.runner import JobSpec

    overrides = overrides or {}
    return [
        JobSpec(method=m, domain=d, split=s, seed=seed, budget=budget, overrides=dict(overrides.get(m, {})))
        for d in domains for s in splits for m in methods for seed in seeds
    ]


def check_jobs(jobs: list["JobSpec"]) -> None:
    """Fail before any work: unknown domain/split/budget/method, or an override a method rejects."""
    from gsd_bench.plugins import make_method
    from gsd_bench.runner import apply_overrides, validate

    seen_methods: set[tuple[str, str]] = set()
    for job in jobs:
        validate(job)
        sig = (job.method, json.dumps(job.overrides, sort_keys=True))
        if sig not in seen_methods:
            seen_methods.add(sig)
            apply_overrides(make_method(job.method), job.method, job.overrides)


def evaluate_command(job: "JobSpec") -> list[str]:
    """The single-run command that reproduces one sweep job's record."""
    cmd = ["gsd-bench", "evaluate", "--method", job.method, "--domain", job.domain, "--split", job.split,
           "--seed", str(job.seed), "--budget", job.budget]
    for k, v in sorted(job.overrides.items()):
        cmd += ["--set", f"{k}={v}"]
    return cmd


# ------------------------------------------------------------------------------ job bookkeeping


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def running_path(job: "JobSpec", out: Path) -> Path:
    return job.run_dir(out) / f"seed{job.seed}.running.json"


def failed_path(job: "JobSpec", out: Path) -> Path:
    return job.run_dir(out) / f"seed{job.seed}.failed.json"


def lock_path(job: "JobSpec", out: Path) -> Path:
    rel = job.record_path(out).relative_to(out).with_suffix("")
    return Path(out) / ".locks" / ("--".join(rel.parts) + ".lock")


def _own_record(job: "JobSpec", out: Path) -> dict[str, Any] | None:
    """The record at the job's path if it is this job's (same ``job_key``), else None."""
    rec = _read_json(job.record_path(out))
    return rec if rec is not None and rec.get("job_key") == job.key() else None


def is_finished(job: "JobSpec", out: Path) -> bool:
    """A record of this job exists and was made with the config the method would use now."""
    rec = _own_record(job, out)
    return rec is not None and not is_stale(job, rec)


def is_stale(job: "JobSpec", record: dict[str, Any]) -> bool:
    """The record's config differs from the one its method would run with today (e.g. a preset
    in ``methods/presets/`` changed since): its numbers no longer describe this job. A job key
    covers only the job's spec, so this is what makes a sweep re-run such records. A record that
    stores no config, or a method that cannot say its config beforehand, is never stale.

    A key the stored config lacks (the option did not exist when the record was made) is read at
    the method's ``legacy_config`` value — the setting that reproduces what runs did before the
    option existed — so adding an option does not make every old record stale, while changing
    its default does."""
    config = record.get("config")
    if not isinstance(config, dict):
        return False
    planned = _planned_config(job.method, job.domain, job.split, tuple(sorted(job.overrides.items())))
    if planned is None:
        return False
    text, legacy = planned
    return _canonical({**legacy, **config}) != text


@functools.lru_cache(maxsize=None)
def _planned_config(method: str, domain: str, split: str,
                    overrides: tuple[tuple[str, str], ...]) -> tuple[str, dict[str, Any]] | None:
    from gsd_bench.api import planned_config
    from gsd_bench.runner import apply_overrides, make_method

    try:
        instance = make_method(method)
        apply_overrides(instance, method, dict(overrides))
        planned = planned_config(instance, domain, split)
    except Exception:  # an unloadable method or bad override fails at run time, with its own message
        return None
    if planned is None:
        return None
    legacy = {k: v for k, v in (getattr(instance, "legacy_config", None) or {}).items() if k in planned}
    return _canonical(planned), legacy


def _canonical(config: Any) -> str:
    """A config as JSON text with sorted keys (tuples and lists alike), for comparison."""
    return json.dumps(config, sort_keys=True, default=str)


def _foreign_keys(job: "JobSpec", out: Path) -> set[str]:
    """Job keys that other files at this job's path belong to (evidence its checkpoint is not ours)."""
    from gsd_bench.runner import JobSpec

    keys = set()
    for p in (job.record_path(out), running_path(job, out), failed_path(job, out)):
        obj = _read_json(p)
        if obj and obj.get("job_key"):
            keys.add(obj["job_key"])
    saved = _read_json(job.checkpoint_dir(out) / "job.json")
    if saved:
        try:
            keys.add(JobSpec(**saved).key())
        except TypeError:
            keys.add("<unreadable job.json>")
    keys.discard(job.key())
    return keys


def should_resume(job: "JobSpec", out: Path) -> bool:
    """Resume when the job's checkpoint folder holds something, nothing says it is another job's,
    and it is not the state of a finished run that has since gone stale."""
    ckpt = job.checkpoint_dir(out)
    if not (ckpt.is_dir() and any(ckpt.iterdir())) or _foreign_keys(job, out):
        return False
    rec = _own_record(job, out)
    return rec is None or not is_stale(job, rec)


@contextmanager
def _job_lock(job: "JobSpec", out: Path) -> Iterator[bool]:
    """Non-blocking advisory lock on the job's path; yields False if another process holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no cross-sweep protection
        yield True
        return
    path = lock_path(job, out)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _limit_threads(threads: int) -> None:
    # GSD_BENCH_SIM_THREADS: a simulator's thread pool (HalfCheetah) gets the job's CPUs too, so
    # N workers on N cores do not each start one thread per core
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "GSD_BENCH_SIM_THREADS"):
        os.environ[var] = str(threads)
    import torch

    torch.set_num_threads(threads)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def execute(job_fields: dict[str, Any], out: str, *, resume: bool, attempt: int, threads: int = 1,
            return_record: bool = False, force: bool = False) -> dict[str, Any]:
    """Run one job in the calling process and report what happened (never raises for a job's fault).

    This is what a local worker process or a Ray task runs. It takes the job's lock, re-checks that
    the job is still unfinished, marks the attempt as running and calls ``runner.run``.
    """
    from gsd_bench.api import ResumeError
    from gsd_bench.io import atomic_write_json
    from gsd_bench.runner import JobSpec
    from gsd_bench.runner import run as run_job

    _limit_threads(threads)
    job, out_dir = JobSpec(**job_fields), Path(out)
    t0 = time.perf_counter()
    with _job_lock(job, out_dir) as locked:
        if not locked:
            return {"status": BUSY, "wall_time_s": 0.0}
        if is_finished(job, out_dir) and not force:
            return {"status": SKIPPED, "wall_time_s": 0.0}
        atomic_write_json(running_path(job, out_dir), {
            "job": asdict(job), "job_key": job.key(), "attempt": attempt, "resume": resume,
            "pid": os.getpid(), "host": socket.gethostname(), "started_at": _now(),
        })
        try:
            try:
                record = run_job(job, out_dir, resume=resume, progress=False, command=evaluate_command(job))
            except ResumeError as exc:  # keep the state that cannot be resumed, start over once
                aside = _set_aside(job.checkpoint_dir(out_dir))
                print(f"note: {_label(job)}: {exc}; moved the checkpoint to {_show(aside)} and starting from scratch",
                      file=sys.stderr)
                record = run_job(job, out_dir, resume=False, progress=False, command=evaluate_command(job))
        except BaseException as exc:  # a job's fault, even SystemExit from its code, is reported
            if isinstance(exc, KeyboardInterrupt):
                raise
            return {"status": FAILED, "wall_time_s": time.perf_counter() - t0,
                    "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                    "exit_code": None, "host": socket.gethostname()}
    result = {"status": DONE, "wall_time_s": time.perf_counter() - t0, "host": socket.gethostname()}
    if return_record:
        result["record"] = record
    return result


def _set_aside(folder: Path) -> Path:
    """Rename ``folder`` to ``<folder>.rejected-<UTC time>[-n]`` (nothing is deleted)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target, n = folder.with_name(f"{folder.name}.rejected-{stamp}"), 1
    while target.exists():
        target, n = folder.with_name(f"{folder.name}.rejected-{stamp}-{n}"), n + 1
    folder.rename(target)
    return target


# ------------------------------------------------------------------------------------ backends


@dataclass
class _Pending:
    job: "JobSpec"
    attempt: int
    resume: bool
    started: float = field(default_factory=time.monotonic)
    force: bool = False


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "worker process died"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (often the out-of-memory killer)" if name == "SIGKILL" else ""
        return f"worker process was killed by {name}{hint}"
    return f"worker process exited with code {code} before reporting a result"


def _die_with_parent() -> None:
    """On Linux, have the kernel SIGKILL this worker when the sweep process dies, however it dies
    (SIGTERM, SIGKILL, a crash): an orphaned worker would otherwise finish its job and write a
    record after its sweep was stopped — e.g. after the user changed the code and started anew.
    The killed job's checkpoint stays, so the next sweep resumes it."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no prctl: the old behaviour
        return
    if os.getppid() == 1:  # the sweep died before prctl took effect
        os._exit(1)


def _worker_main(conn, threads: int) -> None:
    """A local worker: run the jobs sent over ``conn`` one at a time until told to stop."""
    _die_with_parent()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        conn.send(execute(**msg, threads=threads))


class _Slot:
    """One long-lived worker process (restarted if it dies) and the job it is running."""

    def __init__(self, ctx, threads: int) -> None:
        self.ctx, self.threads = ctx, threads
        self.proc = None
        self.conn = None
        self.task: _Pending | None = None

    def ensure_started(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            return
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_worker_main, args=(child, self.threads), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent

    def submit(self, task: _Pending, out: Path) -> None:
        self.ensure_started()
        self.task = task
        task.started = time.monotonic()
        self.conn.send({"job_fields": asdict(task.job), "out": str(out), "resume": task.resume,
                        "attempt": task.attempt, "force": task.force})

    def kill(self) -> int | None:
        if self.proc is None:
            return None
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=10)
        code = self.proc.exitcode
        self.proc, self.conn = None, None
        return code

    def stop(self) -> None:
        if self.proc is None:
            return
        try:
            self.conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=5)
        self.proc, self.conn = None, None


class LocalBackend:
    """``workers`` spawned processes on this machine, each running one job at a time."""

    name = "local"

    def __init__(self, out: Path, *, workers: int, threads: int = 1, timeout_s: float | None = None,
                 start_method: str = "spawn") -> None:
        import multiprocessing

        self.out, self.timeout_s = out, timeout_s
        ctx = multiprocessing.get_context(start_method)
        self._slots = [_Slot(ctx, threads) for _ in range(max(1, workers))]
        self.slots = len(self._slots)

    def __enter__(self) -> "LocalBackend":
        return self

    def __exit__(self, *exc) -> None:
        for s in self._slots:
            if s.task is not None:
                s.kill()  # interrupted: the job's checkpoint lets the next sweep resume it
            else:
                s.stop()

    def has_room(self) -> bool:
        return any(s.task is None for s in self._slots)

    def busy(self) -> int:
        return sum(s.task is not None for s in self._slots)

    def submit(self, task: _Pending) -> None:
        next(s for s in self._slots if s.task is None).submit(task, self.out)

    def wait(self) -> list[tuple[_Pending, dict[str, Any]]]:
        from multiprocessing.connection import wait

        busy = [s for s in self._slots if s.task is not None]
        if not busy:
            return []
        wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=POLL_S)
        finished = []
        for s in busy:
            result = None
            if s.conn.poll():
                try:
                    result = s.conn.recv()
                except (EOFError, OSError):
                    result = None
            if result is None and not s.proc.is_alive():
                code = s.kill()
                result = {"status": FAILED, "error": _describe_exit(code), "traceback": None,
                          "exit_code": code, "wall_time_s": time.monotonic() - s.task.started}
            elif result is None and self.timeout_s and time.monotonic() - s.task.started > self.timeout_s:
                code = s.kill()
                result = {"status": FAILED, "error": f"timed out after {self.timeout_s:g} s (worker killed)",
                          "traceback": None, "exit_code": code, "wall_time_s": time.monotonic() - s.task.started}
            if result is not None:
                finished.append((s.task, result))
                s.task = None
        return finished


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"the ray backend needs Ray: pip install gsd-bench[ray] ({exc})") from exc
    return ray


class RayBackend:
    """Ray tasks with per-job CPU/GPU requests, on the cluster at ``address`` or a local instance.

    Results come back to the driver, which writes any record missing from its results folder, so
    the cluster need not share a filesystem (resuming a job on another node does need one).
    """

    name = "ray"

    def __init__(self, out: Path, *, address: str | None, cpus_per_job: float, gpus_per_job: float,
                 workers: int | None, timeout_s: float | None = None) -> None:
        self.ray = _import_ray()
        self.out, self.timeout_s = out, timeout_s
        self.cpus, self.gpus = cpus_per_job, gpus_per_job
        self._started = False
        if not self.ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False}
            if address:
                kwargs["address"] = address
            else:
                if workers:
                    kwargs["num_cpus"] = int(workers * cpus_per_job)
                # Plug-ins named package.module:Class next to the driver stay importable in workers.
                pythonpath = os.pathsep.join(p for p in (os.getcwd(), os.environ.get("PYTHONPATH", "")) if p)
                kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": pythonpath}}
            self.ray.init(**kwargs)
            self._started = True
        self.slots = int(self.ray.cluster_resources().get("CPU", 0) // max(cpus_per_job, 1e-9))
        self._remote = self.ray.remote(max_retries=0)(execute)
        self.inflight: dict[Any, _Pending] = {}

    def __enter__(self) -> "RayBackend":
        return self

    def __exit__(self, *exc) -> None:
        for ref in list(self.inflight):
            self.ray.cancel(ref, force=True)
        if self._started:
            self.ray.shutdown()

    def has_room(self) -> bool:
        return True  # Ray queues tasks until the cluster has the resources

    def busy(self) -> int:
        return len(self.inflight)

    def submit(self, task: _Pending) -> None:
        task.started = time.monotonic()
        ref = self._remote.options(num_cpus=self.cpus, num_gpus=self.gpus).remote(
            asdict(task.job), str(self.out), resume=task.resume, attempt=task.attempt,
            threads=max(1, int(self.cpus)), return_record=True, force=task.force)
        self.inflight[ref] = task

    def wait(self) -> list[tuple[_Pending, dict[str, Any]]]:
        from gsd_bench.io import atomic_write_json

        if not self.inflight:
            return []
        ready, _ = self.ray.wait(list(self.inflight), num_returns=len(self.inflight), timeout=POLL_S)
        finished = []
        for ref in ready:
            task = self.inflight.pop(ref)
            try:
                result = self.ray.get(ref)
            except self.ray.exceptions.RayError as exc:
                result = {"status": FAILED, "error": f"{type(exc).__name__}: {str(exc).strip()[:2000]}",
                          "traceback": None, "exit_code": None, "wall_time_s": time.monotonic() - task.started}
            record = result.pop("record", None)
            if record is not None and (task.force or not is_finished(task.job, self.out)):
                atomic_write_json(task.job.record_path(self.out), record)
            finished.append((task, result))
        if self.timeout_s:
            for ref, task in list(self.inflight.items()):
                if time.monotonic() - task.started > self.timeout_s:
                    self.ray.cancel(ref, force=True)
                    self.inflight.pop(ref)
                    finished.append((task, {"status": FAILED, "traceback": None, "exit_code": None,
                                            "error": f"timed out after {self.timeout_s:g} s (task cancelled)",
                                            "wall_time_s": time.monotonic() - task.started}))
        return finished


# ------------------------------------------------------------------------------------- driver


@dataclass
class JobOutcome:
    job: "JobSpec"
    status: str
    """done, skipped (finished before), busy (running in another sweep) or failed."""
    attempts: int
    record_path: Path
    failure_path: Path | None = None
    error: str | None = None
    wall_time_s: float = 0.0
    resumed: bool = False


@dataclass
class SweepSummary:
    outcomes: list[JobOutcome]
    out: Path
    backend: str
    workers: int
    wall_time_s: float

    def by_status(self, status: str) -> list[JobOutcome]:
        return [o for o in self.outcomes if o.status == status]

    @property
    def done(self) -> list[JobOutcome]:
        return self.by_status(DONE)

    @property
    def skipped(self) -> list[JobOutcome]:
        return self.by_status(SKIPPED)

    @property
    def failed(self) -> list[JobOutcome]:
        return self.by_status(FAILED)

    @property
    def busy(self) -> list[JobOutcome]:
        return self.by_status(BUSY)

    def to_json(self) -> dict[str, Any]:
        return {
            "out": str(self.out), "backend": self.backend, "workers": self.workers,
            "wall_time_s": self.wall_time_s,
            "counts": {s: len(self.by_status(s)) for s in (DONE, SKIPPED, BUSY, FAILED)},
            "jobs": [{"job": asdict(o.job), "job_key": o.job.key(), "status": o.status,
                      "attempts": o.attempts, "resumed": o.resumed, "wall_time_s": o.wall_time_s,
                      "record": str(o.record_path) if o.status in (DONE, SKIPPED) else None,
                      "failure": str(o.failure_path) if o.failure_path else None, "error": o.error}
                     for o in self.outcomes],
        }


def _record_failure(task: _Pending, result: dict[str, Any], out: Path, final: bool) -> Path:
    """Append this attempt to ``seed<N>.failed.json`` (atomically; earlier attempts are kept)."""
    from gsd_bench.io import atomic_write_json

    path = failed_path(task.job, out)
    prev = _read_json(path)
    attempts = prev.get("attempts", []) if prev and prev.get("job_key") == task.job.key() else []
    attempts.append({
        "attempt": task.attempt, "resume": task.resume, "error": result.get("error"),
        "exit_code": result.get("exit_code"), "traceback": result.get("traceback"),
        "host": result.get("host"), "wall_time_s": result.get("wall_time_s"), "finished_at": _now(),
    })
    atomic_write_json(path, {"job": asdict(task.job), "job_key": task.job.key(), "gave_up": final,
                             "command": evaluate_command(task.job), "attempts": attempts})
    return path


def sweep(
    jobs: list["JobSpec"],
    out: Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    retries: int = 1,
    cpus_per_job: float = 1,
    gpus_per_job: float = 0,
    address: str | None = None,
    timeout_s: float | None = None,
    progress: bool = True,
    force: bool = False,
) -> SweepSummary:
    """Run every unfinished job of ``jobs`` into ``out``; returns what happened to each.

    ``force`` re-runs finished jobs too, from scratch. A record's ``job_key`` covers the job's spec;
    a record whose stored config differs from the one its method would use now (a changed preset)
    counts as unfinished too (see ``is_stale``). Code changes are covered by neither: re-run with
    ``force`` after changing code that alters numbers."""
    from gsd_bench.runner import check_writable

    out = Path(out).resolve()
    check_writable(out)
    if retries < 0:
        raise SweepError("--retries must be ≥ 0")
    t0 = time.perf_counter()
    outcomes: dict[str, JobOutcome] = {}
    queue: deque[_Pending] = deque()
    for job in jobs:
        if job.key() in outcomes:
            continue
        if is_finished(job, out) and not force:
            outcomes[job.key()] = JobOutcome(job=job, status=SKIPPED, attempts=0, record_path=job.record_path(out))
        else:
            other = _read_json(job.record_path(out))
            if other is not None and other.get("job_key") != job.key():
                print(f"note: {_show(job.record_path(out))} holds another job's record (budget "
                      f"{other.get('budget')}, overrides {other.get('overrides')}); this sweep replaces it",
                      file=sys.stderr)
            elif other is not None and not force and is_stale(job, other):
                print(f"note: {_show(job.record_path(out))} was made with another config than "
                      f"{job.method}'s current preset for {job.domain}/{job.split}; this sweep re-runs it",
                      file=sys.stderr)
            outcomes[job.key()] = JobOutcome(job=job, status="pending", attempts=0, record_path=job.record_path(out))
            queue.append(_Pending(job=job, attempt=1, resume=False, force=force))
    slots = 0
    if queue:
        runner = _make_backend(backend, out, workers=workers, n_jobs=len(queue), cpus_per_job=cpus_per_job,
                               gpus_per_job=gpus_per_job, address=address, timeout_s=timeout_s)
        slots = runner.slots
        _drive(queue, outcomes, out, retries, progress, runner, force=force)
    return SweepSummary(outcomes=list(outcomes.values()), out=out, backend=backend, workers=slots,
                        wall_time_s=time.perf_counter() - t0)


def _default_workers(workers: int | None, cpus_per_job: float, n_jobs: int) -> int:
    if workers is not None:
        if workers < 1:
            raise SweepError("--workers must be ≥ 1")
        return workers
    return max(1, min(max(1, n_jobs), int((os.cpu_count() or 1) // max(cpus_per_job, 1))))


def _make_backend(name: str, out: Path, *, workers: int | None, n_jobs: int, cpus_per_job: float,
                  gpus_per_job: float, address: str | None, timeout_s: float | None):
    if name == "local":
        if gpus_per_job:
            raise SweepError("the local backend does not schedule GPUs; use --backend ray for --gpus-per-job")
        if address:
            raise SweepError("--address is for --backend ray")
        return LocalBackend(out, workers=_default_workers(workers, cpus_per_job, n_jobs),
                            threads=max(1, int(cpus_per_job)), timeout_s=timeout_s)
    if name == "ray":
        return RayBackend(out, address=address, cpus_per_job=cpus_per_job, gpus_per_job=gpus_per_job,
                          workers=workers, timeout_s=timeout_s)
    raise SweepError(f"unknown backend {name!r}; valid backends: local, ray")


def _label(job: "JobSpec") -> str:
    return f"{job.domain}/{job.split}/{job.method} seed {job.seed}"


def _drive(queue: deque[_Pending], outcomes: dict[str, JobOutcome], out: Path, retries: int,
           progress: bool, backend, *, force: bool = False) -> None:
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    console = Console(stderr=True)
    counts = {DONE: 0, FAILED: 0, BUSY: 0, SKIPPED: 0}
    columns = (TextColumn("[bold]sweep[/] {task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, disable=not progress) as bar, backend:
        bar_id = bar.add_task("", total=len(queue))

        def describe() -> str:
            return (f"{counts[DONE]} done, {counts[FAILED]} failed, {backend.busy()} running"
                    + (f", {counts[BUSY] + counts[SKIPPED]} taken elsewhere" if counts[BUSY] + counts[SKIPPED] else ""))

        while queue or backend.busy():
            while queue and backend.has_room():
                task = queue.popleft()
                # --force starts over on the first attempt; a retry resumes what that attempt saved
                task.resume = should_resume(task.job, out) and not (force and task.attempt == 1)
                outcomes[task.job.key()].resumed |= task.resume
                backend.submit(task)
            bar.update(bar_id, description=describe())
            for task, result in backend.wait():
                o = outcomes[task.job.key()]
                o.attempts, o.wall_time_s = task.attempt, o.wall_time_s + float(result.get("wall_time_s") or 0.0)
                status = result["status"]
                if status == FAILED and task.attempt <= retries:
                    o.failure_path = _record_failure(task, result, out, final=False)
                    console.print(f"[yellow]retry[/] {_label(task.job)} (attempt {task.attempt} failed: "
                                  f"{result.get('error')})")
                    queue.append(_Pending(job=task.job, attempt=task.attempt + 1, resume=False, force=force))
                    continue
                if status == FAILED:
                    o.failure_path = _record_failure(task, result, out, final=True)
                    o.error = result.get("error")
                    console.print(f"[red]failed[/] {_label(task.job)}: {o.error} → {_show(o.failure_path)}",
                                  soft_wrap=True)
                elif status == DONE:
                    failed_path(task.job, out).unlink(missing_ok=True)
                    o.failure_path = None
                    console.print(f"[green]done[/] {_label(task.job)} in {result.get('wall_time_s', 0):.1f} s"
                                  + (" (resumed)" if task.resume else ""), highlight=False)
                if status in (DONE, FAILED):
                    running_path(task.job, out).unlink(missing_ok=True)
                o.status = status
                counts[status] += 1
                bar.update(bar_id, advance=1, description=describe())


def _show(path: Path | None) -> str:
    """A path relative to the working directory when it is below it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def print_summary(summary: SweepSummary, *, max_listed: int = 25) -> None:
    from rich.console import Console

    console = Console()
    console.print(
        f"[bold]sweep finished[/] in {summary.wall_time_s:.1f} s ({summary.backend}, {summary.workers} workers): "
        f"{len(summary.done)} done, {len(summary.skipped)} skipped (already finished), "
        + (f"{len(summary.busy)} running in another sweep, " if summary.busy else "")
        + f"{len(summary.failed)} failed — results in {_show(summary.out)}", highlight=False, soft_wrap=True)
    for title, items in (("done", summary.done), ("failed", summary.failed), ("busy", summary.busy)):
        for o in items[:max_listed]:
            path = _show(o.failure_path if o.status == FAILED else o.record_path)
            extra = f"  [{o.error}]" if o.error else ""
            console.print(f"  {title:6} {path}{extra}", highlight=False, markup=False, soft_wrap=True)
        if len(items) > max_listed:
            console.print(f"  … and {len(items) - max_listed} more {title}")


# ------------------------------------------------------------------------------------------ CLI


def add_parser(subparsers) -> None:
    from gsd_bench.api import TIERS

    s = subparsers.add_parser(
        "sweep", help="run a method × domain × split × seed grid (local processes or Ray), idempotently",
        description="Run every unfinished job of the grid; finished records are skipped, interrupted "
                    "runs resume from their checkpoints, failures are retried and recorded.")
    s.add_argument("--methods", required=True, help="comma-separated method names (see `gsd-bench list`)")
    s.add_argument("--domains", default="pointmaze", help="comma-separated domains (default: pointmaze)")
    s.add_argument("--splits", default="interpolation,extrapolation", help="comma-separated splits (default: both)")
    s.add_argument("--seeds", default="0-4", type=parse_seeds, help="seeds, e.g. 0-4 or 0,2,5-7 (default: 0-4)")
    s.add_argument("--budget", default="quick", choices=TIERS, help="budget tier (default: quick)")
    s.add_argument("--set", action="append", metavar="[METHOD:]KEY=VALUE",
                   help="config override for every method, or for one with METHOD: (repeatable)")
    s.add_argument("--backend", default="local", choices=("local", "ray"), help="where jobs run (default: local)")
    s.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    s.add_argument("--workers", type=int, help="local worker processes / local Ray CPUs (default: CPU count)")
    s.add_argument("--cpus-per-job", type=float, default=1, help="CPUs (torch threads) per job (default: 1)")
    s.add_argument("--gpus-per-job", type=float, default=0, help="GPUs per job, Ray only (default: 0)")
    s.add_argument("--out", default="results", help="results folder (default: results)")
    s.add_argument("--retries", type=int, default=1, help="retries of a failed job (default: 1)")
    s.add_argument("--timeout", type=float, metavar="SECONDS", help="kill a job attempt running longer than this")
    s.add_argument("--force", action="store_true",
                   help="re-run finished jobs too, from scratch (after changing code or presets)")
    s.add_argument("--dry-run", action="store_true", help="print the plan (run / resume / skip) and exit")
    s.add_argument("--summary-json", metavar="PATH", help="also write the summary as JSON to PATH")
    s.add_argument("--no-progress", action="store_true", help="hide the progress bar")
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
    out = Path(args.out)
    if args.dry_run:
        for job in jobs:
            state = "run" if args.force else (
                "skip" if is_finished(job, out) else ("resume" if should_resume(job, out) else "run"))
            print(f"{state:6} {_label(job)}  key {job.key()}  → {job.record_path(out)}")
        return 0
    try:
        summary = sweep(jobs, out, backend=args.backend, workers=args.workers, retries=args.retries,
                        cpus_per_job=args.cpus_per_job, gpus_per_job=args.gpus_per_job, address=args.address,
                        timeout_s=args.timeout, progress=not args.no_progress, force=args.force)
    except SweepError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    print_summary(summary)
    if args.summary_json:
        atomic_write_json(Path(args.summary_json), summary.to_json())
    return 1 if summary.failed else 0
