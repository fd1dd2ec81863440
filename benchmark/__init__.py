"""gsd-bench: an evaluation-first benchmark for factor-generalising imitation learning.

The ``benchmark/`` folder of the repository is the import package ``gsd_bench`` and ``methods/``
is ``gsd_bench.methods`` (setuptools ``package-dir``), so that no generic top-level name is taken.
"""

from __future__ import annotations

from gsd_bench import numerics as _numerics

_numerics.apply()  # before anything loads NumPy or torch (gsd_bench.numerics)

from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING, Any  # noqa: E402

if TYPE_CHECKING:
    from gsd_bench.records import RunRecord

__version__ = "0.1.0"
__all__ = ["evaluate", "load_records"]


def _register() -> None:
    from gsd_bench.registration import register_envs

    register_envs()


_register()  # Gymnasium ids (data only; see gsd_bench.registration)


def evaluate(method: Any, *, domain: str = "pointmaze", split: str = "extrapolation", seed: int = 0,
             budget: str = "quick", out: str | Path = "results", overrides: dict[str, str] | None = None,
             progress: bool = False) -> dict[str, Any]:
    """Train (if the method learns) and score one method under the protocol — what
    ``gsd-bench evaluate`` does — and return its run record (also written under ``out``).

    ``method`` is a registered name (``"gsd"``, ``"pkg.module:Class"``) or a method *instance*
    (its record is filed under the name its class is registered as, else ``<module>:<class>``, so
    API and CLI runs of one method meet in one row); ``overrides`` are ``--set`` options, applied
    to the instance too and kept in the record and its job key.
    """
    from gsd_bench.plugins import registered
    from gsd_bench.runner import JobSpec, run

    instance = None if isinstance(method, str) else method
    name = method
    if instance is not None:
        target = f"{type(instance).__module__}:{type(instance).__qualname__}"
        name = next((n for n, ep in registered().items() if ep.value == target), target)
    job = JobSpec(method=name, domain=domain, split=split, seed=seed, budget=budget,
                  overrides={k: str(v) for k, v in (overrides or {}).items()})
    return run(job, Path(out), progress=progress, method=instance, command=["gsd_bench.evaluate", repr(name)])


def load_records(folder: str | Path) -> list[RunRecord]:
    """Every valid run record under ``folder`` (what ``gsd-bench leaderboard`` reads), each a
    ``gsd_bench.records.RunRecord``: typed attributes (``rec.recovery_error``, ``rec.path``) and,
    as before, read-only access by JSON key (``rec["method"]``). Files that are not valid records
    are listed on stderr and left out; ``gsd_bench.records.load_records`` returns them instead."""
    from gsd_bench.records import read_records

    return read_records(Path(folder))
