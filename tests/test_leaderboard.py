"""``gsd-bench leaderboard``: aggregation over seeds, row order, tiers, the paper's cells, outputs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gsd_bench import leaderboard as lb
from gsd_bench.cli import main
from gsd_bench.io import atomic_write_json
from gsd_bench.records import load_paper

KS = (10, 20, 30, 40, 50)


def make_record(method, seed, avg, *, domain="halfcheetah", split="interpolation", budget="quick",
                ret=0.5, success=None, commit="abc123def4567890"):
    """A hand-made record whose average error is ``avg`` at every K (worst = 2 × avg)."""
    rec = {
        "schema_version": 1, "method": method, "domain": domain, "split": split, "seed": seed,
        "budget": budget, "pool_size": 1500 if budget != "smoke" else 100, "episodes_per_behavior": 5,
        "recovery_error": {"average": {str(k): avg for k in KS}, "worst": {str(k): 2 * avg for k in KS}},
        "train_recovery_error": {"average": {str(k): avg / 2 for k in KS}, "worst": {str(k): avg for k in KS}},
        "normalized_return": ret, "extra_metrics": {} if success is None else {"success_rate": success},
        "desired": {"test": [2.0, 4.0], "train": [1.0, 3.0, 5.0]}, "env_steps": 1000, "wall_time_s": 2.0,
        "job_key": f"{method}-{domain}-{split}-{budget}-{seed}", "overrides": {},
        "versions": {"python": "3.11.7", "torch": "2.13.0+cpu"}, "git_commit": commit,
        "finished_at": "2025-01-01T00:00:00Z",
    }
    return rec


def write(results: Path, rec: dict) -> Path:
    path = results / rec["domain"] / rec["split"] / rec["method"] / f"seed{rec['seed']}.json"
    atomic_write_json(path, rec)
    return path


@pytest.fixture
def results(tmp_path):
    out = tmp_path / "records"
    for seed, avg in enumerate((0.1, 0.2, 0.3)):
        write(out, make_record("ig", seed, avg, ret=0.4 + 0.1 * seed, success=0.5))
    for seed in range(3):
        write(out, make_record("gsd", seed, 0.05, ret=0.9, success=1.0))
        write(out, make_record("oracle-train", seed, 0.4))
        write(out, make_record("oracle-full", seed, 0.01))
    write(out, make_record("bc", 0, 0.7))  # a single seed: no ±
    write(out, make_record("bc", 0, 0.9, budget="smoke", split="extrapolation"))
    # files that are not records must be ignored
    atomic_write_json(out / "halfcheetah/interpolation/ig/seed0.failed.json", {"job_key": "x", "attempts": []})
    atomic_write_json(out / "halfcheetah/interpolation/ig/seed0.ckpt/job.json", {"method": "ig"})
    return out


def test_mean_and_standard_error():
    from gsd_bench.statistics import mean_se

    m, se, n = mean_se([0.1, 0.2, 0.3])
    assert (m, n) == (pytest.approx(0.2), 3)
    assert se == pytest.approx(np.std([0.1, 0.2, 0.3], ddof=1) / math.sqrt(3))
    assert mean_se([0.7]) == (0.7, None, 1)


def test_tables_aggregate_order_and_paper(results):
    tables = lb.build_tables(lb.load_records(results), load_paper())
    assert [(t.domain, t.split, t.budget) for t in tables] == [
        ("halfcheetah", "extrapolation", "smoke"), ("halfcheetah", "interpolation", "quick")]
    quick = tables[1]
    assert [r.method for r in quick.rows] == ["oracle-full", "oracle-train", "gsd", "ig", "bc"]
    ig = next(r for r in quick.rows if r.method == "ig")
    m, se, n = ig.stats["test_average_k10"]
    assert n == 3 and m == pytest.approx(0.2) and se == pytest.approx(0.1 / math.sqrt(3))
    assert ig.stats["test_worst_k50"][0] == pytest.approx(0.4)
    assert ig.stats["success_rate"][0] == pytest.approx(0.5)
    # the paper's App. H: HalfCheetah interpolation, IG, average, K = 10 → 0.258 ± 0.007
    assert ig.paper["test_average_k10"] == (0.258, 0.007)
    bc = next(r for r in quick.rows if r.method == "bc")
    assert bc.stats["test_average_k10"] == (0.7, None, 1) and not bc.paper


def test_markdown_and_csv_written(results, tmp_path):
    out = tmp_path / "boards"
    paths = lb.write_leaderboards(results, out, figures=False)
    assert {p.name for p in paths} == {"halfcheetah-interpolation.md", "halfcheetah-interpolation.csv",
                                       "halfcheetah-extrapolation.md", "halfcheetah-extrapolation.csv", "README.md"}
    md = (out / "halfcheetah-interpolation.md").read_text()
    lines = md.splitlines()
    rows = [ln for ln in lines if ln.startswith("| `")]
    assert [r.split("`")[1] for r in rows[:5]] == ["oracle-full", "oracle-train", "gsd", "ig", "bc"]
    ig_row = next(ln for ln in lines if ln.startswith("| `ig`"))
    assert "0.200 ± 0.058" in ig_row
    paper_row = lines[lines.index(ig_row) + 1]
    assert paper_row.startswith("| ↳ *paper*") and "0.258 ± 0.007" in paper_row
    bc_row = next(ln for ln in lines if ln.startswith("| `bc`"))
    assert "0.700 |" in bc_row and "0.700 ±" not in bc_row
    assert "## Budget tier `quick`" in md and "smoke" not in md.split("## Budget tier")[1].split("\n")[0]
    assert "gsd-bench sweep --methods oracle-full,oracle-train,gsd,ig --domains halfcheetah " \
           "--splits interpolation --seeds 0-2 --budget quick" in md
    assert "--seeds 0 --budget quick" in md  # bc's single seed gets its own command
    assert "`abc123def456`" in md and "torch 2.13.0+cpu" in md and "1500 behaviours" in md
    assert "The paper also reports" in md and "`ig-lipz`" in md

    with open(out / "halfcheetah-interpolation.csv", newline="") as f:
        table = list(csv.DictReader(f))
    ig = next(r for r in table if r["method"] == "ig")
    assert float(ig["test_average_k10"]) == pytest.approx(0.2)
    assert float(ig["test_average_k10_se"]) == pytest.approx(0.1 / math.sqrt(3))
    assert float(ig["test_average_k10_paper"]) == 0.258 and float(ig["test_average_k10_paper_se"]) == 0.007
    assert ig["n_seeds"] == "3" and ig["seeds"] == "0-2" and ig["budget"] == "quick"
    assert next(r for r in table if r["method"] == "bc")["test_average_k10_se"] == ""

    index = (out / "README.md").read_text()
    assert "[halfcheetah-interpolation.md](halfcheetah-interpolation.md)" in index
    assert "gsd-bench leaderboard --results" in index


def test_regeneration_is_byte_identical_and_includes_figures(results, tmp_path):
    out = tmp_path / "boards"
    lb.write_leaderboards(results, out)
    first = {p: p.read_bytes() for p in out.glob("*.*")}
    assert (out / "figures" / "recovery-quick.png").stat().st_size > 10_000
    assert "figures/tradeoff-smoke.png" in (out / "README.md").read_text()
    lb.write_leaderboards(results, out)
    assert {p: p.read_bytes() for p in out.glob("*.*")} == first


def test_checkpoint_figures_are_listed_with_their_command(results, tmp_path):
    out = tmp_path / "boards"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "fig2-pointmaze-extrapolation-ig-condist-seed0.png").write_bytes(b"png")
    lb.write_leaderboards(results, out, figures=False, records_label="recs", out_label="boards")
    index = (out / "README.md").read_text()
    assert "## Figures from checkpoints" in index and "## Figures from the records" not in index
    assert ("gsd-bench plot pointmaze --checkpoint recs/pointmaze/extrapolation/ig-condist/seed0.ckpt "
            "--out boards/figures") in index


def test_bad_files_are_reported_not_counted(results):
    (results / "halfcheetah/interpolation/ig/seed9.json").write_text("{ truncated")
    atomic_write_json(results / "halfcheetah/interpolation/ig/seed8.json", {"hello": 1})
    warnings = []
    recs = lb.load_records(results, warn=warnings.append)
    assert len(recs) == 3 + 9 + 2 and len(warnings) == 2
    assert any("not valid JSON" in w for w in warnings) and any("not a run record" in w for w in warnings)


def test_cli(results, tmp_path, capsys):
    assert main(["leaderboard", "--results", str(results), "--out", str(tmp_path / "b"), "--no-figures"]) == 0
    assert (tmp_path / "b" / "halfcheetah-interpolation.md").exists()
    assert main(["leaderboard", "--results", str(tmp_path / "empty"), "--out", str(tmp_path / "c")]) == 2
    assert "no run records" in capsys.readouterr().err


def test_leaderboard_from_a_real_sweep(tmp_path):
    """End to end: records from real (smoke) runs, not hand-made ones."""
    from gsd_bench.runner import JobSpec, run

    for method in ("oracle-train", "oracle-full"):
        for seed in (0, 1):
            run(JobSpec(method=method, split="interpolation", seed=seed, budget="smoke"), tmp_path / "rec",
                progress=False)
    lb.write_leaderboards(tmp_path / "rec", tmp_path / "b", figures=False)
    rows = list(csv.DictReader(open(tmp_path / "b" / "pointmaze-interpolation.csv")))
    folder = tmp_path / "rec/pointmaze/interpolation/oracle-full"
    recs = [json.loads((folder / f"seed{s}.json").read_text()) for s in (0, 1)]
    expect = np.mean([r["recovery_error"]["average"]["50"] for r in recs])
    assert float(rows[0]["test_average_k50"]) == pytest.approx(expect) and rows[0]["method"] == "oracle-full"


def test_records_made_with_another_preset_are_left_out_with_a_warning(results, tmp_path):
    # Given one real config of today's ig preset and one from "before a preset change"
    from gsd_bench.plugins import make_method

    current = make_method("ig").planned_config("halfcheetah", "interpolation")
    recs = lb.load_records(results)
    ig = sorted((r for r in recs if r.method == "ig"), key=lambda r: r.seed)
    atomic_write_json(ig[0].path, {**ig[0].to_json(), "config": current})
    atomic_write_json(ig[1].path, {**ig[1].to_json(), "config": {**current, "lambda_i": 0.5}})
    warnings = []
    kept = lb.drop_stale(lb.load_records(results), warn=warnings.append)
    # then only the stale one is left out, and the warning says how to refresh it
    assert sorted(r.seed for r in kept if r.method == "ig") == [0, 2]
    assert len(warnings) == 1 and "seed1.json" in warnings[0] and "gsd-bench sweep --methods ig" in warnings[0]
    lb.write_leaderboards(results, tmp_path / "b", figures=False)
    assert "| `ig` | 2 |" in (tmp_path / "b" / "halfcheetah-interpolation.md").read_text()
    lb.write_leaderboards(results, tmp_path / "c", figures=False, include_stale=True)
    assert "| `ig` | 3 |" in (tmp_path / "c" / "halfcheetah-interpolation.md").read_text()


def test_a_tier_swept_into_a_sub_folder_is_reproduced_into_that_folder(results, tmp_path):
    """One folder holds one record per (domain, split, method, seed), so a second tier lives in a
    sub-folder of the records folder; its table's commands must sweep into that sub-folder, or
    running them would replace the other tier's records."""
    for seed in range(2):
        write(results / "paper", make_record("gsd", seed, 0.02, budget="paper"))
    out = tmp_path / "boards"
    lb.write_leaderboards(results, out, figures=False)
    md = (out / "halfcheetah-interpolation.md").read_text()
    paper_part, quick_part = md.split("## Budget tier `quick`")
    assert "## Budget tier `paper`" in paper_part
    assert f"--seeds 0-1 --budget paper --out {results}/paper\n" in paper_part
    assert f"in `{results}/paper/halfcheetah/interpolation/`" in paper_part
    assert f"--budget quick --out {results}\n" in quick_part


