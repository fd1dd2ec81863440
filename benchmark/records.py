"""Run records as typed values: ``RunRecord`` (one ``seed<N>.json``), ``load_records`` (a folder
of them) and the paper's App. H numbers they are compared with.

A record is checked once, when it is built: the schema version is one this package reads, the
keys every table needs are present with the right types, and every number in them is finite. A
folder's files that fail are returned as ``Problem``s, never half-read. What a record holds
beyond the typed fields (``host``, ``command``, a method's own keys …) stays readable in
``RunRecord.extra``, and a record reads as a read-only mapping of its JSON keys, so code that
knows records as dicts (``record["method"]``, ``record.get("config")``) keeps working.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from gsd_bench.metrics import KS

SCHEMA_VERSION = 1
"""The record schema this package writes and reads (``runner.SCHEMA_VERSION`` writes it)."""

RecoveryTable = dict[str, dict[str, float]]
"""``{"average" | "worst": {"10": error, …, "50": error}}``: recovery error per statistic and K."""

STATISTICS = ("average", "worst")
REQUIRED = ("method", "domain", "split", "seed", "budget", "recovery_error", "normalized_return")
"""JSON keys without which a file is not a run record."""


class RecordError(ValueError):
    """A run record that cannot be read: the message says what is wrong with it."""


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


@dataclass(frozen=True, kw_only=True)
class RunRecord(Mapping[str, Any]):
    """One scored run: a method's trained model on one (domain, split, seed, budget tier).

    Construction validates (``RecordError``); ``from_json`` builds one from a record file's
    content. Optional fields are None (or empty) where the record predates them."""

    method: str
    """Registered method name (or ``package.module:Class``)."""
    domain: str
    gym_id: str | None = None
    """The domain's namespaced, versioned id when the run was made (``gsd_bench/PointMaze-v0``): a
    domain whose version has moved on since makes the record stale. None: made before records
    stored it, read as version 0."""
    split: str
    """``interpolation`` or ``extrapolation``."""
    seed: int
    """Training seed, ≥ 0."""
    budget: str
    """Budget tier (``smoke``, ``quick``, ``paper``)."""
    recovery_error: RecoveryTable
    """Recovery error at the test-interval midpoints, finite for every K in ``metrics.KS``."""
    normalized_return: float
    """Mean normalised task return over the pool."""
    schema_version: int = SCHEMA_VERSION
    train_recovery_error: RecoveryTable | None = None
    """Recovery error at the train-interval midpoints (in-distribution)."""
    pool_size: int | None = None
    """N: behaviours sampled from the trained model."""
    episodes_per_behavior: int | None = None
    extra_metrics: dict[str, float] = field(default_factory=dict)
    """The domain's own metrics (``DomainSpec.extra_metrics``), e.g. ``success_rate``."""
    desired: dict[str, list[float]] = field(default_factory=dict)
    """``{"test": [...], "train": [...]}``: the interval midpoints scored."""
    factor_spread: dict[str, Any] = field(default_factory=dict)
    """How diverse the pool's measured factors are (``metrics.factor_spread``)."""
    env_steps: int | None = None
    wall_time_s: float | None = None
    job_key: str | None = None
    """Hash of the job's spec; two records of one job are duplicates."""
    overrides: dict[str, str] = field(default_factory=dict)
    """``--set`` options the job ran with."""
    config: dict[str, Any] | None = None
    """The method's full config as it ran (None: the method could not say)."""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    """What the method's training did inside (``log_q_gain``, ``lambda_max`` …)."""
    versions: dict[str, str] = field(default_factory=dict)
    git_commit: str | None = None
    finished_at: str | None = None
    """UTC, ``YYYY-MM-DDTHH:MM:SSZ``: sorts as text."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Every other key of the record's JSON, as stored (``host``, ``command``, ``checkpoint`` …)."""
    path: Path | None = field(default=None, compare=False)
    """The file it was loaded from (None: built in memory). Not part of the JSON."""
    selection: str | None = field(default=None, compare=False)
    """The ``gsd-bench tune`` rule that selected this record as a leaderboard row, if any
    (set by ``selections.apply_selections``). Not part of the JSON."""

    __hash__ = None  # mutable tables inside: a record is a value to read, not a key

    def __post_init__(self) -> None:
        problem = _problem(self)
        if problem:
            raise RecordError(f"not a valid run record ({problem}); re-run its job to rewrite it")
        # copies, so that later edits of the caller's dicts do not reach the record (the tables
        # themselves stay plain dicts, for JSON and for dict readers: read them, do not edit them)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (dict, list)):
                object.__setattr__(self, f.name, copy.deepcopy(value))
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))

    # ------------------------------------------------------------------------------- JSON

    @classmethod
    def from_json(cls, data: Any, *, path: Path | None = None) -> RunRecord:
        """A record from a record file's parsed content; ``RecordError`` says what is wrong."""
        if not isinstance(data, Mapping):
            raise RecordError(f"not a run record (missing {', '.join(REQUIRED)})")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise RecordError(f"not a run record (missing {', '.join(missing)})")
        version = data.get("schema_version", 1)
        if _is_int(version) and version > SCHEMA_VERSION:
            raise RecordError(f"record schema_version {version} is newer than this gsd-bench reads "
                              f"({SCHEMA_VERSION}); upgrade gsd-bench to read it")
        if version != SCHEMA_VERSION:
            raise RecordError(f"record schema_version {version!r} is not one this gsd-bench reads "
                              f"({SCHEMA_VERSION})")
        typed = {k: v for k, v in data.items() if k in _JSON_FIELDS}
        for key in ("extra_metrics", "desired", "factor_spread", "overrides", "diagnostics", "versions"):
            if typed.get(key, ...) is None:
                typed[key] = {}  # null and absent read the same
        typed = {k: v for k, v in typed.items() if v is not None or k in REQUIRED or k in _NULLABLE}
        extra = {k: v for k, v in data.items() if k not in _JSON_FIELDS}
        return cls(**typed, extra=extra, path=path)

    def to_json(self) -> dict[str, Any]:
        """The record as its JSON object (optional fields it does not hold left out), a copy."""
        return copy.deepcopy(self._view())

    # the read-only mapping of the JSON keys, for readers that know records as dicts
    def __getitem__(self, key: str) -> Any:
        view = self._view()
        if key not in view:
            raise KeyError(key)
        return view[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._view())

    def __len__(self) -> int:
        return len(self._view())

    def _view(self) -> dict[str, Any]:
        view = self.__dict__.get("_json")
        if view is None:  # built once; it shares the fields' tables, so it reads as they do
            view = {name: getattr(self, name) for name in _JSON_FIELDS if getattr(self, name) is not None}
            view.update(self.extra)
            object.__setattr__(self, "_json", view)
        return view

    # ---------------------------------------------------------------------------- reading

    def error(self, stat: str, k: int, *, train: bool = False) -> float | None:
        """Recovery error (``stat``: average or worst) at K; None where the record has none."""
        table = self.train_recovery_error if train else self.recovery_error
        return None if table is None else table.get(stat, {}).get(str(k))

    @property
    def label(self) -> str:
        """The record's series in tables and figures: method, selecting rule, ``--set`` overrides."""
        name = f"{self.method} [{self.selection}]" if self.selection else self.method
        opts = ", ".join(f"{k}={v}" for k, v in sorted(self.overrides.items()))
        return f"{name} ({opts})" if opts else name


