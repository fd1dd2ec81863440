"""``gsd-bench sweep``: grid expansion, local and Ray backends, idempotence, failures, resume, writers."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gsd_bench import sweep as sw
from gsd_bench.cli import main
from gsd_bench.io import atomic_write_json
from gsd_bench.runner import JobSpec

# Toy methods live in a generated module on sys.path (and PYTHONPATH, for Ray workers), so spawned
# worker processes can import them by the ``module:Class`` name whatever pytest's import mode is.
TOYS = textwrap.dedent('''
    import json, os
    from pathlib import Path

    import numpy as np

    from gsd_bench.domains.pointmaze import PointMazeExpert
    from gsd_bench.io import atomic_write_json


    class _Base:
        def fit(self, task, demos, *, budget, seed):
            pass

        def behaviors(self, n, *, seed):
            return PointMazeExpert(np.linspace(-1.0, 1.0, n))


    class FailingFit(_Base):
        """fit always raises."""

        def fit(self, task, demos, *, budget, seed):
            raise RuntimeError(f"boom in fit (seed {seed})")


    class Sleepy(_Base):
        """Writes its worker's pid next to the checkpoint, then sleeps far longer than any test."""

        def set_context(self, ctx):
            self.ctx = ctx

        def fit(self, task, demos, *, budget, seed):
            import time
            Path(self.ctx.checkpoint_dir).mkdir(parents=True, exist_ok=True)
            atomic_write_json(Path(self.ctx.checkpoint_dir) / "pid.json", {"pid": os.getpid()})
            time.sleep(120)


    class DieOnce(_Base):
        """Checkpoints step 7, then kills its own process the first time; resumes from step 7."""

        def __init__(self):
            self.resumed_from = None

        def set_context(self, ctx):
            self.ctx = ctx

        def fit(self, task, demos, *, budget, seed):
            ckpt = Path(self.ctx.checkpoint_dir)
            state = ckpt / "state.json"
            if self.ctx.resume and state.exists():
                self.resumed_from = json.loads(state.read_text())["step"]
                return
            atomic_write_json(state, {"step": 7})
            if not (ckpt / "died").exists():
                (ckpt / "died").touch()
                os._exit(13)

        def config(self):
            return {"resumed_from": self.resumed_from}