def test_diagnostics_collapse_counts_intervals_and_improvement_matrix(tmp_path):
    # given three gsd seeds that learned and three ig seeds, two of them collapsed
    out = tmp_path / "records"
    for seed in range(3):
        g = make_record("gsd", seed, 0.05 + 0.01 * seed)
        g["diagnostics"] = {"log_q_gain": 1.5, "lambda_final": 100.0, "lambda_max": 110.0, "constraint_violation": 0.6}
        g["factor_spread"] = {"std": 1.0, "range_90_fraction": 0.7, "knn_entropy": -3.0, "collapsed": False}
        write(out, g)
        i = make_record("ig", seed, 0.3 + 0.01 * seed)
        i["diagnostics"] = {"log_q_gain": 0.01}
        i["factor_spread"] = {"std": 0.01, "range_90_fraction": 0.02, "knn_entropy": -9.0, "collapsed": seed < 2}
        write(out, i)
    lb.write_leaderboards(out, tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "halfcheetah-interpolation.md").read_text()
    # then the main table counts collapsed seeds, the diagnostics table shows the dead decoder
    ig_rows = [line for line in md.splitlines() if line.startswith("| `ig` |")]
    assert any("2/3" in r for r in ig_rows) and "### Diagnostics" in md
    assert any("0.010" in r for r in ig_rows)
    # and the intervals and the probability of improvement say gsd < ig over every seed pair
    assert "### Intervals and orderings" in md
    assert "| `gsd` | " in md and "**1.00 [1.00, 1.00] better**" in md and "**0.00 [0.00, 0.00] worse**" in md
    csv_text = (tmp_path / "lb" / "halfcheetah-interpolation.csv").read_text()
    assert "test_average_k10_ci95_low" in csv_text.splitlines()[0] and "collapsed" in csv_text.splitlines()[0]


