"""What one attempt at a job came to: a ``Status`` and an ``Attempt``.

An ``Attempt`` is made where the attempt ends: by the worker that ran it (``worker.execute``) or,
when the worker could not report, by the backend that saw it die or time out
(``Attempt.failed``). Between processes it travels as plain data (``to_wire`` / ``from_wire``),
so a worker and a driver need only agree on the keys.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any


class Status(StrEnum):
    """What became of a job; the values are the strings the summary JSON stores."""

    PENDING = "pending"
    """Planned, not yet run (only seen in a sweep that was interrupted)."""
    DONE = "done"
    SKIPPED = "skipped"
    """Finished before, by this or another sweep (its record is current)."""
    BUSY = "busy"
    """Running in another sweep that shares the results folder (it holds the job's lock)."""
    FAILED = "failed"


@dataclass(frozen=True, kw_only=True)
class Attempt(Mapping[str, Any]):
    """One attempt at a job, as reported to the driver.

    Reads as a mapping too (``attempt["status"]``), like the result dicts it replaces."""

    status: Status
    wall_time_s: float = 0.0
    """Seconds the attempt ran (0 when it was skipped or found busy)."""
    error: str | None = None
    """For a failure: ``ExceptionType: message``, or what happened to the worker process."""
    traceback: str | None = None
    """For an exception raised by the job: its formatted traceback."""
    exit_code: int | None = None
    """For a worker process that died or was killed: its exit code (negative: the signal)."""
    host: str | None = None
    """The machine that ran it (None when the backend, not the worker, reports the attempt)."""
    record: dict[str, Any] | None = field(default=None, repr=False)
    """The record written, for a backend whose driver writes it (Ray); else None."""
    members: list[dict[str, Any]] | None = field(default=None, repr=False)
    """For a population (``sweep --population``): each member job's own attempt, as wire data,
    in the order of the population's jobs; the backend hands them to the driver one by one."""

    __hash__ = None  # a record inside: a value to read, not a key

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))
        object.__setattr__(self, "wall_time_s", float(self.wall_time_s or 0.0))

    @classmethod
    def failed(cls, error: str, *, wall_time_s: float, traceback: str | None = None,
               exit_code: int | None = None, host: str | None = None) -> Attempt:
        """A failed attempt: the one place a failure's fields are put together."""
        return cls(status=Status.FAILED, wall_time_s=wall_time_s, error=error, traceback=traceback,
                   exit_code=exit_code, host=host)

    def without_record(self) -> Attempt:
        return dataclasses.replace(self, record=None) if self.record is not None else self

    def member_attempts(self) -> list[Attempt]:
        """A population attempt's per-member attempts (``members``)."""
        return [Attempt.from_wire(m) for m in self.members or []]

    # ------------------------------------------------------------------------ between processes

    def to_wire(self) -> dict[str, Any]:
        """Plain data (the status as a plain string): what a worker sends back to its driver."""
        return {"status": self.status.value, "wall_time_s": self.wall_time_s, "error": self.error,
                "traceback": self.traceback, "exit_code": self.exit_code, "host": self.host,
                **({"record": self.record} if self.record is not None else {}),
                **({"members": self.members} if self.members is not None else {})}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Attempt:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    # -------------------------------------------------------------- the read-only mapping view

    def __getitem__(self, key: str) -> Any:
        view = self.to_wire()
        if key not in view:
            raise KeyError(key)
        return view[key] if key != "status" else self.status

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_wire())

    def __len__(self) -> int:
        return len(self.to_wire())
