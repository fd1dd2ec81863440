"""``gsd_bench.records``: a run record is checked when it is built, read by attribute or JSON key,
and a folder's unreadable files are listed, not read."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from gsd_bench import records
from gsd_bench.io import atomic_write_json
from gsd_bench.records import RecordError, RunRecord, load_records

from test_leaderboard import make_record, write

COMMITTED = Path(__file__).parents[1] / "leaderboards/records/pointmaze/extrapolation/gsd/seed0.json"


def test_the_schema_version_is_the_one_the_runner_writes():
    from gsd_bench.runner import SCHEMA_VERSION

    assert records.SCHEMA_VERSION == SCHEMA_VERSION


def test_a_committed_record_round_trips_and_reads_both_ways():
    # given a record file as the runner wrote it
    data = json.loads(COMMITTED.read_text())
    rec = RunRecord.from_json(data, path=COMMITTED)
    # then its JSON comes back unchanged, typed fields and the method's own keys alike
    assert rec.to_json() == data
    assert rec.recovery_error == data["recovery_error"] and rec.error("worst", 30) == data["recovery_error"]["worst"]["30"]
    assert rec.extra["host"] == data["host"] and rec["host"] == data["host"] and rec.path == COMMITTED
    assert dict(rec) == data and rec.get("no such key") is None
    # and it is frozen
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.seed = 3


def test_a_record_does_not_share_the_dicts_it_was_built_from():
    data = make_record("gsd", 0, 0.1)
    rec = RunRecord.from_json(data)
    data["recovery_error"]["average"]["10"] = 99.0
    assert rec.error("average", 10) == 0.1


def test_a_future_schema_version_is_refused_with_a_clear_message(tmp_path):
    # given a record written by a newer gsd-bench
    with pytest.raises(RecordError, match=r"schema_version 2 is newer than this gsd-bench reads \(1\); upgrade"):
        RunRecord.from_json(make_record("gsd", 0, 0.1) | {"schema_version": 2})
    write(tmp_path, make_record("gsd", 0, 0.1) | {"schema_version": 2})
    write(tmp_path, make_record("ig", 0, 0.1))
    # when a folder holding it is loaded, then it is listed as a problem and the others are read
    recs, problems = load_records(tmp_path)
    assert [r.method for r in recs] == ["ig"]
    assert len(problems) == 1 and "gsd/seed0.json: record schema_version 2 is newer" in str(problems[0])


@pytest.mark.parametrize("damage, message", [
    ({"seed": True}, "seed is not a non-negative integer"),
    ({"budget": ""}, "budget is not a non-empty string"),
    ({"train_recovery_error": {"average": {}, "worst": {}}}, "train_recovery_error.average does not hold"),
    ({"normalized_return": float("inf")}, "normalized_return is not a finite number"),
    ({"extra_metrics": {"success_rate": float("nan")}}, "extra_metrics success_rate is not a finite number"),
    ({"pool_size": 1.5}, "pool_size is not a non-negative integer"),
    ({"overrides": ["x"]}, "overrides is not an object"),
    ({"schema_version": "1"}, "schema_version '1' is not one this gsd-bench reads"),
])
def test_bad_content_is_refused_with_what_is_wrong(damage, message):
    with pytest.raises(RecordError, match=message):
        RunRecord.from_json(make_record("gsd", 0, 0.1) | damage)


def test_missing_keys_and_bad_json_are_problems_not_records(tmp_path):
    write(tmp_path, make_record("gsd", 0, 0.1))
    atomic_write_json(tmp_path / "halfcheetah/interpolation/ig/seed1.json", {"method": "ig"})
    (tmp_path / "halfcheetah/interpolation/ig/seed2.json").write_text("[1, 2")
    recs, problems = load_records(tmp_path)
    assert len(recs) == 1 and [p.path.name for p in problems] == ["seed1.json", "seed2.json"]
    assert "missing domain, split, seed, budget" in problems[0].reason and "not valid JSON" in problems[1].reason


def test_null_optional_fields_read_as_absent():
    rec = RunRecord.from_json(make_record("gsd", 0, 0.1) | {"diagnostics": None, "git_commit": None,
                                                            "train_recovery_error": None})
    assert rec.diagnostics == {} and rec.git_commit is None and rec.error("average", 10, train=True) is None


def test_duplicates_of_one_job_keep_the_latest_finished(tmp_path):
    write(tmp_path, make_record("gsd", 0, 0.1) | {"finished_at": "2025-01-01T00:00:00Z"})
    write(tmp_path / "copy", make_record("gsd", 0, 0.2) | {"finished_at": "2025-02-01T00:00:00Z"})
    recs, _ = load_records(tmp_path)
    assert len(recs) == 1 and recs[0].error("average", 10) == 0.2


def test_a_selected_copy_keeps_its_content_and_path():
    rec = RunRecord.from_json(make_record("gsd", 0, 0.1), path=Path("r/seed0.json"))
    chosen = dataclasses.replace(rec, selection="train")
    assert chosen.label == "gsd [train]" and chosen.path == rec.path and chosen.to_json() == rec.to_json()
