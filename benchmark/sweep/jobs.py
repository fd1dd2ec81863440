"""A job's files next to its record, and the lock that keeps two sweeps off one job.

Layout (the record's own, ``seed<N>.json`` and ``seed<N>.ckpt/``, is ``gsd_bench.runner``'s)::

    seed<N>.running.json   the attempt in progress (job_key, attempt, pid, host)
    seed<N>.failed.json    the job's failed attempts, with tracebacks (removed on success)
    <out>/.locks/…lock     an advisory lock held while a job runs (released by the OS if a worker dies)
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gsd_bench.sweep.grid import evaluate_command
from gsd_bench.staleness import is_stale

if TYPE_CHECKING:
    from gsd_bench.runner import JobSpec
    from gsd_bench.sweep.attempt import Attempt


def read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object file's content; None if it is missing, unreadable or not an object."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def show(path: Path | None) -> str:
    """A path relative to the working directory when it is below it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


# ------------------------------------------------------------------------------------- paths


def running_path(job: JobSpec, out: Path) -> Path:
    return job.run_dir(out) / f"seed{job.seed}.running.json"


def failed_path(job: JobSpec, out: Path) -> Path:
    return job.run_dir(out) / f"seed{job.seed}.failed.json"


def lock_path(job: JobSpec, out: Path) -> Path:
    rel = job.record_path(out).relative_to(job.root(out)).with_suffix("")
    return job.root(out) / ".locks" / ("--".join(rel.parts) + ".lock")


# --------------------------------------------------------------------------- what is on disk


def own_record(job: JobSpec, out: Path) -> dict[str, Any] | None:
    """The record at the job's path if it is this job's (same ``job_key``), else None."""
    rec = read_json(job.record_path(out))
    return rec if rec is not None and rec.get("job_key") == job.key() else None


def is_finished(job: JobSpec, out: Path) -> bool:
    """A record of this job exists and was made with the config the method would use now."""
    rec = own_record(job, out)
    return rec is not None and not is_stale(job, rec)


def _foreign_keys(job: JobSpec, out: Path) -> set[str]:
    """Job keys that other files at this job's path belong to (evidence its checkpoint is not ours)."""
    from gsd_bench.runner import JobSpec

    keys = set()
    for p in (job.record_path(out), running_path(job, out), failed_path(job, out)):
        obj = read_json(p)
        if obj and obj.get("job_key"):
            keys.add(obj["job_key"])
    saved = read_json(job.checkpoint_dir(out) / "job.json")
    if saved:
        try:
            keys.add(JobSpec(**saved).key())
        except TypeError:
            keys.add("<unreadable job.json>")
    keys.discard(job.key())
    return keys


def should_resume(job: JobSpec, out: Path) -> bool:
    """Resume when the job's checkpoint folder holds something, nothing says it is another job's,
    and it is not the state of a finished run that has since gone stale."""
    ckpt = job.checkpoint_dir(out)
    if not (ckpt.is_dir() and any(ckpt.iterdir())) or _foreign_keys(job, out):
        return False
    rec = own_record(job, out)
    return rec is None or not is_stale(job, rec)


# ------------------------------------------------------------------------------------ writers


def write_running(job: JobSpec, out: Path, *, attempt: int, resume: bool) -> None:
    """Mark the attempt as in progress (``seed<N>.running.json``)."""
    from gsd_bench.io import atomic_write_json

    atomic_write_json(running_path(job, out), {
        "job": asdict(job), "job_key": job.key(), "attempt": attempt, "resume": resume,
        "pid": os.getpid(), "host": socket.gethostname(), "started_at": now(),
    })


def record_failure(job: JobSpec, out: Path, result: Attempt, *, attempt: int, resume: bool,
                   final: bool) -> Path:
    """Append this attempt to ``seed<N>.failed.json`` (atomically; earlier attempts are kept)."""
    from gsd_bench.io import atomic_write_json

    path = failed_path(job, out)
    prev = read_json(path)
    attempts = prev.get("attempts", []) if prev and prev.get("job_key") == job.key() else []
    attempts.append({
        "attempt": attempt, "resume": resume, "error": result.error,
        "exit_code": result.exit_code, "traceback": result.traceback,
        "host": result.host, "wall_time_s": result.wall_time_s, "finished_at": now(),
    })
    atomic_write_json(path, {"job": asdict(job), "job_key": job.key(), "gave_up": final,
                             "command": evaluate_command(job), "attempts": attempts})
    return path


def set_aside(folder: Path) -> Path:
    """Rename ``folder`` to ``<folder>.rejected-<UTC time>[-n]`` (nothing is deleted)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target, n = folder.with_name(f"{folder.name}.rejected-{stamp}"), 1
    while target.exists():
        target, n = folder.with_name(f"{folder.name}.rejected-{stamp}-{n}"), n + 1
    folder.rename(target)
    return target


# -------------------------------------------------------------------------------------- lock


@contextmanager
def job_lock(job: JobSpec, out: Path) -> Iterator[bool]:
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
