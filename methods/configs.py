"""Hyperparameters as data: typed ``--set`` coercion, field docs and per-domain presets.

A preset file ``methods/presets/<domain>.json`` holds::

    {"doc": "...", "all": {...}, "interpolation": {...}, "extrapolation": {...},
     "methods": {"<method id>": {"all": {...}, "interpolation": {...}, "extrapolation": {...}}},
     "sweeps": {...}}

Resolution, later wins: the config class's defaults < ``all`` < the split's section <
``methods[id].all`` < ``methods[id][split]`` < ``--set`` overrides. Domain-level sections may name
keys that only some methods have (e.g. ``distill_weight``); they apply where the field exists.
Method-level sections are strict. ``sweeps`` is documentation (the paper's tuning lists).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import math
import types
import typing
from functools import cache
from importlib import resources
from typing import Any

PRESET_PACKAGE = "gsd_bench.methods"
SECTIONS = ("all", "interpolation", "extrapolation")


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Field name -> the one-line docstring written under it (over the whole dataclass MRO)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(inspect.getsource(klass)).body[0].body
        for node, nxt in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant)):
                docs[node.target.id] = " ".join(str(nxt.value.value).split())
    return docs


@cache
def _hints(cls: type) -> dict[str, Any]:
    """Each field's resolved type; once per class (resolving a config's hints costs ~0.3 s)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _is_optional(tp: Any) -> tuple[bool, Any]:
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return True, args[0]
    return False, tp


def coerce(key: str, value: Any, tp: Any) -> Any:
    """Convert a string (from ``--set``) or a JSON value to the field type ``tp``."""
    optional, base = _is_optional(tp)
    if isinstance(value, str):
        text = value.strip()
        if text.lower().lstrip("+-") == "nan":
            raise ValueError(f"{key}: expected a finite number, got {value!r}")
        if optional and text.lower() in ("none", "null", "inf", "infinity", ""):
            return None
        if typing.get_origin(base) is tuple or base in (int, float, bool):
            try:
                value = json.loads(text.lower() if text.lower() in ("true", "false") else text)
            except json.JSONDecodeError:
                if typing.get_origin(base) is tuple:
                    try:
                        value = [json.loads(v) for v in text.strip("()[]").split(",") if v.strip()]
                    except json.JSONDecodeError:
                        raise ValueError(f"{key}: cannot read {value!r} as a list of numbers, "
                                         f"e.g. {key}=100,100") from None
                else:
                    raise ValueError(f"{key}: cannot read {value!r} as {base.__name__}") from None
    if value is None:
        if optional:
            return None
        raise ValueError(f"{key}: None is not allowed")
    if optional and isinstance(value, float) and math.isinf(value):
        return None  # ±inf (and 1e400) spell "no limit" for an optional bound
    if typing.get_origin(base) is tuple:
        (item,) = {a for a in typing.get_args(base) if a is not Ellipsis}
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)) or not value:
            raise ValueError(f"{key}: expected a non-empty list, got {value!r}")
        return tuple(coerce(key, v, item) for v in value)
    if base is bool:
        if isinstance(value, bool):
            return value
        if value in (0, 1):
            return bool(value)
        raise ValueError(f"{key}: expected true or false, got {value!r}")
    if base is int:
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or (isinstance(value, float) and not math.isfinite(value)) or float(value) != int(value)):
            raise ValueError(f"{key}: expected an integer, got {value!r}")
        return int(value)
    if base is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{key}: expected a finite number, got {value!r}"
                             + ("; use none for no limit" if optional else ""))
        return float(value)
    if base is str:
        return str(value)
    raise TypeError(f"{key}: unsupported field type {tp!r}")


MAX_WIDTH = 4096
"""Largest hidden-layer width any method accepts (a typo like 1e8 must not try to allocate)."""
MAX_LATENT = 64
"""Largest latent dimension accepted."""
NON_NEGATIVE = ("lambda_c", "lambda_s", "lambda_init", "slack")


def check_ranges(cfg: Any) -> None:
    """The ranges every method's config shares, by field-name convention: widths in [1, MAX_WIDTH],
    ``latent_dim`` in [1, MAX_LATENT], learning rates > 0, weights / coefficients / decays ≥ 0,
    discounts in [0, 1]. Raises ``ValueError`` naming the option, the value and the range."""
    for f in dataclasses.fields(cfg):
        name, value = f.name, getattr(cfg, f.name)
        if value is None or isinstance(value, (str, bool)):
            continue
        if name in ("hidden", "dec_hidden"):
            widths = value if isinstance(value, tuple) else (value,)
            if not all(1 <= w <= MAX_WIDTH for w in widths):
                raise ValueError(f"{name}={value!r}: every width must be in [1, {MAX_WIDTH}], e.g. {name}=100")
        elif name == "latent_dim" and not 1 <= value <= MAX_LATENT:
            raise ValueError(f"latent_dim={value}: must be in [1, {MAX_LATENT}], e.g. latent_dim=2")
        elif (name == "lr" or name.endswith("_lr")) and not value > 0:
            raise ValueError(f"{name}={value}: a learning rate must be positive, e.g. {name}=1e-3")
        elif (name.endswith(("_weight", "_coef", "_decay")) or name in NON_NEGATIVE) and value < 0:
            raise ValueError(f"{name}={value}: must be non-negative")
        elif name in ("gamma", "gae_lambda") and not 0 <= value <= 1:
            raise ValueError(f"{name}={value}: must be in [0, 1]")
        elif name in ("clip", "max_grad_norm", "bc_halflife") and not value > 0:
            raise ValueError(f"{name}={value}: must be positive")


def typed_values(cls: type, values: dict[str, Any], *, where: str) -> dict[str, Any]:
    """Coerce ``values`` against ``cls``'s fields; an unknown key raises naming the valid ones."""
    hints = _hints(cls)
    unknown = sorted(set(values) - set(hints))
    if unknown:
        raise ValueError(f"unknown option(s) {', '.join(map(repr, unknown))} in {where}; "
                         f"valid keys: {', '.join(hints)}")
    return {k: coerce(k, v, hints[k]) for k, v in values.items()}


@cache
def load_preset_file(domain_id: str) -> dict | None:
    """The parsed preset file of a domain, or None when the domain has none."""
    path = resources.files(PRESET_PACKAGE) / "presets" / f"{domain_id}.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def preset_values(cls: type, method_id: str, domain_id: str, split: str) -> tuple[str, dict[str, Any]]:
    """(preset name, typed values) for one method on one domain and split."""
    data = load_preset_file(domain_id)
    if data is None:
        return "defaults", {}
    names = set(_hints(cls))
    values: dict[str, Any] = {}
    for section in ("all", split):
        values.update({k: v for k, v in data.get(section, {}).items() if k in names})
    entry = data.get("methods", {}).get(method_id, {})
    for section in ("all", split):
        values.update(typed_values(cls, entry.get(section, {}), where=f"preset {domain_id}/{method_id}/{section}"))
    return f"{domain_id}/{split}", typed_values(cls, values, where=f"preset {domain_id}")


def domain_level_keys(domain_id: str) -> set[str]:
    """Every key named in a preset's domain-level sections (a test checks each is a real field)."""
    data = load_preset_file(domain_id) or {}
    return {k for s in SECTIONS for k in data.get(s, {})}
