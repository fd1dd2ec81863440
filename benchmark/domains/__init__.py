"""Registry of benchmark domains (lazy ``module:attr`` strings, so simulators import on use)."""

from __future__ import annotations

import importlib
from functools import cache

from gsd_bench.domains.base import DomainSpec

DOMAINS: dict[str, str] = {
    "pointmaze": "gsd_bench.domains.pointmaze:SPEC",
    "halfcheetah": "gsd_bench.domains.halfcheetah:SPEC",
    "drivelaneshift": "gsd_bench.domains.drivelaneshift:SPEC",
    "fetchpickplace": "gsd_bench.domains.fetchpickplace:SPEC",
    "tabletennis": "gsd_bench.domains.tabletennis:SPEC",
}


GYM_IDS: dict[str, tuple[str, int]] = {
    "pointmaze": ("gsd_bench/PointMaze-v0", 25),
    "halfcheetah": ("gsd_bench/HalfCheetah-v0", 1000),
    "drivelaneshift": ("gsd_bench/DriveLaneshift-v0", 50),
    "fetchpickplace": ("gsd_bench/FetchPickPlace-v0", 100),
    "tabletennis": ("gsd_bench/TableTennis-v0", 200),
}
"""Each domain's Gymnasium id and horizon, as data: registering the ids imports no simulator (a
test checks these against the domains' specs)."""


class UnknownDomainError(KeyError):
    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return self.args[0]


@cache
def get_domain(domain_id: str) -> DomainSpec:
    """Load a domain by id; raises ``UnknownDomainError`` listing the valid ids."""
    target = DOMAINS.get(domain_id)
    if target is None:
        raise UnknownDomainError(
            f"unknown domain {domain_id!r}; valid domains: {', '.join(sorted(DOMAINS))}"
        )
    module, attr = target.split(":")
    spec = getattr(importlib.import_module(module), attr)
    if not isinstance(spec, DomainSpec) or spec.id != domain_id:
        raise TypeError(f"{target} is not the DomainSpec of {domain_id!r}")
    return spec


def domain_ids() -> list[str]:
    return sorted(DOMAINS)