def test_an_extra_metric_and_a_diagnostic_of_one_name_keep_their_own_values(tmp_path):
    # TableTennis's App. E.2 knn_entropy (extra_metrics) and the pool's factor-spread knn_entropy
    # (diagnostics) are different numbers; each table shows its own
    out = tmp_path / "records"
    for seed in range(2):
        r = make_record("gsd", seed, 0.1)
        r["extra_metrics"] = {"knn_entropy": -1.25, "success_rate": 0.5}
        r["factor_spread"] = {"std": 1.0, "range_90_fraction": 0.7, "knn_entropy": -7.5, "collapsed": False}
        write(out, r)
    lb.write_leaderboards(out, tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "halfcheetah-interpolation.md").read_text()
    main, diagnostics = md.split("### Diagnostics")[:2]
    assert "-1.25" in main and "-7.5" not in main
    assert "-7.50" in diagnostics or "-7.5" in diagnostics


def test_an_undefined_extra_metric_is_averaged_over_the_seeds_that_have_it(tmp_path):
    # given TableTennis records where some seeds had < 2 successful latents (no knn_entropy),
    # when the leaderboard is written, then the entropy cell says over how many seeds it is, a
    # method with none shows no number, and the legend explains the metric
    out = tmp_path / "records"
    for seed in range(3):
        g = make_record("gsd", seed, 0.1, domain="tabletennis", split="extrapolation")
        g["extra_metrics"] = {"success_rate": 0.3, **({"knn_entropy": -1.0 - 0.1 * seed} if seed < 2 else {})}
        write(out, g)
        b = make_record("bc", seed, 0.5, domain="tabletennis", split="extrapolation")
        b["extra_metrics"] = {"success_rate": 0.0}
        write(out, b)
    lb.write_leaderboards(out, tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "tabletennis-extrapolation.md").read_text()
    gsd_row = next(line for line in md.splitlines() if line.startswith("| `gsd` | 3 |"))
    bc_row = next(line for line in md.splitlines() if line.startswith("| `bc` | 3 |"))
    assert "-1.05 ± 0.05 (n=2)" in gsd_row
    assert "-20" not in bc_row and "(n=" not in bc_row
    assert "**k-NN entropy**: Eq. 8" in md
    assert "re-scored" not in md
    # and the domain's metrics get their own probability-of-improvement matrices, in their direction
    # (success: gsd's 0.3 beats bc's 0.0 on every seed pair; entropy: bc has no seed with it, no matrix)
    success = md.split("Probability of improvement on **success rate** (higher is better)")[1]
    assert "| P(row > column) |" in success and "**1.00 [1.00, 1.00] better**" in success.split("\n| `gsd` |")[1].splitlines()[0]
    assert "Probability of improvement on **k-NN entropy**" not in md
    # and a record re-scored into (--replace-record) says so in the table's provenance
    g = json.loads((out / "tabletennis/extrapolation/gsd/seed0.json").read_text())
    g["rescored"] = {"git_commit": "feedbeef0123456789", "previous": {"extra_metrics": {"success_rate": 0.3}}}
    write(out, g)
    lb.write_leaderboards(out, tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "tabletennis-extrapolation.md").read_text()
    assert "- re-scored: 1 record(s) re-evaluated from their checkpoints by `feedbeef0123`" in md


