"""Fuzzing the boundary: bad options and damaged files give exit 2 (or a clean run), never a
traceback, and never change the results folder.

The default run keeps a small deterministic subset (``derandomize=True``, 12 examples per test);
``GSD_BENCH_FUZZ_EXAMPLES=500 pytest tests/test_fuzz.py`` runs a long randomised one.
"""

import json
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gsd_bench.cli import main

SHIPPED_DEMOS = Path(__file__).resolve().parents[1] / "demos"
_LONG = int(os.environ.get("GSD_BENCH_FUZZ_EXAMPLES", "0"))
FAST = settings(max_examples=_LONG or 12, deadline=None, derandomize=not _LONG,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()} \
        if folder.exists() else {}


def run_cli(argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse refusals
        code = exc.code
    return code, capsys.readouterr().err


BAD_NUMBERS = st.sampled_from(["nan", "NaN", "-nan", "inf", "-Infinity", "1e400", "-1", "0", "-0.0", "1e30",
                               "99999999999999999999", "", " ", "abc", "1,2", "[1]", "{}", "true", "0x10", "1_0"])
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)


def check_refusal(code, err, out, before):
    assert "Traceback" not in err, err
    assert code in (0, 2), (code, err)
    if code == 2:
        assert err.strip(), "a refusal must say why"
        assert snapshot(out) == before, "a refused run must not change the results folder"


@FAST
@given(key=st.sampled_from(["hidden", "lr", "batch_size", "grad_steps", "eval_every", "latent_dim", "kl_weight",
                            "denoising_steps", "bins", "no_such_key"]),
       value=st.one_of(BAD_NUMBERS, TEXT))
def test_bad_set_values_for_an_offline_method(tmp_path_factory, capsys, key, value):
    out = tmp_path_factory.mktemp("out")
    before = snapshot(out)
    method = {"latent_dim": "bc-vae", "kl_weight": "bc-vae", "denoising_steps": "diffusion", "bins": "bet"}.get(key, "bet")
    # a tiny budget so that values which are valid train in a second
    extra = [] if key == "grad_steps" else ["--set", "grad_steps=3"]
    code, err = run_cli(["evaluate", "--method", method, "--budget", "smoke", "--out", str(out), "--no-progress",
                         *extra, "--set", f"{key}={value}"], capsys)
    check_refusal(code, err, out, before)
    if code == 2:
        assert key in err or "seed" in err


@FAST
@given(seed=st.one_of(st.integers(max_value=-1), st.integers(min_value=2**31), st.text(max_size=6)))
def test_bad_seeds_are_refused(tmp_path_factory, capsys, seed):
    out = tmp_path_factory.mktemp("out")
    code, err = run_cli(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(out), f"--seed={seed}"], capsys)
    assert code == 2 and "Traceback" not in err and "seed" in err
    assert snapshot(out) == {}


@FAST
@given(seeds=st.sampled_from(["-1", "5-2", "0-99999999999", "a-b", ",", "1.5", "0-4x", "3--4", "2147483648"]))
def test_bad_sweep_seed_lists_are_refused(tmp_path_factory, capsys, seeds):
    out = tmp_path_factory.mktemp("out")
    code, err = run_cli(["sweep", "--methods", "bc", f"--seeds={seeds}", "--out", str(out), "--dry-run"], capsys)
    assert code == 2 and "Traceback" not in err and "--seeds" in err


def _damage(path: Path, how: str, where: float) -> None:
    data = path.read_bytes()
    at = int(where * max(len(data) - 1, 0))
    if how == "truncate":
        path.write_bytes(data[:at])
    elif how == "flip":
        path.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1:] if data else b"\xff")
    elif how == "garbage":
        path.write_bytes(bytes((i * 37 + 11) % 256 for i in range(len(data) or 16)))
    elif how == "empty":
        path.write_bytes(b"")
    else:  # valid JSON of the wrong shape
        path.write_text(json.dumps([1, 2, 3]))


DAMAGE = st.sampled_from(["truncate", "flip", "garbage", "empty", "wrong-json"])


@pytest.fixture(scope="module")
def bc_checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("trained")
    assert main(["evaluate", "--method", "bet", "--budget", "smoke", "--out", str(out), "--no-progress",
                 "--set", "grad_steps=5"]) == 0
    return out / "pointmaze/extrapolation/bet/seed0.ckpt"


@FAST
@given(name=st.sampled_from(["model.safetensors", "config.json", "job.json"]), how=DAMAGE,
       where=st.floats(0, 1))
