"""Files from someone else are data: a record's names never become paths outside the output
folder, and a ``module:Class`` name in a record or a checkpoint is never imported."""

from __future__ import annotations

import json
import sys

import pytest

from gsd_bench.cli import main
from gsd_bench.records import load_records
from gsd_bench.runner import JobSpec, run


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("good")
    rec = run(JobSpec(method="oracle-full", budget="smoke"), out, progress=False)
    return {**rec, "_ckpt": None}


def _put(folder, rec: dict, name: str = "oracle-full") -> None:
    path = folder / "pointmaze" / "extrapolation" / name / "seed0.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({k: v for k, v in rec.items() if not k.startswith("_")}))


@pytest.mark.parametrize("field,value", [("split", "x/../../victim/NOTES"), ("domain", "../../etc"),
                                         ("budget", "quick/../../../x"), ("method", "a/b"),
                                         ("method", "x\n<script>"), ("wall_time_s", 1e308),
                                         ("env_steps", 10**400), ("overrides", {"lr": "1e-3\n; touch PWNED"})])
def test_a_record_with_a_hostile_field_is_listed_and_skipped(good, tmp_path, field, value):
    _put(tmp_path / "rec", {**good, field: value})
    records, problems = load_records(tmp_path / "rec")
    assert not records and len(problems) == 1
    assert main(["leaderboard", "--results", str(tmp_path / "rec"), "--out", str(tmp_path / "lb")]) == 2
    assert not (tmp_path / "victim").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["rec"]


def test_a_module_class_name_in_a_record_is_never_imported(good, tmp_path, capsys):
    sys.modules.pop("this", None)
    _put(tmp_path / "rec", good)
    _put(tmp_path / "rec", {**good, "method": "this:X", "job_key": None}, name="this--X")
    assert main(["leaderboard", "--results", str(tmp_path / "rec"), "--out", str(tmp_path / "lb"),
                 "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "this" not in sys.modules and "Beautiful is better" not in captured.out + captured.err
    assert "never imported" in captured.err  # the staleness check says why it could not look
    assert "this:X" in (tmp_path / "lb" / "pointmaze-extrapolation.md").read_text()


def test_a_checkpoint_naming_an_unregistered_module_is_refused_unless_the_user_names_it(tmp_path, capsys):
    rec = run(JobSpec(method="bc", budget="smoke"), tmp_path / "r", progress=False)
    ckpt = tmp_path / "r" / rec["checkpoint"]
    job = json.loads((ckpt / "job.json").read_text())
    (ckpt / "job.json").write_text(json.dumps({**job, "method": "antigravity:X"}))
    sys.modules.pop("antigravity", None)
    assert main(["evaluate", "--checkpoint", str(ckpt), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "never imported" in err and "--method antigravity:X" in err
    assert "antigravity" not in sys.modules and not (tmp_path / "o").exists()


def test_markup_in_a_job_error_or_the_out_path_is_printed_not_interpreted(tmp_path, monkeypatch):
    (tmp_path / "markup_plugin.py").write_text(
        "class Boom:\n"
        "    def fit(self, task, demos, *, budget, seed):\n"
        "        raise RuntimeError('cannot read [/data/demos] or [bold]x[/bold]')\n"
        "    def behaviors(self, n, *, seed):\n"
        "        raise AssertionError\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    out = tmp_path / "res[/x]"
    code = main(["sweep", "--methods", "markup_plugin:Boom,oracle-full", "--domains", "pointmaze", "--splits",
                 "extrapolation", "--seeds", "0", "--budget", "smoke", "--workers", "1", "--retries", "0",
                 "--out", str(out), "--no-progress"])
    assert code == 1  # one job failed, reported; the sweep went on to the other
    assert (out / "pointmaze" / "extrapolation" / "oracle-full" / "seed0.json").exists()


def test_commands_and_csv_cells_built_from_records_stay_data():
    import shlex

    from gsd_bench.commandlines import sweep_command
    from gsd_bench.leaderboard.render import _cell, md_text

    cmd = sweep_command(["gsd"], "pointmaze", "extrapolation", [0, 1], "quick", [("gsd", "lr", "1e-3; touch PWNED #")],
                        out="res dir")
    assert shlex.split(cmd)[-4:] == ["--set", "gsd:lr=1e-3; touch PWNED #", "--out", "res dir"]  # one command
    assert _cell("=HYPERLINK(\"http://x\")") == "'=HYPERLINK(\"http://x\")" and _cell("-0.5") == "-0.5"
    assert md_text("a|b<script>") == "a\\|b&lt;script&gt;"


def test_evaluate_says_where_the_record_went_and_never_replaces_another_jobs_record_unasked(tmp_path, capsys):
    args = ["evaluate", "--method", "oracle-full", "--budget", "smoke", "--out", str(tmp_path), "--no-progress"]
    assert main(args) == 0
    path = tmp_path / "pointmaze" / "extrapolation" / "oracle-full" / "seed0.json"
    assert f"record: {path}" in capsys.readouterr().out
    first = path.read_bytes()
    quick = ["evaluate", "--method", "oracle-full", "--budget", "quick", "--out", str(tmp_path), "--no-progress"]
    assert main(quick) == 2  # the same path, another job: refused, the record kept
    assert "another job" in capsys.readouterr().err and path.read_bytes() == first
    assert main(args) == 0 and "replaced this job's earlier record" in capsys.readouterr().out