_NOT_JSON = ("extra", "path", "selection")
_JSON_FIELDS = tuple(f.name for f in dataclasses.fields(RunRecord) if f.name not in _NOT_JSON)
_NULLABLE = ("train_recovery_error", "config")
"""Optional fields whose stored null is kept as null rather than read as absent."""


NAME = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")
"""What a record's ``domain``, ``split`` and ``budget`` may be: they become folder and file names."""
METHOD_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}(:[A-Za-z_][A-Za-z0-9_.]{0,99})?$")
"""A registered name or ``package.module:Class`` — a label when read from a file, never imported."""
OVERRIDE_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
LIMIT = 1e15
"""The largest magnitude a record's numbers may have (an error, a return, a count, a time)."""


def _printable(text: str) -> bool:
    return text.isprintable() and len(text) <= 200


def _problem(rec: RunRecord) -> str | None:
    """What is wrong with a record's content (types, names, finiteness and range, every K
    present), or None."""
    if not _is_int(rec.schema_version):
        return "schema_version is not an integer"
    for key in ("method", "domain", "split", "budget"):
        if not isinstance(getattr(rec, key), str) or not getattr(rec, key):
            return f"{key} is not a non-empty string"
    for key in ("domain", "split", "budget"):
        if not NAME.match(getattr(rec, key)):
            return f"{key} {getattr(rec, key)!r} is not a name (lower-case letters, digits, '_', '-', '.')"
    if not METHOD_NAME.match(rec.method):
        return f"method {rec.method!r} is not a method name (a registered name or package.module:Class)"
    for k, v in rec.overrides.items() if isinstance(rec.overrides, dict) else ():
        if not OVERRIDE_KEY.match(str(k)) or not isinstance(v, str) or not _printable(v):
            return f"override {k!r}={v!r} is not a plain key=value option"
    if not _is_int(rec.seed) or rec.seed < 0:
        return "seed is not a non-negative integer"
    for key in ("recovery_error", "train_recovery_error"):
        table = getattr(rec, key)
        if key == "train_recovery_error" and table is None:
            continue
        for stat in STATISTICS:
            cells = table.get(stat) if isinstance(table, dict) else None
            if not isinstance(cells, dict) or not all(_finite(cells.get(str(k))) for k in KS):
                return f"{key}.{stat} does not hold a finite number for every K in {', '.join(map(str, KS))}"
    if not _finite(rec.normalized_return) or abs(rec.normalized_return) > LIMIT:
        return "normalized_return is not a finite number"
    for key in ("recovery_error", "train_recovery_error"):
        table = getattr(rec, key)
        if table and any(abs(table[stat][str(k)]) > LIMIT for stat in STATISTICS for k in KS):
            return f"{key} holds a number beyond ±{LIMIT:g}"
    for key in ("extra_metrics", "desired", "factor_spread", "overrides", "diagnostics", "versions", "extra"):
        if not isinstance(getattr(rec, key), dict):
            return f"{key} is not an object"
    if rec.config is not None and not isinstance(rec.config, dict):
        return "config is not an object"
    bad = [k for k, v in rec.extra_metrics.items() if not _finite(v) or abs(v) > LIMIT]
    if bad:
        return f"extra_metrics {', '.join(bad)} is not a finite number"
    for key in ("pool_size", "episodes_per_behavior", "env_steps"):
        value = getattr(rec, key)
        if value is not None and (not _is_int(value) or not 0 <= value <= LIMIT):
            return f"{key} is not a non-negative integer up to {LIMIT:g}"
    if rec.wall_time_s is not None and (not _finite(rec.wall_time_s) or not 0 <= rec.wall_time_s <= LIMIT):
        return "wall_time_s is not a finite, non-negative number of seconds"
    for key in ("job_key", "git_commit", "finished_at", "gym_id"):
        if getattr(rec, key) is not None and not isinstance(getattr(rec, key), str):
            return f"{key} is not a string"
    return None


