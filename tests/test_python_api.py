"""The Python API beside the CLI: ``gsd_bench.evaluate`` and ``gsd_bench.load_records``."""

from __future__ import annotations

import subprocess
import sys

import gsd_bench


def test_evaluate_takes_an_instance_or_a_name_and_returns_the_record(tmp_path):
    from gsd_bench.methods.ig import IG

    # given a method object built in a notebook, with an option set on it
    method = IG()
    rec = gsd_bench.evaluate(method, budget="smoke", out=tmp_path, overrides={"bc_warmstart_steps": 20})
    # then it is scored under the protocol and filed under the name its class is registered as,
    # with the option in the record and its job key
    assert rec["method"] == "ig" and rec["config"]["bc_warmstart_steps"] == 20
    assert rec["overrides"] == {"bc_warmstart_steps": "20"}
    assert set(rec["recovery_error"]) == {"average", "worst"} and "log_q_gain" in rec["diagnostics"]
    # and a registered name gives the same record as the CLI's job: the same job, the same key
    by_name = gsd_bench.evaluate("ig", budget="smoke", out=tmp_path / "b", overrides={"bc_warmstart_steps": "20"})
    assert by_name["recovery_error"] == rec["recovery_error"] and by_name["job_key"] == rec["job_key"]
    other = gsd_bench.evaluate(IG(), budget="smoke", out=tmp_path / "c", overrides={"bc_warmstart_steps": 30})
    assert other["job_key"] != rec["job_key"]  # other options, another job


def test_importing_the_package_stays_light():
    code = "import sys, gsd_bench; print(sorted(m for m in ('torch', 'mujoco', 'highway_env') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
