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


def method_source(cls: type) -> dict[str, str] | None:
    """Where a third-party method's code comes from, for its records: the distribution that
    provides its module (name and version, when installed as one), the module, and the sha256 of
    the file that defines the class. None for a built-in method (the project's commit covers it).
    Only the class's own file is hashed: a change in another module of the plug-in is not seen."""
    import hashlib
    import inspect
    from importlib.metadata import packages_distributions, version

    module = cls.__module__
    if module == "gsd_bench" or module.startswith("gsd_bench."):
        return None
    out = {"module": module, "class": cls.__qualname__}
    top = module.split(".")[0]
    dists = packages_distributions().get(top, [])
    if dists:
        out["distribution"] = dists[0]
        try:
            out["version"] = version(dists[0])
        except Exception:  # a distribution without metadata: name only
            pass
    try:
        path = inspect.getsourcefile(cls)
        if path:
            with open(path, "rb") as f:
                out["sha256"] = hashlib.sha256(f.read()).hexdigest()
    except (OSError, TypeError):  # no source file (a compiled or interactive class): nothing to hash
        pass
    return out
