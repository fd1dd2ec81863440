"""Whether a record still describes its job: its stored config against the one the method would
run with today (``planned_config``, e.g. after a preset in ``methods/presets/`` changed).

A job key covers only the job's spec, so this is what makes a sweep re-run such records and the
leaderboard leave them out. A record that stores no config, or a method that cannot say its
config beforehand, is never stale. When the comparison cannot be made at all (the method does not
load, refuses the record's overrides, or fails to plan), the answer is ``Staleness.UNKNOWN`` with
the reason: ``is_stale`` reports it and counts the record as current, as a run of that method
would fail with its own message anyway.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gsd_bench.runner import JobSpec


class Staleness(StrEnum):
    CURRENT = "current"
    """The stored config is the one the method would use now, or there is nothing to compare."""
    STALE = "stale"
    """The stored config differs: the record's numbers no longer describe this job."""
    UNKNOWN = "unknown"
    """The method's plan could not be made (``StaleCheck.reason`` says why)."""


@dataclass(frozen=True)
class StaleCheck:
    """The answer of :func:`check_stale` for one record."""

    staleness: Staleness
    reason: str | None = None
    """For ``UNKNOWN``: the method and the error that kept its plan from being made; for ``STALE``
    from a domain version, which versions (None: the config differs)."""

    @property
    def stale(self) -> bool:
        return self.staleness is Staleness.STALE


@dataclass(frozen=True)
class _Plan:
    """What a method would run with for one (domain, split, overrides), computed once."""

    text: str | None = None
    """The planned config as canonical JSON; None when the method cannot say it beforehand."""
    legacy: dict[str, Any] | None = None
    """The method's ``legacy_config`` values of keys the plan has."""
    error: str | None = None
    """Why no plan could be made (the method, the step and the exception)."""


def check_stale(job: JobSpec, record: Mapping[str, Any], *, named_by_file: bool = False) -> StaleCheck:
    """Compare the record's stored config with what ``job``'s method would plan today.

    A key the stored config lacks (the option did not exist when the record was made) is read at
    the method's ``legacy_config`` value — the setting that reproduces what runs did before the
    option existed — so adding an option does not make every old record stale, while changing
    its default does. ``named_by_file``: the job was read from a record (a leaderboard's), so a
    method not registered here is not imported to plan it (``UNKNOWN``)."""
    moved = domain_moved_on(job.domain, record.get("gym_id"))
    if moved:
        return StaleCheck(Staleness.STALE, moved)
    if named_by_file:
        from gsd_bench.plugins import registered

        if job.method not in registered():
            return StaleCheck(Staleness.UNKNOWN, f"method {job.method!r} is not registered here, and a name read "
                                                 "from a file is never imported (register the plug-in's entry "
                                                 "point to have its records checked)")
    changed = plugin_changed(job.method, record.get("method_source"))
    if changed:
        return StaleCheck(Staleness.STALE, changed)
    config = record.get("config")
    if not isinstance(config, dict):
        return StaleCheck(Staleness.CURRENT)
    plan = _plan(job.method, job.domain, job.split, tuple(sorted(job.overrides.items())))
    if plan.error is not None:
        return StaleCheck(Staleness.UNKNOWN, plan.error)
    if plan.text is None:
        return StaleCheck(Staleness.CURRENT)
    stale = _canonical({**plan.legacy, **config}) != plan.text
    return StaleCheck(Staleness.STALE if stale else Staleness.CURRENT)


def plugin_changed(method: str, source: Any) -> str | None:
    """Why a third-party method's record no longer describes its code (its class's file hashes
    otherwise than when the record was made), or None."""
    if not isinstance(source, dict) or not isinstance(source.get("sha256"), str):
        return None
    try:
        from gsd_bench.plugins import load_method_class, method_source

        now = method_source(load_method_class(method))
    except Exception:  # the method does not load: the plan check says so
        return None
    if now is not None and now.get("sha256") not in (None, source["sha256"]):
        return (f"the plug-in's source changed since the record was made ({source.get('module')}: sha256 "
                f"{source['sha256'][:12]}…, now {now['sha256'][:12]}…)")
    return None


