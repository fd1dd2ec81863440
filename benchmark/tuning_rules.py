"""The tuning protocol's selection rules and its selection file, as pure functions over record
dicts: ``gsd-bench tune`` writes ``selection.json`` with them, and the leaderboard reads it with
them (``gsd_bench.selections``), so neither imports the other. The rules are described in
``gsd_bench.tune``."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

RULES = ("train", "paper")
RETURN_TOLERANCE = 0.05
SELECTION_FILE = "selection.json"
FRESH_FOLDER = "fresh"
"""Where in a tuning folder the selected points' runs on fresh seeds live: ``<out>/fresh/<point>/``."""
RULE_DOCS = {
    "train": "least train-midpoint avg recovery error at K=10 among points within 0.05 of the best return "
             "(never looks at the test intervals)",
    "paper": "least TEST avg recovery error at K=10 (paper App. C.3: selection on the test split, optimistic)",
}


class TuneError(ValueError):
    pass


@dataclass(frozen=True)
class PointScore:
    """One grid point of one (method, domain, split, tier) over its seeds."""

    overrides: dict[str, str]
    seeds: tuple[int, ...]
    test_k10: float
    train_k10: float
    normalized_return: float
    log_q_gain: float | None = None
    lambda_max: float | None = None
    constraint_violation: float | None = None
    collapsed: int = 0

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"seeds": list(self.seeds)}


def score_points(records: Iterable[dict[str, Any]]) -> dict[tuple[str, str, str, str], list[PointScore]]:
    """Group records by (method, domain, split, budget) and grid point; means over seeds."""
    groups: dict[tuple, dict[str, list[dict]]] = {}
    for r in records:
        key = (r["method"], r["domain"], r["split"], r["budget"])
        groups.setdefault(key, {}).setdefault(json.dumps(r.get("overrides") or {}, sort_keys=True), []).append(r)
    out = {}
    for key, points in groups.items():
        out[key] = [PointScore(overrides=json.loads(sig), seeds=tuple(sorted(int(r["seed"]) for r in recs)),
                               test_k10=_mean(r["recovery_error"]["average"]["10"] for r in recs),
                               train_k10=_mean(r["train_recovery_error"]["average"]["10"] for r in recs),
                               normalized_return=_mean(r["normalized_return"] for r in recs),
                               **{k: _mean_or_none((r.get("diagnostics") or {}).get(k) for r in recs)
                                  for k in ("log_q_gain", "lambda_max", "constraint_violation")},
                               collapsed=sum(bool((r.get("factor_spread") or {}).get("collapsed")) for r in recs))
                    for sig, recs in sorted(points.items())]
    return out


def _mean_or_none(values: Iterable[float | None]) -> float | None:
    v = [float(x) for x in values if x is not None]
    return sum(v) / len(v) if v else None


def _mean(values: Iterable[float]) -> float:
    v = [float(x) for x in values]
    return sum(v) / len(v)


def select(points: list[PointScore], rule: str) -> PointScore:
    """The point a rule picks (ties: the first in the grid's sorted order)."""
    if rule == "paper":
        return min(points, key=lambda p: p.test_k10)
    if rule == "train":
        best_return = max(p.normalized_return for p in points)
        eligible = [p for p in points if p.normalized_return >= best_return - RETURN_TOLERANCE]
        return min(eligible, key=lambda p: p.train_k10)
    raise TuneError(f"unknown selection rule {rule!r}; valid rules: {', '.join(RULES)}")


def selection(records: list[dict[str, Any]], rules: Iterable[str] = RULES) -> list[dict[str, Any]]:
    """One entry per (method, domain, split, budget, rule): the chosen overrides and the grid."""
    out = []
    for (method, domain, split, budget), points in sorted(score_points(records).items()):
        seeds = {p.seeds for p in points}
        for rule in rules:
            chosen = select(points, rule)
            out.append({"method": method, "domain": domain, "split": split, "budget": budget, "rule": rule,
                        "rule_doc": RULE_DOCS[rule], "overrides": chosen.overrides, "seeds": list(chosen.seeds),
                        "same_seeds_everywhere": len(seeds) == 1, "grid": [p.to_json() for p in points]})
    return out


def load_selection(path: Path) -> list[dict[str, Any]]:
    """A ``selection.json`` written by ``gsd-bench tune``; a malformed one raises naming the file."""
    try:
        data = json.loads(Path(path).read_text())
        entries = data["selected"]
        for e in entries:
            if not {"method", "domain", "split", "budget", "rule", "overrides"} <= set(e):
                raise KeyError("method/domain/split/budget/rule/overrides")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise TuneError(f"{path} is not a tuning selection ({exc}); re-run `gsd-bench tune` to rewrite it") from exc
    return entries
