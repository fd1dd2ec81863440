"""One job run in the calling process (``execute``; a population of jobs: ``execute_population``),
and the local worker process that runs the jobs its driver sends it (``worker_main``)."""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
import traceback
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from gsd_bench.sweep.attempt import Attempt, Status
from gsd_bench.sweep.grid import evaluate_command, job_label
from gsd_bench.sweep.jobs import is_finished, job_lock, set_aside, show, write_running


def _limit_threads(threads: int) -> None:
    # GSD_BENCH_SIM_THREADS: a simulator's thread pool (HalfCheetah) gets the job's CPUs, so N
    # workers on N cores do not each start one thread per core; the learner keeps one thread in
    # pinned numerics (gsd_bench.numerics)
    from gsd_bench import numerics

    variables = numerics.sim_threads(threads)
    os.environ.update(variables)
    import torch

    torch.set_num_threads(int(variables["OMP_NUM_THREADS"]))


def execute(job_fields: dict[str, Any], out: str, *, resume: bool, attempt: int, threads: int = 1,
            return_record: bool = False, force: bool = False, group: list[dict[str, Any]] | None = None,
            device: str = "cpu") -> Attempt:
    """Run one job in the calling process and report what happened (never raises for a job's fault).

    This is what a local worker process or a Ray task runs. It takes the job's lock, re-checks that
    the job is still unfinished, marks the attempt as running and calls ``runner.run``. With
    ``group`` (``sweep --population``) it runs those jobs as one population on ``device`` instead
    (``execute_population``); ``job_fields`` is then the first's.
    """
    from gsd_bench.runner import JobSpec

    _limit_threads(threads)
    if group is not None:
        return execute_population(group, out, resume=resume, attempt=attempt, return_record=return_record,
                                  force=force, device=device)
    job, out_dir = JobSpec(**job_fields), Path(out)
    t0 = time.perf_counter()
    with job_lock(job, out_dir) as locked:
        if not locked:
            return Attempt(status=Status.BUSY)
        if is_finished(job, out_dir) and not force:
            return Attempt(status=Status.SKIPPED)
        write_running(job, out_dir, attempt=attempt, resume=resume)
        try:
            record = run_single(job, out_dir, resume=resume)
        except BaseException as exc:  # a job's fault, even SystemExit from its code, is reported
            if isinstance(exc, KeyboardInterrupt):
                raise
            return Attempt.failed(f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0,
                                  traceback=traceback.format_exc(), host=socket.gethostname())
    return Attempt(status=Status.DONE, wall_time_s=time.perf_counter() - t0, host=socket.gethostname(),
                   record=record if return_record else None)


def run_single(job, out_dir: Path, *, resume: bool) -> dict[str, Any]:
    """``runner.run`` for a sweep job: a state that cannot be resumed is set aside (never deleted)
    and the job starts over once."""
    from gsd_bench.api import ResumeError
    from gsd_bench.runner import run as run_job

    try:
        return run_job(job, out_dir, resume=resume, progress=False, command=evaluate_command(job))
    except ResumeError as exc:  # keep the state that cannot be resumed, start over once
        aside = set_aside(job.checkpoint_dir(out_dir))
        print(f"note: {job_label(job)}: {exc}; moved the checkpoint to {show(aside)} and starting from scratch",
              file=sys.stderr)
        return run_job(job, out_dir, resume=False, progress=False, command=evaluate_command(job))


def execute_population(group: list[dict[str, Any]], out: str, *, resume: bool, attempt: int,
                       return_record: bool = False, force: bool = False, device: str = "cpu") -> Attempt:
    """Run the member jobs ``group`` as one population; the attempt's ``members`` are theirs."""
    from gsd_bench.population import run_population_or_restart
    from gsd_bench.runner import JobSpec
    from gsd_bench.sweep.population import as_population

    jobs, out_dir = [JobSpec(**f) for f in group], Path(out)
    t0 = time.perf_counter()
    attempts: list[Attempt | None] = [None] * len(jobs)
    with ExitStack() as locks:
        runnable = []
        for i, job in enumerate(jobs):
            if not locks.enter_context(job_lock(job, out_dir)):
                attempts[i] = Attempt(status=Status.BUSY)
            elif is_finished(job, out_dir) and not force:
                attempts[i] = Attempt(status=Status.SKIPPED)
            else:
                runnable.append(i)
        for i in runnable:
            write_running(jobs[i], out_dir, attempt=attempt, resume=resume)
        try:
            if runnable and not as_population(len(runnable), jobs[0].method, device):
                records = [run_single(jobs[runnable[0]], out_dir, resume=resume)]
            elif runnable:
                records = run_population_or_restart([jobs[i] for i in runnable], out_dir, resume=resume, device=device,
                                                    commands=[evaluate_command(jobs[i]) for i in runnable])
            else:
                records = []
        except BaseException as exc:  # the population's fault is each running member's
            if isinstance(exc, KeyboardInterrupt):
                raise
            failed = Attempt.failed(f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0,
                                    traceback=traceback.format_exc(), host=socket.gethostname())
            for i in runnable:
                attempts[i] = failed
        else:
            wall = time.perf_counter() - t0
            for i, record in zip(runnable, records):
                attempts[i] = Attempt(status=Status.DONE, wall_time_s=wall, host=socket.gethostname(),
                                      record=record if return_record else None)
    return Attempt(status=Status.DONE, wall_time_s=time.perf_counter() - t0, host=socket.gethostname(),
                   members=[a.to_wire() for a in attempts])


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


def worker_main(conn, threads: int) -> None:
    """A local worker: run the jobs sent over ``conn`` one at a time until told to stop.

    Each message is ``execute``'s keyword arguments; each answer is ``Attempt.to_wire()``."""
    _die_with_parent()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        conn.send(execute(**msg, threads=threads).to_wire())