def as_records(records: Iterable[RunRecord | Mapping[str, Any]]) -> list[RunRecord]:
    """``RunRecord``s as they are, record dicts (a notebook's, a test's) validated into them."""
    return [r if isinstance(r, RunRecord) else RunRecord.from_json(r) for r in records]


# ---------------------------------------------------------------------------------- folders


@dataclass(frozen=True)
class Problem:
    """A file under a records folder that looks like a run record and cannot be read as one."""

    path: Path
    reason: str

    def __str__(self) -> str:
        return f"skipping {self.path}: {self.reason}"


def load_records(folder: str | Path) -> tuple[list[RunRecord], list[Problem]]:
    """Every run record (``seed<N>.json``) under ``folder``, and the files that looked like one
    and were not (invalid JSON, missing keys, bad content, another schema version), in path
    order. Of duplicates of one job (same ``job_key``) the latest finished is kept."""
    folder = Path(folder)
    by_key: dict[str, RunRecord] = {}
    problems: list[Problem] = []
    for path in sorted(folder.rglob("seed*.json")):
        inner = path.relative_to(folder).parts[:-1]
        if not path.stem[4:].isdigit() or any(p.endswith(".ckpt") or p.startswith(".") for p in inner):
            continue  # seed<N>.failed.json, .running.json, checkpoint contents, lock folders
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            problems.append(Problem(path, f"not valid JSON ({exc})"))
            continue
        try:
            rec = RunRecord.from_json(data, path=path)
        except RecordError as exc:
            problems.append(Problem(path, str(exc)))
            continue
        key = rec.job_key or str(path)
        if key not in by_key or (rec.finished_at or "") > (by_key[key].finished_at or ""):
            by_key[key] = rec
    return list(by_key.values()), problems


def numerics_mode(rec: RunRecord) -> str:
    """The numerics a record says it ran under (``gsd_bench.numerics``): ``pinned``, ``native``,
    ``unpinned`` (asked for pinned, defeated) or ``unrecorded`` (made before records named it)."""
    info = rec.extra.get("numerics")
    mode = info.get("mode") if isinstance(info, dict) else None
    return mode if mode in ("pinned", "native", "unpinned") else "unrecorded"


def read_records(folder: str | Path, *, warn: Callable[[str], None] | None = None) -> list[RunRecord]:
    """``load_records``' records, each problem reported through ``warn`` (default: a
    ``warning: …`` line on stderr) — what the CLI and ``gsd_bench.load_records`` do."""
    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    records, problems = load_records(folder)
    for p in problems:
        warn(str(p))
    return records


# ------------------------------------------------------------------------- the paper's numbers


def paper_csv_path() -> Path:
    from importlib.resources import files

    return Path(str(files("gsd_bench") / "data" / "paper-recovery-errors.csv"))


def load_paper(path: Path | None = None) -> dict[tuple[str, str, str, str, int], tuple[float, float]]:
    """(domain, split, statistic, method, K) → (mean, standard error) from the paper's App. H."""
    path = Path(path) if path else paper_csv_path()
    out = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            key = (row["domain"], row["split"], row["statistic"], row["method"], int(row["K"]))
            out[key] = (float(row["mean"]), float(row["standard_error"]))
    return out
