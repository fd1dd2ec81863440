"""The sweep loop: plan (skip the finished, note the replaced), run on a backend, resume, retry,
and the summary of what happened to each job."""

from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gsd_bench.sweep.attempt import Status
from gsd_bench.sweep.backends import Pending, make_backend
from gsd_bench.sweep.grid import SweepError, job_label
from gsd_bench.sweep.jobs import (failed_path, is_finished, read_json, record_failure, running_path,
                                  should_resume, show)
from gsd_bench.staleness import check_stale, is_stale

if TYPE_CHECKING:
    from gsd_bench.runner import JobSpec


@dataclass
class JobOutcome:
    job: JobSpec
    status: Status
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

    def by_status(self, status: Status) -> list[JobOutcome]:
        return [o for o in self.outcomes if o.status == status]

    @property
    def done(self) -> list[JobOutcome]:
        return self.by_status(Status.DONE)

    @property
    def skipped(self) -> list[JobOutcome]:
        return self.by_status(Status.SKIPPED)

    @property
    def failed(self) -> list[JobOutcome]:
        return self.by_status(Status.FAILED)

    @property
    def busy(self) -> list[JobOutcome]:
        return self.by_status(Status.BUSY)

    def to_json(self) -> dict[str, Any]:
        return {
            "out": str(self.out), "backend": self.backend, "workers": self.workers,
            "wall_time_s": self.wall_time_s,
            "counts": {s.value: len(self.by_status(s)) for s in (Status.DONE, Status.SKIPPED, Status.BUSY,
                                                                 Status.FAILED)},
            "jobs": [{"job": asdict(o.job), "job_key": o.job.key(), "status": o.status.value,
                      "attempts": o.attempts, "resumed": o.resumed, "wall_time_s": o.wall_time_s,
                      "record": str(o.record_path) if o.status in (Status.DONE, Status.SKIPPED) else None,
                      "failure": str(o.failure_path) if o.failure_path else None, "error": o.error}
                     for o in self.outcomes],
        }


def sweep(
    jobs: list[JobSpec],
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
    population: int | str = 1,
    device: str = "cpu",
) -> SweepSummary:
    """Run every unfinished job of ``jobs`` into ``out``; returns what happened to each.

    ``force`` re-runs finished jobs too, from scratch. A record's ``job_key`` covers the job's spec;
    a record whose stored config differs from the one its method would use now (a changed preset)
    counts as unfinished too (see ``is_stale``). Code changes are covered by neither: re-run with
    ``force`` after changing code that alters numbers.

    ``population`` > 1 (``"auto"``: ``sweep.population.auto_size``) trains up to that many jobs
    that differ only in seed (and numeric options) as one batched population on ``device``
    (``gsd_bench.sweep.population``); every job still gets its own record, outcome, retries and
    checkpoint, as without it."""
    from gsd_bench.runner import check_writable

    out = Path(out).resolve()
    check_writable(out)
    if retries < 0:
        raise SweepError("--retries must be ≥ 0")
    if population != "auto" and (not isinstance(population, int) or population < 1):
        raise SweepError(f"--population must be ≥ 1 or 'auto', got {population!r}")
    t0 = time.perf_counter()
    outcomes, queue = _plan(jobs, out, force=force)
    slots = 0
    if queue:
        runner = make_backend(backend, out, workers=workers, n_jobs=len(queue), cpus_per_job=cpus_per_job,
                              gpus_per_job=gpus_per_job, address=address, timeout_s=timeout_s)
        slots = runner.slots
        if population == "auto":  # sized by the tasks this backend runs at once (Ray: the cluster's)
            from gsd_bench.sweep.population import auto_size

            population = auto_size(len(queue), slots)
        if population > 1 or device != "cpu":  # off the CPU a lone job is a population of 1 there
            from gsd_bench.sweep.population import group_pending

            queue = group_pending(queue, population, device=device, out=out, force=force)
        _drive(queue, outcomes, out, retries, progress, runner, force=force)
    return SweepSummary(outcomes=list(outcomes.values()), out=out, backend=backend, workers=slots,
                        wall_time_s=time.perf_counter() - t0)


