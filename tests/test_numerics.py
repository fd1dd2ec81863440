"""Pinned numerics (gsd_bench.numerics): in effect in the CLI, a sweep worker and the Python API,
as a fresh process reports it; ``--numerics native`` is honoured and recorded; a pin that was
defeated is never claimed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gsd_bench import numerics
from gsd_bench.cli import main

HAS_AVX2 = "avx2" in Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else False
needs_avx2 = pytest.mark.skipif(not HAS_AVX2, reason="pinned numerics need an x86-64 CPU with AVX2")
GSD_BENCH = str(Path(sys.executable).with_name("gsd-bench"))
PROBE = "import gsd_bench, json; from gsd_bench import numerics; print(json.dumps(numerics.provenance()))"


def fresh_env(**extra: str) -> dict[str, str]:
    """This environment without the pin the test process itself set: a new user's shell."""
    env = {k: v for k, v in os.environ.items() if k not in numerics.PINNED and k != numerics.MODE_ENV}
    return {**env, **extra}


def probe(code: str = PROBE, **extra: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], env=fresh_env(**extra), capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


@needs_avx2
def test_importing_gsd_bench_pins_torch_mkl_numpy_and_threads():
    got = probe()
    assert got["mode"] == "pinned" and "reasons" not in got
    assert got["torch_capability"] == "AVX2" and got["torch_threads"] == 1
    assert got["blas"] == "mkl" and got["mkl_cbwr"] == "COMPATIBLE"
    assert got["numpy_dispatch"] in ("X86_V3", "baseline") and got["numpy_blas_core"] in ("Haswell", "unknown")


def test_native_mode_leaves_the_libraries_alone():
    got = probe(GSD_BENCH_NUMERICS="native")
    assert got["mode"] == "native" and got["requested"] == "native"
    assert got["env"]["MKL_CBWR"] is None and got["env"]["ATEN_CPU_CAPABILITY"] is None
    assert got["mkl_cbwr"] != "COMPATIBLE"


def test_a_pin_defeated_by_an_earlier_torch_import_is_not_claimed():
    got = probe("import torch; " + PROBE)
    assert got["mode"] == "unpinned" and got["requested"] == "pinned"
    assert any("torch was imported before gsd_bench" in r for r in got["reasons"])


def _record(folder: Path) -> dict:
    (path,) = folder.rglob("seed0.json")
    return json.loads(path.read_text())


@needs_avx2
def test_the_cli_records_pinned_and_numerics_native_starts_a_native_process(tmp_path):
    args = ["evaluate", "--method", "oracle-full", "--budget", "smoke", "--no-progress"]
    subprocess.run([GSD_BENCH, *args, "--out", str(tmp_path / "p")], env=fresh_env(), check=True, capture_output=True)
    pinned = _record(tmp_path / "p")["numerics"]
    assert pinned["mode"] == "pinned" and pinned["torch_threads"] == 1
    subprocess.run([GSD_BENCH, *args, "--out", str(tmp_path / "n"), "--numerics", "native"], env=fresh_env(),
                   check=True, capture_output=True)
    native = _record(tmp_path / "n")
    assert native["numerics"]["mode"] == "native"
    assert native["command"][-2:] == ["--numerics", "native"]


@needs_avx2
def test_a_sweep_worker_runs_pinned_with_one_learner_thread_whatever_its_cpus(tmp_path):
    subprocess.run([GSD_BENCH, "sweep", "--methods", "oracle-full", "--domains", "pointmaze", "--splits", "extrapolation",
                    "--budget", "smoke", "--seeds", "0", "--workers", "1",
                    "--cpus-per-job", "2", "--out", str(tmp_path), "--no-progress"], env=fresh_env(), check=True,
                   capture_output=True)
    got = _record(tmp_path)["numerics"]
    assert got["mode"] == "pinned" and got["torch_threads"] == 1


@needs_avx2
def test_the_python_api_records_pinned(tmp_path):
    code = (f"import gsd_bench, json; r = gsd_bench.evaluate('oracle-full', budget='smoke', out={str(tmp_path)!r}); "
            "print(json.dumps(r['numerics']))")
    assert probe(code)["mode"] == "pinned"


def test_asking_an_in_process_cli_call_for_the_other_mode_is_refused(capsys):
    other = "native" if numerics.requested() == "pinned" else "pinned"
    assert main(["evaluate", "--method", "oracle-full", "--numerics", other]) == 2
    assert "GSD_BENCH_NUMERICS" in capsys.readouterr().err
