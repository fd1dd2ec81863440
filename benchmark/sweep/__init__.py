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

The rooms, each doing one job (lower ones never import higher ones):

==============  ==============================================================================
``grid``        seed lists, ``--set`` scoping, grid expansion, checks, the reproducing command
``attempt``     ``Status`` and ``Attempt``: what one attempt at a job came to
``stale``       ``is_stale``: a record's stored config against its method's plan today
``jobs``        a job's files (``.running.json``, ``.failed.json``, locks) and whether it is done
``worker``      ``execute``: one job (or population) in this process; the local worker's loop
``backends``    ``LocalBackend`` (worker processes) and ``RayBackend``
``population``  ``--population``: the queue's jobs grouped into batched populations
``driver``      ``sweep``: plan, run, resume, retry; ``SweepSummary`` and ``print_summary``
``cli``         ``add_parser`` and ``cmd_sweep``
==============  ==============================================================================

Heavy imports (torch, ray, the runner) happen inside functions so ``gsd-bench --help`` stays fast.
"""

from __future__ import annotations

from gsd_bench.commandlines import format_seeds
from gsd_bench.staleness import StaleCheck, Staleness, check_stale, is_stale
from gsd_bench.sweep.attempt import Attempt, Status
from gsd_bench.sweep.backends import POLL_S, LocalBackend, Pending, RayBackend, make_backend
from gsd_bench.sweep.cli import add_parser, cmd_sweep
from gsd_bench.sweep.driver import JobOutcome, SweepSummary, print_summary, sweep
from gsd_bench.sweep.grid import (MAX_SWEEP_SEEDS, SweepError, check_jobs, evaluate_command, expand_grid,
                                  job_label, parse_overrides, parse_seeds, split_list)
from gsd_bench.sweep.jobs import (failed_path, is_finished, job_lock, lock_path, record_failure, running_path,
                                  should_resume)
from gsd_bench.sweep.worker import execute, worker_main

DONE, SKIPPED, FAILED, BUSY = Status.DONE, Status.SKIPPED, Status.FAILED, Status.BUSY
_job_lock = job_lock
_worker_main = worker_main  # the name a local worker's process target had before this package

__all__ = [
    "Attempt", "Status", "DONE", "SKIPPED", "FAILED", "BUSY",
    "POLL_S", "LocalBackend", "Pending", "RayBackend", "make_backend",
    "add_parser", "cmd_sweep",
    "JobOutcome", "SweepSummary", "print_summary", "sweep",
    "MAX_SWEEP_SEEDS", "SweepError", "check_jobs", "evaluate_command", "expand_grid", "format_seeds", "job_label",
    "parse_overrides", "parse_seeds", "split_list",
    "failed_path", "is_finished", "job_lock", "lock_path", "record_failure", "running_path", "should_resume",
    "StaleCheck", "Staleness", "check_stale", "is_stale",
    "execute", "worker_main",
]
