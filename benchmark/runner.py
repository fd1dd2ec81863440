"""One run = one pure job: (method, domain, split, seed, budget, overrides) -> one JSON record.

Layout under the results folder::

    <out>/<domain>/<split>/<method>/seed<seed>.json    the run record (written atomically)
    <out>/<domain>/<split>/<method>/seed<seed>.ckpt/   job.json, the trained model, training state
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gsd_bench import demos as demos_mod
from gsd_bench import numerics
from gsd_bench.api import TIERS, Budget, RunContext, Task, method_config, method_diagnostics
from gsd_bench.curves import CURVE_FILE, CURVE_POINTS, CurveRecorder, demo_reproduction
from gsd_bench.domains import get_domain
from gsd_bench.domains.base import DomainSpec
from gsd_bench.evaluator import evaluate_pool
from gsd_bench.io import atomic_write_json
from gsd_bench.plugins import make_method, method_source
from gsd_bench.provenance import SOURCE_PATHS, cpu_kind, cpu_label, git_commit, versions  # noqa: F401  (re-exported)
from gsd_bench.splits import check_split

SCHEMA_VERSION = 1


class BudgetError(ValueError):
    pass


class OutputError(RuntimeError):
    pass


class ConfigError(ValueError):
    pass



def get_budget(spec: DomainSpec, tier: str) -> Budget:
    if tier not in TIERS:
        raise BudgetError(f"unknown budget {tier!r}; valid budgets: {', '.join(TIERS)}")
    return spec.budgets[tier]


@dataclass(frozen=True, kw_only=True)
class JobSpec:
    """Everything that determines a run's numbers."""

    method: str
    domain: str = "pointmaze"
    split: str = "extrapolation"
    seed: int = 0
    budget: str = "quick"
    overrides: dict[str, str] = field(default_factory=dict)
    folder: str = ""
    """Where, not what: a sub-folder of the results folder that holds this job's files (a tuning
    grid's point, ``<out>/<point>/``); not part of ``key()``, so a record keeps its key wherever
    the sweep that made it was rooted."""

    def __post_init__(self) -> None:
        parts = Path(self.folder).parts
        if Path(self.folder).is_absolute() or ".." in parts:
            raise ConfigError(f"a job's folder must be a relative path inside the results folder, got {self.folder!r}")

    def key(self) -> str:
        """A stable hash of the spec (sweeps use it to skip finished runs)."""
        fields = asdict(self)
        del fields["folder"]
        blob = json.dumps(fields, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def root(self, out: Path) -> Path:
        """The results folder this job's record tree hangs from: ``out``, or its ``folder`` in it."""
        return Path(out) / self.folder

    def run_dir(self, out: Path) -> Path:
        return self.root(out) / self.domain / self.split / _safe(self.method)

    def record_path(self, out: Path) -> Path:
        return self.run_dir(out) / f"seed{self.seed}.json"

    def checkpoint_dir(self, out: Path) -> Path:
        return self.run_dir(out) / f"seed{self.seed}.ckpt"


def _safe(name: str) -> str:
    """Method names like ``pkg.mod:Class`` become folder-safe."""
    return name.replace(":", "--").replace("/", "_")


SEED_MAX = 2**31 - 1
"""Seeds are integers in [0, SEED_MAX] (what every random generator used here accepts)."""


def check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
        raise ConfigError(f"seed must be an integer in [0, {SEED_MAX}], got {seed!r}; e.g. --seed 0")
    return seed


def validate(job: JobSpec) -> tuple[DomainSpec, Budget]:
    """Check domain, split, seed and budget before any work; raises with the valid choices."""
    check_seed(job.seed)
    spec = get_domain(job.domain)
    check_split(job.split)
    return spec, get_budget(spec, job.budget)


def make_task(spec: DomainSpec, split: str, validation_demos) -> Task:
    return Task(
        domain_id=spec.id, split=split, obs_dim=spec.obs_dim, act_dim=spec.act_dim,
        action_low=spec.action_low.copy(), action_high=spec.action_high.copy(),
        horizon=spec.horizon, make_env=spec.make_env, validation_demos=tuple(validation_demos),
    )


def check_writable(folder: Path) -> None:
    """Fail before training, not after, when the results folder cannot be written."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe."):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write results to {folder}: {exc.strerror or exc}; choose another --out") from exc


def apply_overrides(method: Any, name: str, overrides: dict[str, str]) -> None:
    if not overrides:
        return
    setter = getattr(method, "set_overrides", None)
    if not callable(setter):
        raise ConfigError(f"method {name!r} takes no --set options (it has no set_overrides())")
    try:
        setter(dict(overrides))
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"method {name!r}: bad --set option: {exc}") from exc


def run(
    job: JobSpec,
    out: Path,
    *,
    resume: bool = False,
    tensorboard_dir: Path | None = None,
    progress: bool = True,
    demos_dir: Path | None = None,
    command: list[str] | None = None,
    method: Any = None,
    curve_points: int = CURVE_POINTS,
) -> dict[str, Any]:
    """Train (if the method learns), evaluate, write and return the run record. ``method``: an
    instance to use instead of building ``job.method`` from the registry (the Python API);
    ``curve_points``: learning-curve points of an online method (0: none)."""
    spec, budget = validate(job)
    demo_set = demos_mod.load(job.domain, demos_dir)
    train_demos, val_demos = demo_set.split(job.split)
    method = make_method(job.method) if method is None else method
    apply_overrides(method, job.method, job.overrides)  # bad options are refused before anything is written
    check_writable(job.run_dir(out))
    task = make_task(spec, job.split, val_demos)
    ckpt = job.checkpoint_dir(out)
    set_context = getattr(method, "set_context", None)
    curve = None
    if callable(set_context):
        curve = make_curve(job, spec, budget, method, demo_set, ckpt, resume=resume) if curve_points > 0 else None
        set_context(RunContext(checkpoint_dir=ckpt, resume=resume, tensorboard_dir=tensorboard_dir, progress=progress,
                               curve=curve, curve_points=curve_points))
    started = git_commit()  # the code that trains: a commit made during the run must not be credited
    numerics.enforce()
    t0 = time.perf_counter()
    try:
        method.fit(task, train_demos, budget=budget, seed=job.seed)
    except SystemExit as exc:  # a plug-in must not end the process silently with no record
        raise RuntimeError(f"method {job.method!r} called sys.exit({exc.code!r}) during fit(); no record "
                           f"was written") from exc
    fit_time = time.perf_counter() - t0
    saved = _save_model(method, job, ckpt)
    return _score_and_write(job, spec, budget, method, out, fit_time, saved, command, started_commit=started,
                            curve=curve, demo_set=demo_set)


def make_curve(job: JobSpec, spec: DomainSpec, budget: Budget, method: Any, demo_set: demos_mod.DemoSet,
               ckpt: Path, *, resume: bool) -> CurveRecorder:
    """The learning-curve recorder a run hands its method (``RunContext.curve``)."""
    train_demos, _ = demo_set.split(job.split)
    return CurveRecorder(spec=spec, split=job.split, seed=job.seed, pool_size=budget.pool_size, demos=train_demos,
                         factors=demo_set.train_factors(job.split), method=method, path=ckpt / CURVE_FILE,
                         resume=resume)


def _save_model(method: Any, job: JobSpec, ckpt: Path) -> bool:
    save = getattr(method, "save", None)
    if not callable(save):
        return False
    ckpt.mkdir(parents=True, exist_ok=True)
    save(ckpt)
    atomic_write_json(ckpt / "job.json", asdict(job))
    return True


def record_trained(job: JobSpec, out: Path, method: Any, *, fit_time: float, command: list[str] | None = None,
                   extra: dict[str, Any] | None = None, started_commit: str | None = None,
                   curve: CurveRecorder | None = None, demo_set: demos_mod.DemoSet | None = None) -> dict[str, Any]:
    """Save, evaluate and record a method already trained for ``job`` — what ``run`` does after
    ``fit`` — e.g. one member of a population (``gsd_bench.population``). ``extra``: keys added to
    the record (never replacing a standard one), such as the population's provenance;
    ``started_commit``: ``git_commit()`` as training began (default: read now)."""
    spec, budget = validate(job)
    saved = _save_model(method, job, job.checkpoint_dir(out))
    return _score_and_write(job, spec, budget, method, out, fit_time, saved, command, extra=extra,
                            started_commit=started_commit, curve=curve, demo_set=demo_set)


@dataclass(frozen=True)
class LoadedModel:
    """A trained method rebuilt from its checkpoint folder."""

    method: Any
    job: JobSpec
    """The job the checkpoint was trained by."""
    spec: DomainSpec
    task: Task


def load_checkpoint(checkpoint: Path, *, demos_dir: Path | None = None, method: str | None = None) -> LoadedModel:
    """Rebuild a trained method from ``…/seed<N>.ckpt`` (its ``job.json``, overrides and ``load``).

    ``job.json`` is a file, so its method is resolved by registered name only: a
    ``package.module:Class`` name in it is imported only when the caller names the same method
    (``method``: what the user typed, e.g. ``evaluate --checkpoint … --method pkg.mod:Class``)."""
    checkpoint = Path(checkpoint)
    job_file = checkpoint / "job.json"
    if not job_file.exists():
        raise OutputError(f"{checkpoint} is not a checkpoint folder (no job.json); pass a seed<N>.ckpt folder")
    try:
        fields = json.loads(job_file.read_text())
        if not isinstance(fields, dict):
            raise TypeError(f"expected a JSON object, got {type(fields).__name__}")
        job = JobSpec(**fields)
    except (OSError, ValueError, TypeError) as exc:
        raise OutputError(f"{job_file} is unreadable ({exc}); the checkpoint is damaged — re-run its job "
                          f"to re-create it") from exc
    from gsd_bench.plugins import registered

    if job.method not in registered() and job.method != method:
        raise ConfigError(f"{job_file} names method {job.method!r}, which is not registered here; a module:Class "
                          f"name read from a file is never imported. If you trust it, name it yourself: "
                          f"`gsd-bench evaluate --checkpoint {checkpoint} --method {job.method}`")
    spec, _ = validate(job)
    _, val_demos = demos_mod.load(job.domain, demos_dir).split(job.split)
    method = make_method(job.method)
    apply_overrides(method, job.method, job.overrides)
    load = getattr(method, "load", None)
    if not callable(load):
        raise ConfigError(f"method {job.method!r} cannot load checkpoints (it has no load())")
    task = make_task(spec, job.split, val_demos)
    try:
        load(checkpoint, task)
    except Exception as exc:  # whatever a plug-in's loader raises on a damaged file, the file is refused
        raise OutputError(f"the checkpoint {checkpoint} could not be loaded by method {job.method!r} "
                          f"({type(exc).__name__}: {exc}); it is damaged or from another version — re-create "
                          f"it with `gsd-bench evaluate --method {job.method} --domain {job.domain} "
                          f"--split {job.split} --seed {job.seed} --budget {job.budget}`") from exc
    return LoadedModel(method=method, job=job, spec=spec, task=task)


def rescore_path(job: JobSpec, out: Path) -> Path:
    """Where a re-score of ``job``'s checkpoint goes: beside the training record, never over it
    (``seed<N>.rescore.json`` is not read as a run record by leaderboards or sweeps)."""
    return job.run_dir(out) / f"seed{job.seed}.rescore.json"


def rescore(checkpoint: Path, out: Path, *, demos_dir: Path | None = None,
            command: list[str] | None = None, method: str | None = None) -> dict[str, Any]:
    """Re-evaluate a saved model (``gsd-bench evaluate --checkpoint``) without retraining; the
    record goes to ``rescore_path`` so the training record's provenance is never overwritten.
    ``method``, when given, must be the checkpoint's."""
    model = load_checkpoint(checkpoint, demos_dir=demos_dir, method=method)
    if method is not None and method != model.job.method:
        raise ConfigError(f"--method {method!r} conflicts with the checkpoint {checkpoint}, which is "
                          f"{model.job.method!r}'s; drop --method when re-scoring")
    check_writable(model.job.run_dir(out))
    budget = get_budget(model.spec, model.job.budget)
    return _score_and_write(model.job, model.spec, budget, model.method, out, 0.0, True, command,
                            path=rescore_path(model.job, out), rescore_of=str(checkpoint),
                            demo_set=demos_mod.load(model.job.domain, demos_dir))


def rescore_into_record(checkpoint: Path, *, demos_dir: Path | None = None,
                        command: list[str] | None = None) -> tuple[Path, dict[str, Any], list[str]]:
    """Re-score a saved model and write the new evaluation into its own training record
    (``gsd-bench evaluate --checkpoint … --replace-record``): after a metric's definition changed,
    this updates a record without retraining it. Returns the record's path, the record and the
    keys that changed.

    The record beside the checkpoint (``seed<N>.json`` of the same folder) must be that job's
    (same job key), else ``ConfigError`` and nothing is written. Training provenance (config,
    command, commit, fit time, env steps, population) stays; the evaluation (``_score``'s keys) is
    replaced, and ``rescored`` records the re-score's commit, command, versions, host, time and
    every replaced value as it was (``previous``; earlier re-scores in ``history``)."""
    from gsd_bench.records import RecordError, RunRecord

    checkpoint = Path(checkpoint)
    model = load_checkpoint(checkpoint, demos_dir=demos_dir)
    path = checkpoint.parent / f"seed{model.job.seed}.json"
    try:
        old = json.loads(path.read_text())
        RunRecord.from_json(old, path=path)
    except FileNotFoundError:
        raise ConfigError(f"{checkpoint} has no training record beside it ({path}); re-score without "
                          f"--replace-record to write a separate seed{model.job.seed}.rescore.json") from None
    except (ValueError, RecordError) as exc:
        raise ConfigError(f"{path} is not a readable run record ({exc}); re-run its job instead") from exc
    if old.get("job_key") != model.job.key():
        raise ConfigError(f"{path} is the record of another job (key {old.get('job_key')}) than the checkpoint "
                          f"{checkpoint} ({model.job.key()}); nothing was replaced")
    evaluation, eval_time = _score(model.job, model.spec, get_budget(model.spec, model.job.budget), model.method,
                                   demos_mod.load(model.job.domain, demos_dir))
    changed = [k for k, v in evaluation.items() if v != old.get(k)]
    earlier = old.get("rescored")
    history = [] if earlier is None else [*earlier.get("history", []),
                                          {k: v for k, v in earlier.items() if k != "history"}]
    record = {**old, **evaluation, "rescored": {**_made_by(command), "eval_time_s": eval_time,
                                                "previous": {k: old.get(k) for k in changed}, "history": history}}
    RunRecord.from_json(record, path=path)  # a valid record, or nothing is written
    write_record(path, record)
    return path, record, changed


def _score(job: JobSpec, spec: DomainSpec, budget: Budget, method: Any,
           demo_set: demos_mod.DemoSet | None = None) -> tuple[dict[str, Any], float]:
    """A trained method's pool scored by the protocol: the record's evaluation keys, and the wall
    time it took. With ``demo_set``, a latent method's ``demo_reproduction`` too."""
    numerics.enforce()  # a plug-in's fit may have changed the thread count
    t0 = time.perf_counter()
    behaviors = method.behaviors(budget.pool_size, seed=job.seed)
    if not (callable(getattr(behaviors, "act", None)) and callable(getattr(behaviors, "reset", None))):
        from gsd_bench.rollout import BehaviorError

        raise BehaviorError(f"method {job.method!r}: behaviors() returned {type(behaviors).__name__}, which has "
                            f"no act(obs) and reset() (see gsd_bench.api.Behaviors)")
    result = evaluate_pool(spec, job.split, behaviors, budget.pool_size, seed=job.seed, who=f"method {job.method!r}")
    evaluation = {"pool_size": budget.pool_size, "episodes_per_behavior": spec.episodes_per_behavior, **result.metrics}
    if demo_set is not None:
        train_demos, _ = demo_set.split(job.split)
        reproduced = demo_reproduction(spec, method, train_demos, demo_set.train_factors(job.split), seed=job.seed)
        if reproduced is not None:
            evaluation["demo_reproduction"] = reproduced
    return evaluation, time.perf_counter() - t0


def _made_by(command: list[str] | None, started_commit: str | None = None) -> dict[str, Any]:
    """Who made a record or a re-score: versions, commit, command line, host, time.

    ``git_commit`` is ``started_commit`` when given: the source as training began, which is what
    made the numbers. If the source was committed or edited while the run went on, the record
    also says ``git_commit_at_end``."""
    now = git_commit()
    commit = now if started_commit is None else started_commit
    changed = {} if now == commit else {"git_commit_at_end": now}
    return {
        "versions": versions(),
        "git_commit": commit,
        **changed,
        "command": command if command is not None else list(sys.argv),
        "host": {"platform": platform.platform(), "cpus": os.cpu_count(), "cpu": dict(cpu_kind())},
        "numerics": numerics.provenance(),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _score_and_write(job, spec, budget, method, out, fit_time, saved, command, *, path: Path | None = None,
                     rescore_of: str | None = None, extra: dict[str, Any] | None = None,
                     started_commit: str | None = None, curve: CurveRecorder | None = None,
                     demo_set: demos_mod.DemoSet | None = None) -> dict[str, Any]:
    evaluation, eval_time = _score(job, spec, budget, method, demo_set)
    record = {
        "schema_version": SCHEMA_VERSION,
        "method": job.method,
        "domain": job.domain,
        "gym_id": spec.gym_id,
        "split": job.split,
        "seed": job.seed,
        "budget": job.budget,
        **evaluation,
        "env_steps": int(getattr(method, "env_steps_used", 0)),
        "wall_time_s": fit_time + eval_time,
        "fit_time_s": fit_time,
        "eval_time_s": eval_time,
        "job_key": job.key(),
        "overrides": dict(job.overrides),
        "config": method_config(method),
        "diagnostics": method_diagnostics(method),
        "checkpoint": str(job.checkpoint_dir(out).relative_to(job.root(out))) if saved else None,
        **({"method_source": source} if (source := method_source(type(method))) else {}),
        **_made_by(command, started_commit),
    }
    if curve is not None and curve.points:
        record["curve"] = list(curve.points)
    if rescore_of is not None:
        record["rescore_of"] = rescore_of
    for key, value in (extra or {}).items():  # e.g. a population's provenance (record_trained)
        if key in record:
            raise ValueError(f"extra record key {key!r} would replace a standard one")
        record[key] = value
    write_record(path or job.record_path(out), record)
    return record


def write_record(path: Path, record: dict) -> None:
    """The one place a run record file is written (runs here, and a Ray driver writing what a
    remote worker returned): whole or not at all, and standard JSON (no NaN or ∞)."""
    atomic_write_json(path, record, strict=True)
