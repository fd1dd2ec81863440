"""The bottom of the import graph. Methods see the benchmark only through its method API
(``gsd_bench.api``) and its data types (``gsd_bench.types``), so a third party's method in its own
package has everything ours have. Domains use only the API, the types and the pure helpers below
the runner (files, the shipped-data manifest, metrics maths, the split protocol): never the demo
generator, the runner, records, sweeps, tables, figures or a method."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
METHODS = ROOT / "methods"
DOMAINS = ROOT / "benchmark" / "domains"
DOMAIN_ALLOWED = ("gsd_bench.api", "gsd_bench.types", "gsd_bench.io", "gsd_bench.datafiles", "gsd_bench.metrics",
                  "gsd_bench.splits", "gsd_bench.domains")
ALLOWED = ("gsd_bench.api", "gsd_bench.types", "gsd_bench.methods")
REFERENCE_ROWS = {"oracles.py": ("gsd_bench.domains", "gsd_bench.splits")}
"""The oracles are the domain's own expert (reference rows, not imitation methods): the one place
allowed to see the domain registry and the split's intervals."""


def gsd_bench_imports(path: Path) -> list[str]:
    """Every ``gsd_bench`` module a file imports, at module level or inside a function."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.module == "gsd_bench" and node.level == 0:
            out.extend(f"gsd_bench.{alias.name}" for alias in node.names)  # from gsd_bench import demos
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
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


def test_domains_import_nothing_above_them():
    files = sorted(DOMAINS.rglob("*.py"))
    assert len(files) > 15, "the scan found no domain files"
    crossings = {str(f.relative_to(DOMAINS)): [m for m in gsd_bench_imports(f) if outside(m, DOMAIN_ALLOWED)]
                 for f in files}
    assert {k: v for k, v in crossings.items() if v} == {}


def test_the_scan_sees_a_crossing(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from gsd_bench.runner import run_job\n    import gsd_bench.leaderboard\n"
                   "    from gsd_bench import demos\nfrom gsd_bench.api import Task\n")
    assert sorted(m for m in gsd_bench_imports(bad) if outside(m, ALLOWED)) == [
        "gsd_bench.demos", "gsd_bench.leaderboard", "gsd_bench.runner"]
