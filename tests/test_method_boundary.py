"""Methods sit at the bottom of the import graph: they see the benchmark only through its method
API (``gsd_bench.api``) and its data types (``gsd_bench.types``), so a third party's method in
its own package has everything ours have, and the core can change below them."""

from __future__ import annotations

import ast
from pathlib import Path

METHODS = Path(__file__).resolve().parents[1] / "methods"
ALLOWED = ("gsd_bench.api", "gsd_bench.types", "gsd_bench.methods")
REFERENCE_ROWS = {"oracles.py": ("gsd_bench.domains", "gsd_bench.splits")}
"""The oracles are the domain's own expert (reference rows, not imitation methods): the one place
allowed to see the domain registry and the split's intervals."""


def gsd_bench_imports(path: Path) -> list[str]:
    """Every ``gsd_bench`` module a file imports, at module level or inside a function."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
        elif isinstance(node, ast.Import):
            out.extend(alias.name for alias in node.names)
    return [m for m in out if m == "gsd_bench" or m.startswith("gsd_bench.")]


def outside(module: str, allowed: tuple[str, ...]) -> bool:
    return not any(module == a or module.startswith(a + ".") for a in allowed)


def test_methods_import_only_the_api_the_types_and_each_other():
    files = sorted(METHODS.glob("*.py"))
    assert len(files) > 10, "the scan found no method files"
    crossings = {f.name: [m for m in gsd_bench_imports(f) if outside(m, ALLOWED + REFERENCE_ROWS.get(f.name, ()))]
                 for f in files}
    assert {k: v for k, v in crossings.items() if v} == {}


def test_the_scan_sees_a_crossing(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from gsd_bench.runner import run_job\n    import gsd_bench.leaderboard\n"
                   "from gsd_bench.api import Task\n")
    assert sorted(m for m in gsd_bench_imports(bad) if outside(m, ALLOWED)) == ["gsd_bench.leaderboard",
                                                                                 "gsd_bench.runner"]
