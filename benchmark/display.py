"""How records are shown, shared by the tables (``leaderboard``) and the figures (``plots``):
number formats, and which methods are the reference rows drawn first.

Which methods are reference rows is the methods' own declaration (a ``reference_row`` class
attribute, read from the plug-in registry without building the method), so no method name is
written here.
"""

from __future__ import annotations

import functools
import math


def decimals(x: float) -> int:
    """Three decimals, or two significant digits below 0.01 (oracle errors are that small)."""
    if x == 0 or abs(x) >= 0.01:
        return 3
    return min(12, 1 - math.floor(math.log10(abs(x))))


def fmt(x: float | None, places: int | None = None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    return f"{x:.{decimals(x) if places is None else places}f}"


def fmt_pm(m: float, se: float | None, places: int | None = None) -> str:
    """``mean ± s.e.`` with the standard error to the mean's precision (no ± for one seed)."""
    d = decimals(m) if places is None else places
    return fmt(m, d) if se is None else f"{fmt(m, d)} ± {fmt(se, d)}"


@functools.cache
def reference_rank(method: str) -> int | None:
    """Where ``method`` stands among the reference rows (0 first), or None for an ordinary
    method — also for a name the registry cannot load (that is the runner's error to report) and
    for a ``package.module:Class`` name, which is never imported from a record.

    A method declares it with ``reference_row = <int>`` on its class (``methods/oracles.py``)."""
    from gsd_bench.plugins import PluginError, UnknownMethodError, load_method_class, registered

    if method not in registered():  # a name read from a record: only registered methods are loaded
        return None
    try:
        cls = load_method_class(method)
    except (UnknownMethodError, PluginError):
        return None
    rank = getattr(cls, "reference_row", None)
    return int(rank) if isinstance(rank, int) else None


def is_reference(method: str) -> bool:
    return reference_rank(method) is not None