def test_damaged_checkpoints_are_refused_or_rescored_never_a_traceback(tmp_path_factory, capsys, bc_checkpoint,
                                                                        name, how, where):
    work = tmp_path_factory.mktemp("ckpt")
    ckpt = work / "seed0.ckpt"
    shutil.copytree(bc_checkpoint, ckpt)
    _damage(ckpt / name, how, where)
    out = work / "out"
    code, err = run_cli(["evaluate", "--checkpoint", str(ckpt), "--out", str(out)], capsys)
    check_refusal(code, err, out, {})
    if code == 2:
        assert str(ckpt) in err
    # (a flipped byte inside a weight is a valid, different model: it re-scores with exit 0)


@FAST
@given(target=st.sampled_from(["pointmaze/demos.npz", "manifest.json"]), how=DAMAGE, where=st.floats(0, 1))
def test_damaged_demos_and_manifests_are_refused_naming_the_file(tmp_path_factory, capsys, monkeypatch,
                                                                  target, how, where):
    work = tmp_path_factory.mktemp("demos")
    copy = work / "demos"
    shutil.copytree(SHIPPED_DEMOS, copy)
    _damage(copy / target, how, where)
    out = work / "out"
    with monkeypatch.context() as m:  # examples share the fixture: undo the variable after each one
        m.setenv("GSD_BENCH_DEMOS", str(copy))
        code, err = run_cli(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(out),
                             "--no-progress"], capsys)
    assert code == 2, err
    assert "Traceback" not in err and (target.split("/")[-1] in err)
    assert snapshot(out) == {}


@FAST
@given(how=DAMAGE, where=st.floats(0, 1))
def test_damaged_records_are_listed_and_skipped_by_the_leaderboard(tmp_path_factory, capsys, how, where):
    root = Path(__file__).resolve().parents[1] / "leaderboards" / "records" / "pointmaze" / "extrapolation"
    work = tmp_path_factory.mktemp("records")
    recs = work / "records" / "pointmaze" / "extrapolation"
    for m in ("bc", "gsd"):
        (recs / m).mkdir(parents=True)
        shutil.copy(root / m / "seed0.json", recs / m / "seed0.json")
    _damage(recs / "gsd" / "seed0.json", how, where)
    before = snapshot(work / "records")
    code, err = run_cli(["leaderboard", "--results", str(work / "records"), "--out", str(work / "lb")], capsys)
    assert "Traceback" not in err and code in (0, 2), err
    assert snapshot(work / "records") == before


ONLINE_KEYS = ["hidden", "dec_hidden", "latent_dim", "lambda_c", "lambda_i", "gp_weight", "policy_lr", "dec_lr",
               "update_interval", "minibatch_size", "gamma", "clip", "bc_weight", "lambda_init", "no_such_key"]


@FAST
@given(method=st.sampled_from(["gsd", "ig", "ig-condist", "bc"]), key=st.sampled_from(ONLINE_KEYS),
       value=st.one_of(BAD_NUMBERS, TEXT))
def test_the_validation_layer_refuses_or_accepts_only_sane_values(method, key, value):
    # every --set value is parsed into a typed, range-checked config before any work: a refusal is
    # a ConfigError naming the option; an accepted value leaves a config of finite, sane numbers
    import math

    from gsd_bench.plugins import make_method
    from gsd_bench.runner import ConfigError, apply_overrides

    m = make_method(method)
    try:
        apply_overrides(m, method, {key: value})
    except ConfigError as exc:
        assert key in str(exc)
        return
    cfg = m.config()
    for k, v in cfg.items():
        for x in (v if isinstance(v, (tuple, list)) else (v,)):
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                assert math.isfinite(x), (k, v)
    widths = cfg.get("hidden", ())
    assert all(1 <= w <= 4096 for w in (widths if isinstance(widths, (tuple, list)) else (widths,)))


@FAST
@given(option=st.sampled_from(["--workers", "--retries", "--timeout", "--cpus-per-job", "--gpus-per-job"]),
       value=st.one_of(BAD_NUMBERS.filter(lambda v: v not in ("0", "1e30", "-0.0", "99999999999999999999", "1_0")), st.integers(max_value=-1).map(str)))