def _plan(jobs: list[JobSpec], out: Path, *, force: bool) -> tuple[dict[str, JobOutcome], deque[Pending]]:
    """Each distinct job's outcome so far (skipped, or pending) and the queue of first attempts."""
    outcomes: dict[str, JobOutcome] = {}
    queue: deque[Pending] = deque()
    for job in jobs:
        if job.key() in outcomes:
            continue
        if is_finished(job, out) and not force:
            outcomes[job.key()] = JobOutcome(job=job, status=Status.SKIPPED, attempts=0,
                                             record_path=job.record_path(out))
            continue
        other = read_json(job.record_path(out))
        if other is not None and other.get("job_key") != job.key():
            print(f"note: {show(job.record_path(out))} holds another job's record (budget "
                  f"{other.get('budget')}, overrides {other.get('overrides')}); this sweep replaces it",
                  file=sys.stderr)
        elif other is not None and not force and is_stale(job, other):
            why = check_stale(job, other).reason or (f"was made with another config than {job.method}'s current "
                                                     f"preset for {job.domain}/{job.split}")
            print(f"note: {show(job.record_path(out))} {why}; this sweep re-runs it", file=sys.stderr)
        outcomes[job.key()] = JobOutcome(job=job, status=Status.PENDING, attempts=0,
                                         record_path=job.record_path(out))
        queue.append(Pending(job=job, attempt=1, resume=False, force=force))
    return outcomes, queue


def _drive(queue: deque[Pending], outcomes: dict[str, JobOutcome], out: Path, retries: int,
           progress: bool, backend, *, force: bool = False) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    console = Console(stderr=True)
    counts = {Status.DONE: 0, Status.FAILED: 0, Status.BUSY: 0, Status.SKIPPED: 0}
    columns = (TextColumn("[bold]sweep[/] {task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, disable=not progress) as bar, backend:
        bar_id = bar.add_task("", total=len(queue))

        def describe() -> str:
            elsewhere = counts[Status.BUSY] + counts[Status.SKIPPED]
            return (f"{counts[Status.DONE]} done, {counts[Status.FAILED]} failed, {backend.busy()} running"
                    + (f", {elsewhere} taken elsewhere" if elsewhere else ""))

        while queue or backend.busy():
            while queue and backend.has_room():
                task = queue.popleft()
                # --force starts over on the first attempt; a retry resumes what that attempt saved
                for member in task.members():  # a population's member jobs, or the job itself
                    member.resume = should_resume(member.job, out) and not (force and member.attempt == 1)
                    outcomes[member.job.key()].resumed |= member.resume
                task.resume = any(m.resume for m in task.members())
                backend.submit(task)
            bar.update(bar_id, description=describe())
            for task, result in backend.wait():
                o = outcomes[task.job.key()]
                o.attempts, o.wall_time_s = task.attempt, o.wall_time_s + result.wall_time_s
                if result.status is Status.FAILED and task.attempt <= retries:
                    o.failure_path = record_failure(task.job, out, result, attempt=task.attempt,
                                                    resume=task.resume, final=False)
                    console.print(f"[yellow]retry[/] {escape(job_label(task.job))} (attempt {task.attempt} failed: "
                                  f"{escape(str(result.error))})")
                    queue.append(Pending(job=task.job, attempt=task.attempt + 1, resume=False, force=force))
                    continue
                if result.status is Status.FAILED:
                    o.failure_path = record_failure(task.job, out, result, attempt=task.attempt,
                                                    resume=task.resume, final=True)
                    o.error = result.error
                    console.print(f"[red]failed[/] {escape(job_label(task.job))}: {escape(str(o.error))} → "
                                  f"{escape(show(o.failure_path))}",
                                  soft_wrap=True)
                elif result.status is Status.DONE:
                    failed_path(task.job, out).unlink(missing_ok=True)
                    o.failure_path = None
                    console.print(f"[green]done[/] {escape(job_label(task.job))} in {result.wall_time_s:.1f} s"
                                  + (" (resumed)" if task.resume else ""), highlight=False)
                if result.status in (Status.DONE, Status.FAILED):
                    running_path(task.job, out).unlink(missing_ok=True)
                o.status = result.status
                counts[result.status] += 1
                bar.update(bar_id, advance=1, description=describe())


def print_summary(summary: SweepSummary, *, max_listed: int = 25) -> None:
    from rich.console import Console
    from rich.markup import escape

    console = Console()
    console.print(
        f"[bold]sweep finished[/] in {summary.wall_time_s:.1f} s ({summary.backend}, {summary.workers} workers): "
        f"{len(summary.done)} done, {len(summary.skipped)} skipped (already finished), "
        + (f"{len(summary.busy)} running in another sweep, " if summary.busy else "")
        + f"{len(summary.failed)} failed — results in {escape(show(summary.out))}", highlight=False, soft_wrap=True)
    for title, items in (("done", summary.done), ("failed", summary.failed), ("busy", summary.busy)):
        for o in items[:max_listed]:
            path = show(o.failure_path if o.status == Status.FAILED else o.record_path)
            extra = f"  [{o.error}]" if o.error else ""
            console.print(f"  {title:6} {path}{extra}", highlight=False, markup=False, soft_wrap=True)
        if len(items) > max_listed:
            console.print(f"  … and {len(items) - max_listed} more {title}")
