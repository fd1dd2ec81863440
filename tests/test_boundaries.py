"""The core knows no domain and no method by name: what is particular to one lives in its own
module (``domains/``, ``experts/``, ``methods/``) and reaches the core as declared data
(``DomainSpec`` fields, method class attributes, the registries)."""

from __future__ import annotations

import ast
from pathlib import Path

from gsd_bench.domains import DOMAINS
from gsd_bench.plugins import registered

CORE = Path(__file__).parents[1] / "benchmark"
OWN_NAMES = ("domains", "experts", "data")
"""Sub-folders of ``benchmark/`` that may name themselves: each domain and its expert, data files."""

DEFAULTS = {
    ("__init__.py", "pointmaze"): "gsd_bench.evaluate's default domain, the same as the CLI's",
    ("cli.py", "pointmaze"): "`gsd-bench evaluate --domain` default",
    ("sweep/cli.py", "pointmaze"): "`gsd-bench sweep --domains` default",
    ("tune.py", "pointmaze"): "`gsd-bench tune --domains` default",
    **{("plots/cli.py", m): "`gsd-bench plot offline --methods` default: the methods of paper Fig. 12"
       for m in ("gsd", "bc", "bc-vae", "ibc", "bet", "diffusion")},
}
"""Names the core may say: defaults of the command line, each its one documented value."""

NOT_YET = {
    ("runner.py", "pointmaze"): "JobSpec's default domain (a CLI default belongs to the CLI)",
    **{(f"plots/{name}.py", "pointmaze"): "`plot pointmaze` (paper Fig. 2) is PointMaze's own figure and imports "
                                           "its start and goal; it moves once a domain can declare its figures"
       for name in ("cli", "from_checkpoints", "names")},
}
"""Known offenders, left for later parts of issue 12. Remove an entry when its cause is gone."""


def _names_in(path: Path, ids: set[str]) -> set[str]:
    """String literals of ``path`` (docstrings aside) that are exactly a domain or method id."""
    tree = ast.parse(path.read_text())
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)
                  and isinstance(node.body[0].value, ast.Constant)}
    return {node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
            and node.value in ids}


def test_no_core_module_names_a_domain_or_a_method():
    ids = set(DOMAINS) | set(registered())
    found = {(path.relative_to(CORE).as_posix(), name)
             for path in sorted(CORE.rglob("*.py")) if path.relative_to(CORE).parts[0] not in OWN_NAMES
             for name in _names_in(path, ids)}
    offenders = sorted(found - DEFAULTS.keys() - NOT_YET.keys())
    assert not offenders, f"core modules name a domain or method: {offenders}; declare it in the domain or method"
    stale = sorted((DEFAULTS.keys() | NOT_YET.keys()) - found)
    assert not stale, f"allowed names no longer used, remove them from this test: {stale}"


def test_the_scan_sees_a_name_in_code_and_not_in_a_docstring(tmp_path):
    src = tmp_path / "m.py"
    src.write_text('"""about pointmaze"""\nX = {"pointmaze": 1}\ndef f():\n    """gsd"""\n    return f"{X}-gsd"\n')
    assert _names_in(src, {"pointmaze", "gsd"}) == {"pointmaze"}


def _imports(path: Path) -> set[str]:
    """``gsd_bench`` modules ``path`` imports at run time (``if TYPE_CHECKING:`` blocks aside)."""
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            return
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("gsd_bench"):
            out.update(f"{node.module}.{a.name}" if node.module == "gsd_bench" else node.module for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("gsd_bench"))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text()))
    return out


def test_records_flow_one_way_into_tables_and_figures():
    # records, display and statistics are read by the leaderboard and the plots, never the reverse;
    # the leaderboard draws its figures through plots, and plots knows nothing of tables
    above = {"gsd_bench.leaderboard", "gsd_bench.plots", "gsd_bench.orderings", "gsd_bench.selections",
             "gsd_bench.sweep", "gsd_bench.tune", "gsd_bench.cli"}
    for name in ("records", "display", "statistics"):
        assert not _crossing(_imports(CORE / f"{name}.py"), above), name
    for path in sorted((CORE / "plots").glob("*.py")):
        assert not _crossing(_imports(path), above - {"gsd_bench.plots"}), path.name
    for name in ("orderings", "selections"):
        assert not _crossing(_imports(CORE / f"{name}.py"), {"gsd_bench.leaderboard"}), name
    # the staleness rule and the command lines sit below all of them: tables, figures and sweeps
    # each ask them, none asks another
    for name in ("staleness", "commandlines", "tuning_rules"):
        assert not _crossing(_imports(CORE / f"{name}.py"), above), name
    for path in sorted((CORE / "leaderboard").glob("*.py")):
        assert not _crossing(_imports(path), {"gsd_bench.sweep", "gsd_bench.tune", "gsd_bench.cli"}), path.name
    assert not _crossing(_imports(CORE / "selections.py"), above)


def _crossing(imported: set[str], banned: set[str]) -> set[str]:
    """The imports that are a banned module or one of its submodules (``gsd_bench.leaderboard.tables``)."""
    return {m for m in imported if any(m == b or m.startswith(b + ".") for b in banned)}


def test_a_submodule_import_counts_as_a_crossing():
    assert _crossing({"gsd_bench.leaderboard.tables", "gsd_bench.records"}, {"gsd_bench.leaderboard"}) == {
        "gsd_bench.leaderboard.tables"}
    assert not _crossing({"gsd_bench.leaderboards_x"}, {"gsd_bench.leaderboard"})
