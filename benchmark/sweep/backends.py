"""Where jobs run: ``LocalBackend`` (worker processes on this machine) and ``RayBackend``.

A backend takes ``Pending`` tasks (``submit``) and hands back each one's ``Attempt`` as it ends
(``wait``); a worker that dies or overruns its time becomes a failed attempt here, since it can
no longer report one itself.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gsd_bench.numerics import child_env
from gsd_bench.sweep.attempt import Attempt
from gsd_bench.sweep.grid import SweepError
from gsd_bench.sweep.jobs import is_finished
from gsd_bench.sweep.worker import execute, worker_main

if TYPE_CHECKING:
    from gsd_bench.runner import JobSpec

POLL_S = 0.25


@dataclass
class Pending:
    """One attempt at a job, queued or running."""

    job: JobSpec
    attempt: int
    resume: bool
    started: float = field(default_factory=time.monotonic)
    force: bool = False
    group: list[Pending] | None = None
    """A population (``sweep --population``): its member jobs' own attempts, run as one task
    (``job`` is the first member's); None for an ordinary job."""
    device: str = "cpu"
    """Where a population trains (``--device``)."""

    def members(self) -> list[Pending]:
        """The attempts this task stands for: the population's members, or itself."""
        return self.group if self.group is not None else [self]

    def running_for(self) -> float:
        return time.monotonic() - self.started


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


# --------------------------------------------------------------------------------------- local


class _Slot:
    """One long-lived worker process (restarted if it dies) and the job it is running."""

    def __init__(self, ctx, threads: int) -> None:
        self.ctx, self.threads = ctx, threads
        self.proc = None
        self.conn = None
        self.task: Pending | None = None

    def ensure_started(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            return
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=worker_main, args=(child, self.threads), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent

    def submit(self, task: Pending, out: Path) -> None:
        self.ensure_started()
        self.task = task
        task.started = time.monotonic()
        msg = {"job_fields": asdict(task.job), "out": str(out), "resume": task.resume,
               "attempt": task.attempt, "force": task.force}
        if task.group is not None:  # a population: only then the new keys (older workers never get them)
            msg |= {"group": [asdict(p.job) for p in task.group], "device": task.device}
        self.conn.send(msg)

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

    def __enter__(self) -> LocalBackend:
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

    def submit(self, task: Pending) -> None:
        next(s for s in self._slots if s.task is None).submit(task, self.out)

    def wait(self) -> list[tuple[Pending, Attempt]]:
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
                    result = Attempt.from_wire(s.conn.recv())
                except (EOFError, OSError):
                    result = None
            if result is None and not s.proc.is_alive():
                code = s.kill()
                result = Attempt.failed(_describe_exit(code), exit_code=code, wall_time_s=s.task.running_for())
            elif result is None and self.timeout_s and s.task.running_for() > self.timeout_s * len(s.task.members()):
                # a population's task gets --timeout per member job it trains
                limit = self.timeout_s * len(s.task.members())
                code = s.kill()
                result = Attempt.failed(f"timed out after {limit:g} s (worker killed)", exit_code=code,
                                        wall_time_s=s.task.running_for())
            if result is not None:
                finished += _per_member(s.task, result)
                s.task = None
        return finished


def _per_member(task: Pending, result: Attempt) -> list[tuple[Pending, Attempt]]:
    """(attempt, result) per job: a population's result is split into its members' own (a
    population that died or timed out failed for each of its members)."""
    if task.group is None:
        return [(task, result)]
    members = result.member_attempts()
    if len(members) != len(task.group):
        members = [result.without_record()] * len(task.group)
    return list(zip(task.group, members))


# ----------------------------------------------------------------------------------------- ray


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"the ray backend needs Ray: pip install gsd-bench[ray] ({exc})") from exc
    return ray


class RayBackend:
    """Ray tasks with per-job CPU/GPU requests, on the cluster at ``address`` or a local instance.

    Results come back to the driver, which writes any record missing from its results folder, so
    the cluster need not share a filesystem (resuming a job on another node does need one). A
    population (``--population``) is one Ray task with the job's CPU/GPU request; its members'
    records come back with its result.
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
        # a worker starts with this process's numerics (pinned or native), on any node of the
        # cluster; Ray merges these variables into the job's own (e.g. its PYTHONPATH)
        self._remote = self.ray.remote(max_retries=0, runtime_env={"env_vars": child_env()})(execute)
        self.inflight: dict[Any, Pending] = {}

    def __enter__(self) -> RayBackend:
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

    def submit(self, task: Pending) -> None:
        task.started = time.monotonic()
        population = ({"group": [asdict(p.job) for p in task.group], "device": task.device}
                      if task.group is not None else {})  # one Ray task trains the whole population
        ref = self._remote.options(num_cpus=self.cpus, num_gpus=self.gpus).remote(
            asdict(task.job), str(self.out), resume=task.resume, attempt=task.attempt,
            threads=max(1, int(self.cpus)), return_record=True, force=task.force, **population)
        self.inflight[ref] = task

    def wait(self) -> list[tuple[Pending, Attempt]]:
        from gsd_bench.runner import write_record

        if not self.inflight:
            return []
        ready, _ = self.ray.wait(list(self.inflight), num_returns=len(self.inflight), timeout=POLL_S)
        finished = []
        for ref in ready:
            task = self.inflight.pop(ref)
            try:
                result = self.ray.get(ref)
            except self.ray.exceptions.RayError as exc:
                result = Attempt.failed(f"{type(exc).__name__}: {str(exc).strip()[:2000]}",
                                        wall_time_s=task.running_for())
            for member, attempt in _per_member(task, result):  # a population's records come back per member
                if attempt.record is not None and (member.force or not is_finished(member.job, self.out)):
                    write_record(member.job.record_path(self.out), attempt.record)
                finished.append((member, attempt.without_record()))
        if self.timeout_s:
            for ref, task in list(self.inflight.items()):
                limit = self.timeout_s * len(task.members())  # a population gets --timeout per member
                if task.running_for() > limit:
                    self.ray.cancel(ref, force=True)
                    self.inflight.pop(ref)
                    failed = Attempt.failed(f"timed out after {limit:g} s (task cancelled)",
                                            wall_time_s=task.running_for())
                    finished += _per_member(task, failed)
        return finished


# -------------------------------------------------------------------------------------- choice


def default_workers(workers: int | None, cpus_per_job: float, n_jobs: int) -> int:
    """``--workers``, or by default one per CPU (per ``cpus_per_job``), at most one per job."""
    if workers is not None:
        if workers < 1:
            raise SweepError("--workers must be ≥ 1")
        return workers
    return max(1, min(max(1, n_jobs), int((os.cpu_count() or 1) // max(cpus_per_job, 1))))


def make_backend(name: str, out: Path, *, workers: int | None, n_jobs: int, cpus_per_job: float,
                 gpus_per_job: float, address: str | None, timeout_s: float | None):
    """The backend called ``name`` (``local`` or ``ray``), or ``SweepError`` for bad options."""
    if name == "local":
        if gpus_per_job:
            raise SweepError("the local backend does not schedule GPUs; use --backend ray for --gpus-per-job")
        if address:
            raise SweepError("--address is for --backend ray")
        return LocalBackend(out, workers=default_workers(workers, cpus_per_job, n_jobs),
                            threads=max(1, int(cpus_per_job)), timeout_s=timeout_s)
    if name == "ray":
        return RayBackend(out, address=address, cpus_per_job=cpus_per_job, gpus_per_job=gpus_per_job,
                          workers=workers, timeout_s=timeout_s)
    raise SweepError(f"unknown backend {name!r}; valid backends: local, ray")