def domain_moved_on(domain: str, gym_id: Any) -> str | None:
    """Why a record made on ``gym_id`` no longer describes ``domain`` (its version has moved on
    since), or None. From the registry's data alone: no simulator is imported. A record without a
    ``gym_id`` predates the field and is read as version 0; a domain not in the registry (a
    plug-in's) is not checked."""
    from gsd_bench.domains import GYM_IDS

    current = GYM_IDS.get(domain)
    if current is None:
        return None
    made_on = gym_id if isinstance(gym_id, str) else None
    if _version(made_on) != _version(current[0]):
        return f"was made on {made_on or 'version 0'}, and the domain is now {current[0]}"
    return None


def _version(gym_id: str | None) -> int:
    match = re.search(r"-v(\d+)$", gym_id or "")
    return int(match.group(1)) if match else 0


def is_stale(job: JobSpec, record: Mapping[str, Any], *, warn: Callable[[str], None] | None = None) -> bool:
    """The record's config differs from the one its method would run with today (see
    :func:`check_stale`). When that cannot be told, ``warn`` (default: stderr) says why, naming
    the method and the error, and the record counts as current."""
    check = check_stale(job, record)
    if check.staleness is Staleness.UNKNOWN:
        warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
        warn(f"cannot tell whether the record of {job.domain}/{job.split}/{job.method} seed {job.seed} is "
             f"stale ({check.reason}); counting it as current")
    return check.stale


def _planned_config(method: str, domain: str, split: str,
                    overrides: tuple[tuple[str, str], ...]) -> tuple[str, dict[str, Any]] | None:
    """The planned config as canonical JSON and its ``legacy_config`` values, or None when the
    method cannot say it beforehand or cannot be planned (see ``check_stale``)."""
    plan = _plan(method, domain, split, overrides)
    return None if plan.text is None else (plan.text, plan.legacy)


@functools.lru_cache(maxsize=None)
def _plan(method: str, domain: str, split: str, overrides: tuple[tuple[str, str], ...]) -> _Plan:
    from gsd_bench.api import planned_config
    from gsd_bench.runner import apply_overrides, make_method

    step = "could not be loaded"
    try:
        instance = make_method(method)
        step = f"refuses the overrides {dict(overrides)}"
        apply_overrides(instance, method, dict(overrides))
        step = f"could not plan its config for {domain}/{split}"
        planned = planned_config(instance, domain, split)
    except Exception as exc:  # reported by the caller, never silently "not stale"
        return _Plan(error=f"method {method!r} {step}: {type(exc).__name__}: {exc}")
    if planned is None:
        return _Plan()
    legacy = {k: v for k, v in (getattr(instance, "legacy_config", None) or {}).items() if k in planned}
    return _Plan(text=_canonical(planned), legacy=legacy)


def _canonical(config: Any) -> str:
    """A config as JSON text with sorted keys (tuples and lists alike), for comparison."""
    return json.dumps(config, sort_keys=True, default=str)


def drop_stale(records: list, *, warn: Callable[[str], None] | None = None) -> list:
    """Leave out records whose stored config differs from the one their method would use now
    (``check_stale``, e.g. made before a preset changed): a table describes today's
    presets. Each one left out is reported through ``warn`` with the command that refreshes it;
    a record that cannot be checked (its method does not load, say) is kept and reported why."""
    from gsd_bench.runner import JobSpec
    from gsd_bench.commandlines import sweep_command

    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    kept = []
    for rec in records:
        try:
            job = JobSpec(method=rec.method, domain=rec.domain, split=rec.split, seed=rec.seed,
                          budget=rec.budget, overrides=dict(rec.overrides))
        except (TypeError, ValueError):
            kept.append(rec)
            continue
        check = check_stale(job, rec, named_by_file=True)
        if check.staleness is Staleness.UNKNOWN:
            warn(f"cannot tell whether {rec.path} is stale ({check.reason}); kept it")
        if check.stale:
            why = check.reason or (f"made with another config than {job.method}'s current preset "
                                   f"for {job.domain}/{job.split}")
            out = rec.path.parents[3].as_posix() if rec.path else "<its records folder>"
            refresh = sweep_command([job.method], job.domain, job.split, [job.seed], job.budget,
                                    [(job.method, k, v) for k, v in sorted(job.overrides.items())], out)
            warn(f"leaving out {rec.path}: {why} (refresh it: {refresh})")
        else:
            kept.append(rec)
    return kept
