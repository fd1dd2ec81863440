"""``gsd-bench verify``: a re-run that repeats a pinned record says so and exits 0; one that does
not names what differs and exits 1; records it cannot fairly re-run are skipped with the reason,
and nothing a record says is imported or executed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gsd_bench.runner import cpu_kind, cpu_label

GSD_BENCH = str(Path(sys.executable).with_name("gsd-bench"))
SET = Path(__file__).resolve().parent.parent / "evidence" / "verification" / "smoke"


def verify(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([GSD_BENCH, "verify", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A pinned smoke record of an offline and an online method, made in a fresh process."""
    out = tmp_path_factory.mktemp("records")
    for method in ("bc", "ig-lipz"):
        subprocess.run([GSD_BENCH, "evaluate", "--method", method, "--budget", "smoke", "--out", str(out),
                        "--no-progress"], check=True, capture_output=True)
    return out


def test_pinned_records_re_run_bit_identical(made):
    done = verify(str(made))
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("bit-identical pinned") == 2 and "every pinned record reproduced" in done.stdout


def test_a_record_that_does_not_reproduce_names_the_numbers_and_fails(made, tmp_path):
    path = made / "pointmaze" / "extrapolation" / "bc" / "seed0.json"
    rec = json.loads(path.read_text())
    rec["normalized_return"] += 1e-12  # one bit's worth
    rec["versions"]["numpy"] = "0.0.1"
    bad = tmp_path / "pointmaze" / "extrapolation" / "bc"
    bad.mkdir(parents=True)
    (bad / "seed0.json").write_text(json.dumps(rec))
    done = verify(str(bad / "seed0.json"), "--report", str(tmp_path / "report.json"))
    assert done.returncode == 1
    assert "different" in done.stdout and "differs: normalized_return" in done.stdout
    assert "numpy: 0.0.1, now" in done.stdout  # the provenance that differs, as an explanation
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["verdicts"][0]["verdict"] == "different"


def test_native_records_from_another_cpu_and_unregistered_methods_are_skipped_not_run(made, tmp_path):
    rec = json.loads((made / "pointmaze" / "extrapolation" / "bc" / "seed0.json").read_text())
    native = {**rec, "numerics": {"mode": "native"}, "host": {**rec["host"], "cpu": {"model": "Some Other CPU"}}}
    foreign = {**rec, "method": "this:X", "job_key": None}
    def put(name: str, data: dict) -> None:
        folder = tmp_path / "pointmaze" / "extrapolation" / name
        folder.mkdir(parents=True)
        (folder / "seed0.json").write_text(json.dumps(data))

    put("bc", native)
    done = verify(str(tmp_path))
    assert done.returncode == 0, done.stdout  # a native record elsewhere is reported, not failed
    assert "skipped" in done.stdout and "verifiable only on that CPU kind" in done.stdout
    put("this--X", foreign)
    done = verify(str(tmp_path))
    assert done.returncode == 1, done.stdout  # a pinned record that could not be re-run did not reproduce
    assert "2 skipped" in done.stdout and "is never imported" in done.stdout
    assert "Beautiful is better than ugly" not in done.stdout + done.stderr  # `this` was not imported


def test_bad_arguments_exit_2(tmp_path):
    assert verify(str(tmp_path / "missing")).returncode == 2
    assert verify(str(tmp_path)).returncode == 2  # no records there
    assert verify(str(tmp_path), "--sample", "0").returncode == 2


def test_the_committed_verification_set_reproduces_on_its_cpu_kind():
    """A cheap sample of evidence/verification/smoke (made pinned). On the CPU kind that made it,
    every record must repeat bit for bit — a change that moves any number shows here. On another
    kind the outcome is the cross-machine evidence: it is printed (the test is skipped with it),
    and docs/reproducibility.md records each kind seen."""
    records = sorted(SET.rglob("seed0.json"))
    assert len(records) >= 20
    kinds = {cpu_label(json.loads(p.read_text())["host"]["cpu"]) for p in records}
    done = verify(str(SET), "--sample", "4", "--seed", "1")
    if cpu_label(cpu_kind()) not in kinds:
        pytest.skip(f"this CPU ({cpu_label(cpu_kind())}) is not the set's ({', '.join(sorted(kinds))}): "
                    f"verify exit {done.returncode}\n{done.stdout}")
    assert done.returncode == 0, done.stdout + done.stderr
