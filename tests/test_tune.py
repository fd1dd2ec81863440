"""``gsd-bench tune``: the grid from the presets' sweep lists, the selection rules, and the
leaderboard's selected rows and tuning-grid table."""

from __future__ import annotations

import json

import pytest

from gsd_bench import tune
from gsd_bench.cli import main
from gsd_bench.io import atomic_write_json
from gsd_bench.leaderboard import write_leaderboards

from test_leaderboard import make_record, write


def test_grid_comes_from_the_preset_lists_the_method_has():
    # DriveLaneshift lists λ_C × 4 and λ_I × 2 (per split): GSD has both, IG only λ_I
    gsd = tune.grid_points("gsd", "drivelaneshift", "extrapolation")
    ig = tune.grid_points("ig", "drivelaneshift", "extrapolation")
    assert len(gsd) == 8 and {p["lambda_c"] for p in gsd} == {"0.1", "0.5", "1.0", "5.0"}
    assert ig == [{"lambda_i": "0.99"}, {"lambda_i": "0.97"}]
    assert tune.grid_points("bc", "drivelaneshift", "extrapolation") == [{}]  # nothing to tune
    # HalfCheetah's λ_I list differs by split
    assert {p["lambda_i"] for p in tune.grid_points("ig", "halfcheetah", "extrapolation")} == {"0.8", "0.7"}
    assert tune.point_label({"lambda_i": "0.9", "lambda_c": "1.0"}) == "lambda_c=1.0,lambda_i=0.9"
    assert tune.point_label({}) == "preset"


def point(test, train, ret, **overrides):
    return tune.PointScore(overrides={k: str(v) for k, v in overrides.items()}, seeds=(0, 1), test_k10=test,
                           train_k10=train, normalized_return=ret)


def test_rules_pick_by_test_or_by_train_error_behind_a_return_guard():
    points = [point(0.10, 0.30, 0.95, lambda_i=0.9),   # best on the test split
              point(0.40, 0.05, 0.60, lambda_i=0.8),   # best train error, but gave up the task
              point(0.30, 0.10, 0.93, lambda_i=0.7)]   # best train error among those that do the task
    assert tune.select(points, "paper").overrides == {"lambda_i": "0.9"}
    assert tune.select(points, "train").overrides == {"lambda_i": "0.7"}
    with pytest.raises(tune.TuneError, match="valid rules"):
        tune.select(points, "oracle")


def grid_records(root, method, scores):
    """Records of one method at several points: {label: (overrides, test avg, return)}."""
    for label, (overrides, avg, ret) in scores.items():
        for seed in (0, 1):
            rec = make_record(method, seed, avg + 0.01 * seed, ret=ret)
            rec["overrides"] = overrides
            rec["job_key"] += label
            write(root / label, rec)


def test_select_only_writes_a_selection_and_the_leaderboard_shows_it(tmp_path, monkeypatch, capsys):
    # given a finished grid of IG on two λ_I points (train error = test / 2 in these records)
    root = tmp_path / "records" / "tuning"
    monkeypatch.setattr(tune, "grid_points", lambda m, d, s: [{"lambda_i": "0.9"}, {"lambda_i": "0.8"}])
    grid_records(root, "ig", {"lambda_i=0.9": ({"lambda_i": "0.9"}, 0.2, 0.9),
                              "lambda_i=0.8": ({"lambda_i": "0.8"}, 0.1, 0.5)})
    # when tune selects without running anything
    code = main(["tune", "--methods", "ig", "--domains", "halfcheetah", "--splits", "interpolation",
                 "--seeds", "0-1", "--out", str(root), "--select-only"])
    assert code == 0
    sel = json.loads((root / "selection.json").read_text())["selected"]
    by_rule = {e["rule"]: e["overrides"] for e in sel}
    # then the paper rule takes the lower test error; the train rule refuses the point that gave up the task
    assert by_rule == {"paper": {"lambda_i": "0.8"}, "train": {"lambda_i": "0.9"}}
    # and the leaderboard shows one row per rule, the grid as a table, and how to reproduce it
    write(tmp_path / "records", make_record("ig", 0, 0.3))  # an untuned preset row beside them
    write_leaderboards(tmp_path / "records", tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "halfcheetah-interpolation.md").read_text()
    assert "`ig [paper-selected] (lambda_i=0.8)`" in md and "`ig [train-selected] (lambda_i=0.9)`" in md
    assert "### Tuning grid" in md and "| `ig` | lambda_i=0.8 | 2 |" in md
    assert "gsd-bench tune --methods ig --domains halfcheetah --splits interpolation --seeds 0-1" in md
    rows = [line for line in md.splitlines() if line.startswith("| `ig")]
    assert not any("`ig (lambda_i=" in r for r in rows)  # grid points enter only as selected rows


def test_a_broken_selection_file_is_reported_not_overwritten(tmp_path, monkeypatch, capsys):
    root = tmp_path / "records" / "tuning"
    monkeypatch.setattr(tune, "grid_points", lambda m, d, s: [{"lambda_i": "0.9"}])
    grid_records(root, "ig", {"lambda_i=0.9": ({"lambda_i": "0.9"}, 0.2, 0.9)})
    (root / "selection.json").write_text("{not json")
    code = main(["tune", "--methods", "ig", "--domains", "halfcheetah", "--splits", "interpolation",
                 "--seeds", "0-1", "--out", str(root), "--select-only"])
    assert code == 2
    assert "not a tuning selection" in capsys.readouterr().err
    assert (root / "selection.json").read_text() == "{not json"  # left for the user to inspect
    # and the leaderboard warns and leaves the folder's records out of the selected rows
    write_leaderboards(tmp_path / "records", tmp_path / "lb", figures=False)
    assert "not a tuning selection" in capsys.readouterr().err