''')
TOY_MODULE = "gsd_sweep_toys"


@pytest.fixture(scope="module")
def toys(tmp_path_factory):
    folder = tmp_path_factory.mktemp("toys")
    (folder / f"{TOY_MODULE}.py").write_text(TOYS)
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))


def smoke_jobs(methods, seeds=(0, 1), split="extrapolation"):
    return sw.expand_grid(list(methods), ["pointmaze"], [split], list(seeds), "smoke")


def mtimes(out: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in out.rglob("seed*.json")}


# ---------------------------------------------------------------------------------- unit tests


def test_parse_and_format_seeds():
    assert sw.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert sw.parse_seeds("3,0-1,1") == [0, 1, 3]
    assert sw.format_seeds([0, 1, 2, 4, 6, 7]) == "0-2,4,6-7"
    for bad in ("", "a", "4-2", "1-x"):
        with pytest.raises(Exception, match="--seeds"):
            sw.parse_seeds(bad)


def test_overrides_global_and_scoped():
    got = sw.parse_overrides(["lr=0.1", "bc:grad_steps=5", "pkg.mod:Cls:hidden=3"], ["bc", "pkg.mod:Cls"])
    assert got == {"bc": {"lr": "0.1", "grad_steps": "5"}, "pkg.mod:Cls": {"lr": "0.1", "hidden": "3"}}
    with pytest.raises(Exception, match="not in --methods"):
        sw.parse_overrides(["gsd:lr=1"], ["bc"])


def test_grid_order_and_keys():
    jobs = sw.expand_grid(["bc", "oracle-full"], ["pointmaze"], ["interpolation", "extrapolation"], [0, 1], "smoke")
    assert len(jobs) == 8 and len({j.key() for j in jobs}) == 8
    assert [(j.split, j.method, j.seed) for j in jobs[:3]] == [
        ("interpolation", "bc", 0), ("interpolation", "bc", 1), ("interpolation", "oracle-full", 0)]


def test_cli_rejects_bad_input_before_running(tmp_path, capsys):
    base = ["sweep", "--domains", "pointmaze", "--budget", "smoke", "--out", str(tmp_path), "--no-progress"]
    assert main([*base, "--methods", "nope"]) == 2
    assert "unknown method 'nope'" in capsys.readouterr().err
    assert main([*base, "--methods", "oracle-full", "--set", "lr=1"]) == 2
    assert "takes no --set options" in capsys.readouterr().err
    assert main([*base, "--methods", "bc", "--splits", "sideways"]) == 2
    assert main([*base, "--methods", "bc", "--backend", "local", "--gpus-per-job", "1"]) == 2
    assert "use --backend ray" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*.json"))


def test_cli_imports_stay_light():
    code = ("import sys, gsd_bench.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('torch', 'ray', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_lock_keeps_a_second_runner_out(tmp_path):
    job = JobSpec(method="oracle-full", split="extrapolation", seed=0, budget="smoke")
    with sw._job_lock(job, tmp_path) as got:
        assert got
        assert sw.execute(dict(job.__dict__), str(tmp_path), resume=False, attempt=1)["status"] == sw.BUSY
    assert sw.execute(dict(job.__dict__), str(tmp_path), resume=False, attempt=1)["status"] == sw.DONE
    assert sw.is_finished(job, tmp_path)


def test_foreign_checkpoint_is_not_resumed(tmp_path):
    smoke = JobSpec(method="bc", seed=0, budget="smoke")
    quick = JobSpec(method="bc", seed=0, budget="quick")
    ckpt = smoke.checkpoint_dir(tmp_path)
    ckpt.mkdir(parents=True)
    atomic_write_json(ckpt / "job.json", dict(smoke.__dict__))
    assert sw.should_resume(smoke, tmp_path)
    assert not sw.should_resume(quick, tmp_path)  # same path, another job's checkpoint


# --------------------------------------------------------------------------- sweeps (local)


def test_local_sweep_then_idempotent(tmp_path):
    jobs = smoke_jobs(["bc", "oracle-train"])
    first = sw.sweep(jobs, tmp_path, workers=2, progress=False)
    assert (len(first.done), len(first.skipped), len(first.failed)) == (4, 0, 0)
    for job in jobs:
        rec = json.loads(job.record_path(tmp_path).read_text())
        assert rec["job_key"] == job.key() and rec["budget"] == "smoke"
        assert rec["command"][:2] == ["gsd-bench", "evaluate"]
        assert not sw.running_path(job, tmp_path).exists()
    before = mtimes(tmp_path)
    second = sw.sweep(jobs, tmp_path, workers=2, progress=False)
    assert len(second.skipped) == 4 and not second.done and not second.failed
    assert mtimes(tmp_path) == before
    oracle = [j for j in jobs if j.method == "oracle-train"]
    forced = sw.sweep(oracle, tmp_path, workers=1, progress=False, force=True)
    assert len(forced.done) == 2 and not any(o.resumed for o in forced.done)
    assert all(mtimes(tmp_path)[str(j.record_path(tmp_path))] > before[str(j.record_path(tmp_path))] for j in oracle)


def test_failing_job_is_recorded_while_others_finish(tmp_path, toys):
    jobs = smoke_jobs([f"{TOY_MODULE}:FailingFit", "oracle-full"])
    summary = sw.sweep(jobs, tmp_path, workers=2, retries=1, progress=False)
    assert len(summary.done) == 2 and len(summary.failed) == 2
    for o in summary.failed:
        failure = json.loads(o.failure_path.read_text())
        assert failure["job_key"] == o.job.key() and failure["gave_up"] is True
        assert [a["attempt"] for a in failure["attempts"]] == [1, 2]
        assert "boom in fit" in failure["attempts"][-1]["traceback"]
        assert "Traceback" in failure["attempts"][-1]["traceback"]
        assert not o.job.record_path(tmp_path).exists()
    assert all(o.job.record_path(tmp_path).exists() for o in summary.done)


def test_killed_worker_is_recorded_then_resumed(tmp_path, toys):
    jobs = smoke_jobs([f"{TOY_MODULE}:DieOnce", "oracle-full"])
    first = sw.sweep(jobs, tmp_path, workers=2, retries=0, progress=False)
    assert len(first.failed) == 2 and len(first.done) == 2  # the worker died; the oracle still ran
    attempt = json.loads(first.failed[0].failure_path.read_text())["attempts"][0]
    assert attempt["exit_code"] == 13 and "exited with code 13" in attempt["error"]
    second = sw.sweep(jobs, tmp_path, workers=2, retries=0, progress=False)
    assert len(second.done) == 2 and len(second.skipped) == 2 and not second.failed
    for o in second.done:
        assert o.resumed
        assert json.loads(o.record_path.read_text())["config"] == {"resumed_from": 7}
        assert not sw.failed_path(o.job, tmp_path).exists()


def test_death_is_retried_with_resume_in_one_sweep(tmp_path, toys):
    jobs = smoke_jobs([f"{TOY_MODULE}:DieOnce"], seeds=(0,))
    summary = sw.sweep(jobs, tmp_path, workers=1, retries=1, progress=False)
    (o,) = summary.done
    assert o.attempts == 2 and o.resumed
    assert not sw.failed_path(o.job, tmp_path).exists()


# ---------------------------------------------------------------------------- sweeps (ray)


def test_ray_backend_sweep_crash_and_idempotence(tmp_path, toys, monkeypatch):
    ray = pytest.importorskip("ray")  # the test extra installs ray; CI runs this
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(toys)}})
    try:
        jobs = smoke_jobs(["bc", "oracle-full"]) + smoke_jobs([f"{TOY_MODULE}:DieOnce"], seeds=(0,))
        first = sw.sweep(jobs, tmp_path, backend="ray", retries=1, progress=False)
        assert len(first.done) == 5 and not first.failed
        assert first.workers == 2
        died = next(o for o in first.done if "DieOnce" in o.job.method)
        assert died.attempts == 2 and died.resumed
        # a Ray task runs in this process's numerics, one learner thread (gsd_bench.numerics)
        made = json.loads(next(o for o in first.done if o.job.method == "bc").record_path.read_text())
        assert made["numerics"]["requested"] == "pinned" and made["numerics"]["torch_threads"] == 1
        before = mtimes(tmp_path)
        second = sw.sweep(jobs, tmp_path, backend="ray", progress=False)
        assert len(second.skipped) == 5 and mtimes(tmp_path) == before
        # a population is one Ray task; its members' records come back to the driver, each with
        # the numbers of its single run
        from test_population import FAST, _same_numbers

        gsd = [dataclasses.replace(j, overrides=dict(FAST)) for j in smoke_jobs(["gsd"])]
        pop = sw.sweep(gsd, tmp_path / "pop", backend="ray", progress=False, population=2)
        single = sw.sweep(gsd, tmp_path / "single", workers=1, progress=False)
        assert len(pop.done) == len(single.done) == 2
        for job in gsd:
            a, b = (json.loads(job.record_path(tmp_path / d).read_text()) for d in ("pop", "single"))
            assert a["population"]["size"] == 2 and not _same_numbers(a, b)
    finally:
        ray.shutdown()


# -------------------------------------------------------------------------- concurrent writes


def _writer(out: str, worker: int, n: int) -> None:
    for i in range(n):
        payload = {"worker": worker, "i": i, "blob": "x" * 20_000}
        atomic_write_json(Path(out) / "pointmaze" / "extrapolation" / f"w{worker}" / f"seed{i}.json", payload)
        atomic_write_json(Path(out) / "shared.json", payload)  # everyone also races on one path


def test_concurrent_writers_never_lose_or_corrupt_a_record(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(str(tmp_path), w, 40)) for w in range(6)]
    for p in procs:
        p.start()
    reads = 0
    while any(p.is_alive() for p in procs):
        shared = tmp_path / "shared.json"
        if shared.exists():
            assert len(json.loads(shared.read_text())["blob"]) == 20_000
            reads += 1
    for p in procs:
        p.join()
        assert p.exitcode == 0
    records = list(tmp_path.rglob("seed*.json"))
    assert len(records) == 6 * 40
    assert {(r["worker"], r["i"]) for r in map(lambda p: json.loads(p.read_text()), records)} == {
        (w, i) for w in range(6) for i in range(40)}
    assert not list(tmp_path.rglob("*.tmp"))


def test_record_made_with_another_preset_is_stale_and_re_run(tmp_path, capsys):
    # Given a finished ig job whose record says it ran with another lambda_i than the preset's
    job = JobSpec(method="ig", seed=0, budget="smoke")
    assert sw.execute(dict(job.__dict__), str(tmp_path), resume=False, attempt=1)["status"] == sw.DONE
    assert sw.is_finished(job, tmp_path)
    rec = json.loads(job.record_path(tmp_path).read_text())
    assert rec["config"]["lambda_i"] != 0.123
    rec["config"]["lambda_i"] = 0.123
    atomic_write_json(job.record_path(tmp_path), rec)
    # then it no longer counts as finished, its checkpoint is not resumed, and a sweep re-runs it
    assert sw.is_stale(job, rec) and not sw.is_finished(job, tmp_path) and not sw.should_resume(job, tmp_path)
    again = sw.sweep([job], tmp_path, workers=1, progress=False)
    assert len(again.done) == 1 and not again.done[0].resumed
    assert "was made with another config" in capsys.readouterr().err
    fresh = json.loads(job.record_path(tmp_path).read_text())
    assert fresh["config"]["lambda_i"] != 0.123 and sw.is_finished(job, tmp_path)
    # and methods that cannot say their config beforehand are never called stale
    oracle = JobSpec(method="oracle-train", seed=0, budget="smoke")
    assert not sw.is_stale(oracle, {"config": {"anything": 1}})


def test_an_option_added_after_a_record_reads_at_its_legacy_value():
    # given a GSD record made before constraint_form existed (its config lacks the key)
    from gsd_bench.methods.gsd import GSD
    from gsd_bench.staleness import _planned_config

    job = JobSpec(method="gsd", seed=0, budget="smoke")
    planned = json.loads(_planned_config("gsd", "pointmaze", "extrapolation", ())[0])
    old = {k: v for k, v in planned.items() if k != "constraint_form"}
    # then it is stale exactly when today's value differs from the one runs used before the option
    assert sw.is_stale(job, {"config": old}) == (planned["constraint_form"] != GSD.legacy_config["constraint_form"])
    forced = JobSpec(method="gsd", seed=0, budget="smoke", overrides={"constraint_form": "norm"})
    assert not sw.is_stale(forced, {"config": {**old, **{"constraint_form": "norm"}}})
    assert not sw.is_stale(forced, {"config": {k: v for k, v in
                                               json.loads(_planned_config("gsd", "pointmaze", "extrapolation",
                                                                          (("constraint_form", "norm"),))[0]).items()
                                               if k != "constraint_form"}})
    # and a key a method does not have never enters the comparison (IG has no constraint)
    ig = JobSpec(method="ig", seed=0, budget="smoke")
    assert not sw.is_stale(ig, {"config": json.loads(_planned_config("ig", "pointmaze", "extrapolation", ())[0])})


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux-only")
def test_stopping_a_sweep_stops_its_workers_before_they_write_anything(tmp_path, toys):
    import os
    import signal
    import time

    job = JobSpec(method=f"{TOY_MODULE}:Sleepy", seed=0, budget="smoke")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(toys), os.environ.get("PYTHONPATH", "")])}
    sweep = subprocess.Popen([sys.executable, "-m", "gsd_bench.cli", "sweep", "--methods", job.method,
                              "--seeds", "0", "--budget", "smoke", "--splits", "extrapolation", "--workers", "1",
                              "--out", str(tmp_path), "--no-progress"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pid_file = job.checkpoint_dir(tmp_path) / "pid.json"
    deadline = time.monotonic() + 60
    while not pid_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    worker = json.loads(pid_file.read_text())["pid"]
    sweep.send_signal(signal.SIGKILL)  # the harshest stop: no handler of ours runs
    sweep.wait(timeout=30)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(worker, signal.SIGKILL)
        pytest.fail("the worker outlived its sweep")
    assert not job.record_path(tmp_path).exists()


@pytest.mark.parametrize("damage", ["another config", "garbage"])
def test_a_state_that_cannot_be_resumed_is_set_aside_and_the_job_restarts(tmp_path, damage, capsys):
    # given an interrupted gsd job whose training state is unusable for today's job
    job = JobSpec(method="gsd", seed=0, budget="smoke", overrides={"bc_warmstart_steps": "20"})
    assert sw.execute(dict(job.__dict__), str(tmp_path), resume=False, attempt=1)["status"] == sw.DONE
    straight = json.loads(job.record_path(tmp_path).read_text())
    job.record_path(tmp_path).unlink()
    state = job.checkpoint_dir(tmp_path) / "train_state.pt"
    if damage == "garbage":
        state.write_bytes(b"not a torch file")
    else:
        other = JobSpec(method="gsd", seed=0, budget="smoke", overrides={"bc_warmstart_steps": "20", "lambda_c": "3"})
        sw.execute(dict(other.__dict__), str(tmp_path / "other"), resume=False, attempt=1)
        state.write_bytes((other.checkpoint_dir(tmp_path / "other") / "train_state.pt").read_bytes())
    bad = state.read_bytes()
    # when the sweep resumes it
    result = sw.execute(dict(job.__dict__), str(tmp_path), resume=True, attempt=1)
    # then the attempt says why, keeps the bad state aside, and ends with an uninterrupted run's numbers
    assert result["status"] == sw.DONE
    assert "starting from scratch" in capsys.readouterr().err
    aside = list(tmp_path.glob("pointmaze/extrapolation/gsd/seed0.ckpt.rejected-*"))
    assert len(aside) == 1 and (aside[0] / "train_state.pt").read_bytes() == bad
    again = json.loads(job.record_path(tmp_path).read_text())
    assert again["recovery_error"] == straight["recovery_error"] and again["diagnostics"] == straight["diagnostics"]


def test_a_record_whose_method_cannot_load_is_reported_not_silently_current(tmp_path):
    # given a record of a method that no longer imports
    from gsd_bench import sweep as sw
    from gsd_bench.runner import JobSpec

    job = JobSpec(method="no_such_pkg.mod:Gone", seed=0, budget="smoke")
    # then its staleness is unknown, with the method and the error named
    check = sw.check_stale(job, {"config": {"lr": 1.0}})
    assert check.staleness is sw.Staleness.UNKNOWN and "no_such_pkg.mod:Gone" in check.reason
    assert "PluginError" in check.reason
    # and is_stale warns and counts it as current, as before
    warnings = []
    assert not sw.is_stale(job, {"config": {"lr": 1.0}}, warn=warnings.append)
    assert len(warnings) == 1 and "no_such_pkg.mod:Gone" in warnings[0]
    # while a method that cannot say its config beforehand stays plainly current, without a warning
    oracle = JobSpec(method="oracle-train", seed=0, budget="smoke")
    assert sw.check_stale(oracle, {"config": {"anything": 1}}).staleness is sw.Staleness.CURRENT


def test_a_record_of_an_older_domain_version_is_stale(tmp_path, monkeypatch):
    # Given a finished job, its record stores the domain's versioned id
    job = JobSpec(method="oracle-train", seed=0, budget="smoke")
    assert sw.execute(dict(job.__dict__), str(tmp_path), resume=False, attempt=1)["status"] == sw.DONE
    rec = json.loads(job.record_path(tmp_path).read_text())
    assert rec["gym_id"] == "gsd_bench/PointMaze-v0" and not sw.is_stale(job, rec)
    # and a record from before the field existed reads as version 0, i.e. current today
    assert not sw.is_stale(job, {k: v for k, v in rec.items() if k != "gym_id"})
    # when the domain moves on to v1, the record is stale (without any simulator being asked)
    from gsd_bench import domains

    monkeypatch.setitem(domains.GYM_IDS, "pointmaze", ("gsd_bench/PointMaze-v1", 25))
    check = sw.check_stale(job, rec)
    assert check.stale and "PointMaze-v0" in check.reason and "PointMaze-v1" in check.reason
    assert not sw.is_finished(job, tmp_path)
    # and a table leaves it out, saying why
    from gsd_bench.records import read_records
    from gsd_bench.staleness import drop_stale

    warnings: list[str] = []
    assert drop_stale(read_records(tmp_path), warn=warnings.append) == []
    assert any("and the domain is now gsd_bench/PointMaze-v1" in w for w in warnings)
