"""``gsd-bench compare``: a re-run's records against the records of the same jobs.

Given two records folders, when they are compared, then only jobs present on both sides are
paired, bit-identical seeds are counted, and a re-run drawn from another distribution is flagged
(intervals apart, P(re-run better) excluding 0.5) while one drawn from the same is not.
"""

from __future__ import annotations

import pytest

from gsd_bench.cli import main
from gsd_bench.leaderboard.compare import compare_records, write_comparison
from gsd_bench.leaderboard.tables import load_records

from test_leaderboard import make_record, write


def _folder(root, errors, *, method="gsd", seeds=range(5), ret=0.9, success=None):
    for seed in seeds:
        write(root, make_record(method, seed, errors[seed], ret=ret, success=success))
    return root


REF = (0.10, 0.12, 0.09, 0.11, 0.13)


def test_the_same_records_are_identical_and_not_flagged(tmp_path):
    a = _folder(tmp_path / "a", REF, success=0.8)
    b = _folder(tmp_path / "b", REF, success=0.8)
    (row,) = compare_records(load_records(a), load_records(b))
    assert row.identical == 5 and row.seeds == (0, 1, 2, 3, 4)
    assert {m.column.id for m in row.metrics} == {"test_average_k10", "test_average_k50", "test_worst_k10",
                                                  "test_worst_k50", "normalized_return", "success_rate"}
    for m in row.metrics:
        assert m.overlap is True and m.improvement[0] == 0.5
    page = write_comparison(a, b, tmp_path / "cmp.md").read_text()
    assert "**5 of 5**" in page and "do not overlap: **0**" in page and "excludes 0.5: **0**" in page


def test_a_shifted_rerun_is_flagged_in_the_direction_of_each_metric(tmp_path):
    a = _folder(tmp_path / "a", REF, ret=0.9, success=0.9)
    worse = tuple(e + 0.5 for e in REF)  # every re-run seed far worse than every reference seed
    b = _folder(tmp_path / "b", worse, ret=0.2, success=0.1)
    (row,) = compare_records(load_records(a), load_records(b))
    assert row.identical == 0
    by_id = {m.column.id: m for m in row.metrics}
    assert by_id["test_average_k10"].overlap is False
    assert by_id["test_average_k10"].improvement[:1] == (0.0,)
    # higher is better for the return and the success rate: the lower re-run is worse there too
    assert by_id["normalized_return"].improvement[0] == 0.0
    assert by_id["success_rate"].improvement[0] == 0.0
    page = write_comparison(a, b, tmp_path / "cmp.md").read_text()
    assert "excludes 0.5: **6**" in page and "(worse)" in page and "**no**" in page


def test_only_jobs_on_both_sides_are_paired(tmp_path):
    a = _folder(tmp_path / "a", REF, seeds=range(4))
    b = _folder(tmp_path / "b", REF)  # one seed more
    _folder(b, REF, method="ig")  # and a method the reference lacks
    (row,) = compare_records(load_records(a), load_records(b))
    assert row.label == "gsd" and row.seeds == (0, 1, 2, 3) and row.identical == 4


def test_the_cli_writes_the_page_and_refuses_folders_without_a_common_job(tmp_path, capsys):
    a = _folder(tmp_path / "a", REF)
    b = _folder(tmp_path / "b", REF, method="ig")
    out = tmp_path / "cmp.md"
    assert main(["compare", "--results", str(a), "--against", str(b), "--out", str(out)]) == 2
    assert "no job in common" in capsys.readouterr().err and not out.exists()
    assert main(["compare", "--results", str(a), "--against", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert "no run records" in capsys.readouterr().err and not out.exists()
    _folder(b, REF)
    assert main(["compare", "--results", str(a), "--against", str(b), "--out", str(out)]) == 0
    assert out.exists() and f"wrote {out}" in capsys.readouterr().out
    assert "| `gsd` | 5 | 5 |" in out.read_text()


@pytest.mark.parametrize("side", ["reference", "re-run"])
def test_two_records_of_one_job_on_a_side_are_reported(tmp_path, side):
    a = _folder(tmp_path / "a", REF)
    b = _folder(tmp_path / "b", REF)
    rec = make_record("gsd", 0, 0.5)
    rec["job_key"] = "made-without-the-same-key"  # the loader keeps one record per job key; this one slips by
    write((a if side == "reference" else b) / "copy", rec)
    warnings = []
    compare_records(load_records(a), load_records(b), warn=warnings.append)
    assert any(w.startswith(side) and "one job" in w for w in warnings)