def test_select_only_without_records_is_a_clear_error(tmp_path, capsys):
    code = main(["tune", "--methods", "ig", "--domains", "pointmaze", "--splits", "extrapolation",
                 "--out", str(tmp_path / "empty"), "--select-only"])
    assert code == 2
    assert "no finished records" in capsys.readouterr().err


def test_tune_batches_grid_points_into_one_population_and_keeps_the_point_folders(tmp_path, monkeypatch):
    from test_population import FAST, _same_numbers

    # given two GSD grid points (λ_C 0.5 and 2.0) × two seeds
    points = [{"lambda_c": "0.5", **FAST}, {"lambda_c": "2.0", **FAST}]
    monkeypatch.setattr(tune, "grid_points", lambda m, d, s: points)
    args = ["tune", "--methods", "gsd", "--domains", "pointmaze", "--splits", "extrapolation", "--seeds", "0-1",
            "--budget", "smoke", "--workers", "1", "--no-progress"]
    # when the grid runs as populations of 4, and again one job at a time
    assert main(args + ["--out", str(tmp_path / "pop"), "--population", "4"]) == 0
    assert main(args + ["--out", str(tmp_path / "single"), "--population", "1"]) == 0
    for overrides in points:
        label = tune.point_label(overrides)
        for seed in (0, 1):
            rel = f"{label}/pointmaze/extrapolation/gsd/seed{seed}.json"
            pop, single = (json.loads((tmp_path / d / rel).read_text()) for d in ("pop", "single"))
            # then all four jobs trained as one population across both points, each record in its point's folder
            assert pop["population"]["size"] == 4 and "population" not in single
            # with the numbers (and job key) its single run has
            assert not _same_numbers(pop, single), rel
    # and both selections agree
    sel = [json.loads((tmp_path / d / "selection.json").read_text())["selected"] for d in ("pop", "single")]
    assert [e["overrides"] for e in sel[0]] == [e["overrides"] for e in sel[1]]


def test_a_jobs_folder_places_it_without_changing_its_key(tmp_path):
    from gsd_bench.runner import ConfigError, JobSpec

    plain = JobSpec(method="ig", overrides={"lambda_i": "0.9"})
    placed = JobSpec(method="ig", overrides={"lambda_i": "0.9"}, folder="lambda_i=0.9")
    assert placed.key() == plain.key()
    assert placed.record_path(tmp_path) == plain.record_path(tmp_path / "lambda_i=0.9")
    assert placed.checkpoint_dir(tmp_path) == plain.checkpoint_dir(tmp_path / "lambda_i=0.9")
    for bad in ("../elsewhere", "/abs"):
        with pytest.raises(ConfigError, match="relative path"):
            JobSpec(method="ig", folder=bad)


def test_a_selected_row_is_scored_on_fresh_seeds_when_they_exist(tmp_path, monkeypatch):
    # given a finished grid on seeds 0-1 and its selection
    root = tmp_path / "records" / "tuning"
    monkeypatch.setattr(tune, "grid_points", lambda m, d, s: [{"lambda_i": "0.9"}, {"lambda_i": "0.8"}])
    grid_records(root, "ig", {"lambda_i=0.9": ({"lambda_i": "0.9"}, 0.2, 0.9),
                              "lambda_i=0.8": ({"lambda_i": "0.8"}, 0.1, 0.5)})
    assert main(["tune", "--methods", "ig", "--domains", "halfcheetah", "--splits", "interpolation",
                 "--seeds", "0-1", "--out", str(root), "--select-only"]) == 0
    chosen = json.loads((root / "selection.json").read_text())["selected"]
    # the fresh jobs: each selected point once, seeds the selection never saw, in <out>/fresh/<point>/
    jobs = tune.fresh_jobs(chosen, [5, 6])
    assert sorted((j.folder, j.seed) for j in jobs) == [("fresh/lambda_i=0.8", 5), ("fresh/lambda_i=0.8", 6),
                                                        ("fresh/lambda_i=0.9", 5), ("fresh/lambda_i=0.9", 6)]
    assert main(["tune", "--methods", "ig", "--domains", "halfcheetah", "--splits", "interpolation", "--seeds", "0-1",
                 "--fresh-seeds", "1-2", "--out", str(root), "--select-only"]) == 2  # overlaps the selection seeds
    # when the paper rule's point has run on fresh seeds 5-6 (worse there than on the seeds that chose it)
    for seed in (5, 6):
        rec = make_record("ig", seed, 0.4, ret=0.5)
        rec["overrides"] = {"lambda_i": "0.8"}
        rec["job_key"] += f"fresh{seed}"
        write(root / "fresh" / "lambda_i=0.8", rec)
    # then the leaderboard scores that row on the fresh seeds, says so, and the selection is unchanged
    write_leaderboards(tmp_path / "records", tmp_path / "lb", figures=False)
    md = (tmp_path / "lb" / "halfcheetah-interpolation.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| `ig [paper-selected, fresh seeds"))
    assert "(selected on 0-1)" in row and "| 2 | 0.400" in row
    assert "`ig [train-selected] (lambda_i=0.9)`" in md  # no fresh seeds yet: its selection seeds, as before
    assert "--seeds 0-1 --fresh-seeds 5-6" in md
    assert main(["tune", "--methods", "ig", "--domains", "halfcheetah", "--splits", "interpolation",
                 "--seeds", "0-1", "--out", str(root), "--select-only"]) == 0
    again = json.loads((root / "selection.json").read_text())["selected"]
    assert {e["rule"]: e["overrides"] for e in again} == {e["rule"]: e["overrides"] for e in chosen}
