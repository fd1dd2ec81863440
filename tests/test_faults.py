"""Faults a user's machine produces: a training run killed with SIGKILL at some point, then resumed.

Whenever the kill lands (before the first checkpoint, between checkpoints, during a checkpoint
write), ``evaluate --resume`` must end with the numbers of an uninterrupted run, and no record or
checkpoint file may be left half-written. One kill time runs by default; the others are ``slow``.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

ARGV = ["evaluate", "--method", "ig", "--budget", "smoke", "--no-progress", "--seed", "3",
        "--set", "checkpoint_every=1"]
NUMBERS = ("recovery_error", "train_recovery_error", "normalized_return", "factor_summary")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from gsd_bench.cli import main; sys.exit(main(sys.argv[1:]))", *args]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    subprocess.run(_cli(*ARGV, "--out", str(out)), check=True, capture_output=True)
    return json.loads((out / "pointmaze/extrapolation/ig/seed3.json").read_text())


@pytest.mark.parametrize("delay", [
    pytest.param(4.0, id="after-4s"),
    pytest.param(1.0, id="after-1s", marks=pytest.mark.slow),
    pytest.param(6.5, id="after-6.5s", marks=pytest.mark.slow),
])
def test_a_run_killed_at_any_point_resumes_to_the_uninterrupted_numbers(tmp_path, straight, delay):
    out = tmp_path / "out"
    proc = subprocess.Popen(_cli(*ARGV, "--out", str(out)), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    time.sleep(delay)
    killed = proc.poll() is None
    if killed:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    # nothing half-written: every JSON file that exists parses, and no temp file is left behind
    for p in out.rglob("*"):
        assert not p.name.endswith(".tmp"), p
        if p.suffix == ".json":
            json.loads(p.read_text())
    done = subprocess.run(_cli(*ARGV, "--out", str(out), "--resume"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    resumed = json.loads((out / "pointmaze/extrapolation/ig/seed3.json").read_text())
    for key in NUMBERS:
        assert resumed[key] == straight[key], (key, killed)


SWEEP = ["sweep", "--methods", "bc,ig", "--domains", "pointmaze", "--splits", "extrapolation", "--seeds", "0-1",
         "--budget", "smoke", "--workers", "2", "--no-progress", "--set", "ig:checkpoint_every=1"]


def _records(out):
    return {p.relative_to(out).as_posix(): {k: json.loads(p.read_text())[k] for k in NUMBERS}
            for p in sorted(out.rglob("seed*.json")) if p.name.count(".") == 1}


def test_a_sweep_whose_driver_is_killed_loses_nothing_when_run_again(tmp_path):
    straight = tmp_path / "straight"
    subprocess.run(_cli(*SWEEP, "--out", str(straight)), check=True, capture_output=True)
    out = tmp_path / "out"
    proc = subprocess.Popen(_cli(*SWEEP, "--out", str(out)), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(6.0)
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)  # the driver: its workers die with it (PR_SET_PDEATHSIG)
    proc.wait()
    for p in out.rglob("*.json"):
        json.loads(p.read_text())  # nothing half-written
    again = subprocess.run(_cli(*SWEEP, "--out", str(out)), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert _records(out) == _records(straight) and len(_records(out)) == 4
