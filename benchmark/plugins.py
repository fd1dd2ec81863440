"""The method registry: entry points in group ``gsd_bench.methods`` plus ``module:Class`` names.

Built-in methods are registered through the very same entry-point group in our own
``pyproject.toml``, so a third-party method is a first-class citizen. Lookup is lazy: a method's
module is imported only when that method is used.
"""

from __future__ import annotations

import importlib
from importlib.metadata import EntryPoint, entry_points
from typing import Any

GROUP = "gsd_bench.methods"


class UnknownMethodError(KeyError):
    def __str__(self) -> str:
        return self.args[0]


class PluginError(RuntimeError):
    """A registered method could not be imported or does not implement the method API."""


def registered() -> dict[str, EntryPoint]:
    """Registered method names -> entry points. Duplicate names from two distributions are an
    error rather than a silent shadowing."""
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=GROUP):
        prev = found.get(ep.name)
        if prev is not None and prev.value != ep.value:
            raise PluginError(
                f"method name {ep.name!r} is registered twice ({prev.value} and {ep.value}); "
                "uninstall one of the packages or rename its entry point"
            )
        found[ep.name] = ep
    return dict(sorted(found.items()))


def _import_target(target: str) -> Any:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise UnknownMethodError(f"{target!r} is not of the form package.module:ClassName")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PluginError(f"cannot import {module_name!r} for method {target!r}: {exc}") from exc
    try:
        obj = module
        for part in attr.split("."):
            obj = getattr(obj, part)
    except AttributeError as exc:
        raise PluginError(f"{module_name!r} has no attribute {attr!r} (method {target!r})") from exc
    return obj


def load_method_class(name: str) -> type:
    """Resolve a method name (registered, or ``package.module:ClassName``) to its class."""
    eps = registered()
    if name in eps:
        target = eps[name].value
    elif ":" in name:
        target = name
    else:
        raise UnknownMethodError(
            f"unknown method {name!r}; valid methods: {', '.join(eps)} "
            "(or give package.module:ClassName)"
        )
    cls = _import_target(target)
    for attr in ("fit", "behaviors"):
        if not callable(getattr(cls, attr, None)):
            raise PluginError(f"method {name!r} ({target}) has no {attr}() — see the method API in the README")
    return cls


def make_method(name: str) -> Any:
    cls = load_method_class(name)
    try:
        return cls()
    except TypeError as exc:
        raise PluginError(f"method {name!r} must be constructible with no arguments: {exc}") from exc