def test_bad_sweep_options_are_refused_before_any_job(tmp_path_factory, capsys, option, value):
    out = tmp_path_factory.mktemp("out")
    code, err = run_cli(["sweep", "--methods", "bc", "--budget", "smoke", "--seeds", "0", f"{option}={value}",
                         "--out", str(out), "--no-progress"], capsys)
    assert code == 2 and "Traceback" not in err and option in err, (code, err)
    assert snapshot(out) == {}


@pytest.mark.parametrize("case", ["wrong_obs_dim", "nan", "zero_rows", "wrong_horizon"])
def test_demos_with_a_valid_checksum_but_wrong_content_are_refused(tmp_path, capsys, monkeypatch, case):
    import numpy as np

    from gsd_bench import demos
    from gsd_bench.io import atomic_write_bytes, load_npz, npz_bytes

    copy = tmp_path / "demos"
    shutil.copytree(SHIPPED_DEMOS, copy)
    arrays = load_npz(copy / "pointmaze/demos.npz")
    if case == "wrong_obs_dim":
        arrays["obs"] = arrays["obs"][:, :, :1]
    elif case == "nan":
        arrays["obs"] = arrays["obs"].copy()
        arrays["obs"][0, 0, 0] = np.nan
    elif case == "zero_rows":
        arrays = {k: v[:0] for k, v in arrays.items()}
    else:
        arrays["obs"], arrays["acts"] = arrays["obs"][:, :10], arrays["acts"][:, :9]
    atomic_write_bytes(copy / "pointmaze/demos.npz", npz_bytes(arrays))
    demos.register_file(copy, "pointmaze/demos.npz")  # the checksum matches: only the content is wrong
    monkeypatch.setenv("GSD_BENCH_DEMOS", str(copy))
    out = tmp_path / "out"
    code, err = run_cli(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(out), "--no-progress"], capsys)
    assert code == 2 and "demos.npz" in err and "Traceback" not in err
    assert snapshot(out) == {}


def test_a_full_disk_is_exit_2_and_leaves_no_record(tmp_path, capsys, monkeypatch):
    import errno

    from gsd_bench import runner

    def full(path, obj, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(runner, "atomic_write_json", full)
    out = tmp_path / "out"
    code, err = run_cli(["evaluate", "--method", "oracle-full", "--budget", "smoke", "--out", str(out)], capsys)
    assert code == 2 and "No space left on device" in err and "Traceback" not in err
    assert not list(out.rglob("*.json"))


def test_a_tensorboard_path_that_is_a_file_is_refused_before_any_work(tmp_path, capsys):
    f = tmp_path / "tb"
    f.write_text("x")
    code, err = run_cli(["evaluate", "--method", "gsd", "--budget", "smoke", "--out", str(tmp_path / "out"),
                         "--tensorboard", str(f)], capsys)
    assert code == 2 and "is a file" in err
    assert not (tmp_path / "out").exists() and f.read_text() == "x"


def test_resume_with_another_config_is_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["evaluate", "--method", "gsd", "--budget", "smoke", "--out", str(out), "--no-progress",
                 "--set", "checkpoint_every=1"]) == 0
    capsys.readouterr()
    (out / "pointmaze" / "extrapolation" / "gsd" / "seed0.json").unlink()  # as a run killed before its record
    code, err = run_cli(["evaluate", "--method", "gsd", "--budget", "smoke", "--out", str(out), "--no-progress",
                         "--resume", "--set", "checkpoint_every=1", "--set", "lambda_c=2.0"], capsys)
    assert code == 2 and "different config" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def trained_ig(tmp_path_factory):
    out = tmp_path_factory.mktemp("ig")
    assert main([*_IG_ARGV, "--out", str(out)]) == 0
    return out


_IG_ARGV = ["evaluate", "--method", "ig", "--budget", "smoke", "--no-progress", "--set", "checkpoint_every=1"]


@FAST
@given(how=DAMAGE, where=st.floats(0, 1))
def test_damaged_train_states_are_refused_on_resume(tmp_path_factory, capsys, trained_ig, how, where):
    out = tmp_path_factory.mktemp("resume") / "out"
    shutil.copytree(trained_ig, out)
    _damage(out / "pointmaze/extrapolation/ig/seed0.ckpt/train_state.pt", how, where)
    record = out / "pointmaze/extrapolation/ig/seed0.json"
    before = record.read_bytes()
    code, err = run_cli([*_IG_ARGV, "--out", str(out), "--resume"], capsys)
    assert "Traceback" not in err and code in (0, 2), (code, err)
    if code == 2:
        assert "train_state.pt" in err and record.read_bytes() == before
