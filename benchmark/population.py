"""Population runs: several jobs of one online method trained as one batched computation, each
ending with its own ordinary record (docs/population.md).

``run_population(jobs, out)`` is ``runner.run`` for a group of jobs that differ only in their
seed and in numeric ``--set`` values (``can_share``): each job's record lands at its usual
``<out>/<domain>/<split>/<method>/seed<N>.json`` with its usual ``job_key``, made by the same
evaluation and record code as a single run's (``runner.record_trained``), plus two provenance
keys: ``device`` and ``population`` (size, index, the members' job keys). On CPU a member's
record has the numbers its single run would have, bit for bit (tests/test_population.py), so the
two are interchangeable: leaderboards, staleness checks and sweeps' skip logic work unchanged.

Checkpoints: every ``checkpoint_every`` iterations the population writes its whole state to
``population.pt`` in its first member's checkpoint folder and each member's state, in the single
run's format, to its own ``train_state.pt`` — so a killed population resumes as a population, or
its members resume one by one as ordinary runs.
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from gsd_bench import demos as demos_mod
from gsd_bench.api import ResumeError, RunContext, planned_config
from gsd_bench.curves import CURVE_POINTS
from gsd_bench.plugins import make_method
from gsd_bench.runner import (ConfigError, JobSpec, apply_overrides, check_writable, git_commit, make_curve, make_task,
                              record_trained, validate)

DEVICES = ("cpu", "cuda")


class PopulationJobError(ConfigError):
    """Jobs that cannot be one population (another domain, method or budget; clashing paths)."""


def population_key(job: JobSpec) -> tuple[str, str, str, str]:
    """What every member of a population shares: (method, domain, split, budget)."""
    return (job.method, job.domain, job.split, job.budget)


def twin(method: Any) -> type | None:
    """The population class a method instance names through its ``population_twin()`` hook (the
    method API's optional hook; None: it has none and runs alone)."""
    hook = getattr(method, "population_twin", None)
    return hook() if callable(hook) else None


@functools.lru_cache(maxsize=None)
def supports(method: str) -> bool:
    """Whether ``method`` (a registered name or ``module:Class``) has a population twin."""
    try:
        return twin(make_method(method)) is not None
    except Exception:  # not loadable: the ordinary path reports it
        return False


@functools.lru_cache(maxsize=None)
def _plan(method: str, domain: str, split: str, overrides: tuple[tuple[str, str], ...]) -> dict | None:
    """The config ``method`` would run with (None: it cannot say, or cannot be planned); once per
    distinct job config (a sweep's seeds share one)."""
    try:
        m = make_method(method)
        apply_overrides(m, method, dict(overrides))
        return planned_config(m, domain, split)
    except Exception:
        return None


def can_share(a: JobSpec, b: JobSpec) -> bool:
    """Whether jobs a and b can be members of one population: same method, domain, split and
    budget tier, and planned configs that differ only in the twin's per-member options."""
    if population_key(a) != population_key(b) or not supports(a.method):
        return False
    per_member = twin(make_method(a.method)).member_options
    plans = [_plan(j.method, j.domain, j.split, tuple(sorted(j.overrides.items()))) for j in (a, b)]
    if plans[0] is None or plans[1] is None:
        return False
    keys = set(plans[0]) | set(plans[1])
    if any(plans[0].get(k) != plans[1].get(k) for k in keys - per_member):
        return False
    return (plans[0].get("bc_weight", 0) > 0) == (plans[1].get("bc_weight", 0) > 0)


def saved_point(job: JobSpec, out: Path) -> int | None:
    """The iteration after which ``job``'s checkpoint folder under ``out`` holds its training state
    (None: none, or its method's twin cannot tell) — through the twin's ``saved_iteration``."""
    if not supports(job.method):
        return None
    hook = getattr(twin(make_method(job.method)), "saved_iteration", None)
    return hook(job.checkpoint_dir(out)) if callable(hook) else None


def group_jobs(jobs: Sequence[JobSpec], size: int, points: dict[str, int | None] | None = None) -> list[list[JobSpec]]:
    """``jobs`` in populations of at most ``size`` members, in their order: consecutive jobs join
    the current population while they can share it (``can_share`` with its first member); jobs of
    methods without a population twin stay alone (one-job groups run as ordinary single runs).
    ``points`` (job key → the iteration its resumable state was saved after, None: starts afresh)
    keeps apart jobs that would resume from different points, so that no saved state is thrown
    away: a population starts from one point for all its members."""
    points = points or {}
    groups: list[list[JobSpec]] = []
    for job in jobs:
        g = groups[-1] if groups else None
        if (supports(job.method) and g is not None and len(g) < size and can_share(g[0], job)
                and points.get(job.key()) == points.get(g[0].key())
                and all(j.record_path(Path(".")) != job.record_path(Path(".")) for j in g)):
            g.append(job)
        else:
            groups.append([job])
    return groups


def check_device(device: str) -> None:
    """``PopulationJobError`` unless ``device`` is ``cpu``, or ``cuda[:<index>]`` with CUDA present."""
    if device not in DEVICES and not (device.startswith("cuda:") and device[5:].isdigit()):
        raise PopulationJobError(f"unknown device {device!r}; valid devices: cpu, cuda, cuda:<index>")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise PopulationJobError(f"--device {device}: this torch has no CUDA device (torch {torch.__version__})")
        count = torch.cuda.device_count()
        if device.startswith("cuda:") and int(device[5:]) >= count:
            raise PopulationJobError(f"--device {device}: this machine has {count} CUDA device(s), "
                                     f"cuda:0 … cuda:{count - 1}")


STATE_FILE = "population.pt"
"""Where in its first member's checkpoint folder a population keeps its resumable state (the
twins' ``state_file``; a test checks they agree)."""


def state_path(job: JobSpec, out: Path) -> Path:
    """Where a population whose first member is ``job`` keeps its resumable state."""
    return job.checkpoint_dir(out) / STATE_FILE


def run_population(jobs: Sequence[JobSpec], out: Path | Sequence[Path], *, resume: bool = False,
                   device: str = "cpu", demos_dir: Path | None = None,
                   commands: Sequence[list[str]] | None = None, curve_points: int = CURVE_POINTS) -> list[dict[str, Any]]:
    """Train ``jobs`` as one population, then evaluate and record each; returns the records.

    ``out``: the results folder, or one per job (a tuning grid keeps its points in separate
    folders). ``resume``: continue from the population's state, or else from its members'
    single-run states when all are at one iteration. ``commands``: each record's ``command``
    (default: this process's argv)."""
    jobs = list(jobs)
    if not jobs:
        raise PopulationJobError("a population needs at least one job")
    outs = [Path(out)] * len(jobs) if isinstance(out, (str, Path)) else [Path(o) for o in out]
    if len(outs) != len(jobs):
        raise PopulationJobError(f"{len(jobs)} jobs but {len(outs)} results folders")
    check_device(device)
    keys = {population_key(j) for j in jobs}
    if len(keys) != 1:
        raise PopulationJobError(f"a population's jobs must share method, domain, split and budget; got {sorted(keys)}")
    paths = [j.record_path(o) for j, o in zip(jobs, outs)]
    if len(set(paths)) != len(paths):
        raise PopulationJobError("two jobs of the population would write the same record "
                                 f"({', '.join(str(p) for p in paths)})")
    spec, budget = validate(jobs[0])
    for j in jobs[1:]:
        validate(j)
    demo_set = demos_mod.load(jobs[0].domain, demos_dir)
    train_demos, val_demos = demo_set.split(jobs[0].split)
    members = []
    for j in jobs:
        m = make_method(j.method)
        apply_overrides(m, j.method, j.overrides)
        members.append(m)
    cls = twin(members[0])
    if cls is None:
        raise PopulationJobError(f"{jobs[0].method!r} cannot be trained as a population (its class names no "
                                 "population_twin); run it with --population 1")
    for j, o in zip(jobs, outs):
        check_writable(j.run_dir(o))
    task = make_task(spec, jobs[0].split, val_demos)
    curves = [make_curve(j, spec, budget, m, demo_set, j.checkpoint_dir(o), resume=resume) if curve_points > 0 else None
              for m, j, o in zip(members, jobs, outs)]
    for m, j, o, curve in zip(members, jobs, outs, curves):
        m.set_context(RunContext(checkpoint_dir=j.checkpoint_dir(o), resume=resume, progress=False, curve=curve,
                                 curve_points=curve_points))
    started = git_commit()  # as runner.run: the commit that trains, not the one at the end
    t0 = time.perf_counter()
    try:
        population = cls(members, [j.seed for j in jobs], device=device, state_path=state_path(jobs[0], outs[0]),
                         resume=resume)
        population.fit(task, train_demos, budget=budget)
    except cls.error as exc:  # members the twin cannot batch together
        raise PopulationJobError(str(exc)) from exc
    fit_time = time.perf_counter() - t0
    job_keys = [j.key() for j in jobs]
    records = []
    for k, (m, j, o) in enumerate(zip(members, jobs, outs)):
        provenance = {"device": str(population.device),
                      "population": {"size": len(jobs), "index": k, "job_keys": job_keys,
                                     "exact": bool(population.exact), "fit_time_s": fit_time}}
        command = list(commands[k]) if commands is not None else list(sys.argv)
        records.append(record_trained(j, o, m, fit_time=fit_time, command=command, extra=provenance,
                                      started_commit=started, curve=curves[k], demo_set=demo_set))
    return records


def run_population_or_restart(jobs: Sequence[JobSpec], out: Path | Sequence[Path], *, resume: bool,
                              **kwargs) -> list[dict[str, Any]]:
    """``run_population``; a state that cannot be resumed is set aside (renamed, never deleted)
    and the population starts from scratch, as a sweep does for a single run."""
    try:
        return run_population(jobs, out, resume=resume, **kwargs)
    except ResumeError as exc:
        first_out = Path(out) if isinstance(out, (str, Path)) else Path(list(out)[0])
        path = state_path(jobs[0], first_out)
        if path.exists():
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            path.rename(path.with_name(f"{path.name}.rejected-{stamp}"))
        print(f"note: population of {len(jobs)} jobs: {exc}; starting from scratch", file=sys.stderr)
        return run_population(jobs, out, resume=False, **kwargs)


__all__ = ["DEVICES", "PopulationJobError", "can_share", "check_device", "group_jobs", "population_key", "saved_point",
           "run_population", "run_population_or_restart", "state_path", "supports"]