@pytest.mark.parametrize("damage", [
    {"recovery_error": None}, {"recovery_error": {"average": {"10": 0.1}, "worst": {}}},
    {"normalized_return": "high"}, {"normalized_return": None}, {"seed": "0"}, {"seed": -1},
    {"method": 3}, {"diagnostics": [1, 2]}, {"recovery_error": {"average": {str(k): float("nan") for k in KS},
                                                               "worst": {str(k): 1.0 for k in KS}}},
])
def test_a_record_with_bad_content_is_listed_and_skipped_not_a_crash(tmp_path, damage, capsys):
    out = tmp_path / "records"
    write(out, make_record("gsd", 0, 0.1))
    bad = make_record("ig", 0, 0.2) | damage
    path = out / "halfcheetah/interpolation/ig/seed0.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(bad))  # what a hand edit or another tool could leave behind
    lb.write_leaderboards(out, tmp_path / "lb", figures=False)
    err = capsys.readouterr().err
    assert f"skipping {path}: not a valid run record" in err
    md = (tmp_path / "lb" / "halfcheetah-interpolation.md").read_text()
    rows = md.splitlines()
    assert any(r.startswith("| `gsd` |") for r in rows) and not any(r.startswith("| `ig` |") for r in rows)


def test_a_domain_declares_which_way_its_extra_metrics_are_better(tmp_path):
    # given DriveLaneshift records: gsd crashes less but shifts less often than ig
    out = tmp_path / "records"
    for seed in range(2):
        for method, crash, shift in (("gsd", 0.1, 0.6), ("ig", 0.4, 0.9)):
            rec = make_record(method, seed, 0.2, domain="drivelaneshift")
            rec["extra_metrics"] = {"crash_rate": crash, "shift_rate": shift, "made_up_rate": shift}
            write(out, rec)
    # when the table is built
    table = lb.build_tables(lb.load_records(out))[0]
    cols = {c.id: c for c in table.columns}
    # then the direction of each column is the domain's declaration (undeclared: better high)
    assert cols["crash_rate"].lower_is_better and not cols["shift_rate"].lower_is_better
    assert not cols["made_up_rate"].lower_is_better
    md = lb.markdown_table(table, table.columns, with_paper=False).splitlines()
    cell = {(line.split("`")[1], c.id): text.strip() for line in md[2:]
            for c, text in zip(table.columns, line.strip("|").split("|")[2:])}
    assert cell[("gsd", "crash_rate")] == "**0.100 ± 0.000**" and cell[("ig", "crash_rate")] == "0.400 ± 0.000"
    assert cell[("ig", "shift_rate")] == "**0.900 ± 0.000**" and cell[("ig", "made_up_rate")].startswith("**")


def test_reference_rows_are_the_methods_declared_so():
    from gsd_bench.display import reference_rank

    assert [reference_rank(m) for m in ("oracle-full", "oracle-train", "gsd", "not-a-method")] == [0, 1, None, None]


def test_records_from_an_uncommitted_tree_are_refused_unless_allowed(tmp_path, monkeypatch, capsys):
    from gsd_bench.cli import main
    from gsd_bench.runner import JobSpec, run

    rec = run(JobSpec(method="oracle-full", budget="smoke"), tmp_path / "rec", progress=False)
    path = tmp_path / "rec" / "pointmaze" / "extrapolation" / "oracle-full" / "seed0.json"
    path.write_text(json.dumps({**rec, "git_commit": "0" * 40 + "-dirty"}))
    monkeypatch.delenv("GSD_BENCH_ALLOW_DIRTY", raising=False)
    assert main(["leaderboard", "--results", str(tmp_path / "rec"), "--out", str(tmp_path / "lb"), "--no-figures"]) == 2
    assert "--allow-dirty" in capsys.readouterr().err and not (tmp_path / "lb").exists()
    assert main(["leaderboard", "--results", str(tmp_path / "rec"), "--out", str(tmp_path / "lb"), "--no-figures",
                 "--allow-dirty"]) == 0
    table = (tmp_path / "lb" / "pointmaze-extrapolation.md").read_text()
    assert "dirty tree" in table and "| 1/1 |" in table
    assert "--allow-dirty" in (tmp_path / "lb" / "README.md").read_text()
