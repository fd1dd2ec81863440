"""The command line as a user drives it: evaluate, records, bad input."""

import json
import os
import shutil
import sys
import textwrap

import numpy as np
import pytest

from gsd_bench import demos
from gsd_bench.cli import main
from gsd_bench.splits import intervals

RECORD_KEYS = {"method", "domain", "split", "seed", "budget", "pool_size", "recovery_error",
               "train_recovery_error", "normalized_return", "env_steps", "wall_time_s", "config",
               "versions", "git_commit", "command"}


def _record(out, method, split="extrapolation", seed=0):
    return json.loads((out / "pointmaze" / split / method / f"seed{seed}.json").read_text())


def test_evaluate_bc_writes_a_complete_record(tmp_path, capsys):
    assert main(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(tmp_path), "--no-progress"]) == 0
    rec = _record(tmp_path, "bc")
    assert RECORD_KEYS <= set(rec)
    assert set(rec["recovery_error"]) == {"average", "worst"}
    assert list(rec["recovery_error"]["average"]) == ["10", "20", "30", "40", "50"]
    assert rec["pool_size"] == 100 and rec["budget"] == "smoke"
    # the kind of CPU it ran on: bit-for-bit repeatability holds only within one kind
    assert set(rec["host"]["cpu"]) == {"vendor", "model", "isa", "torch_capability"} and rec["host"]["cpu"]["torch_capability"]
    assert "recovery error" in capsys.readouterr().out
    # A learned model is checkpointed and can be re-scored without retraining to the same numbers.
    ckpt = tmp_path / "pointmaze/extrapolation/bc/seed0.ckpt"
    out2 = tmp_path / "rescored"
    assert main(["evaluate", "--checkpoint", str(ckpt), "--out", str(out2)]) == 0
    again = json.loads((out2 / "pointmaze/extrapolation/bc/seed0.rescore.json").read_text())
    assert again["recovery_error"] == rec["recovery_error"] and again["rescore_of"] == str(ckpt)
    # Re-scoring into the folder it came from keeps the training record (and its provenance) as it was.
    before = (tmp_path / "pointmaze/extrapolation/bc/seed0.json").read_bytes()
    assert main(["evaluate", "--checkpoint", str(ckpt), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "pointmaze/extrapolation/bc/seed0.json").read_bytes() == before
    assert (tmp_path / "pointmaze/extrapolation/bc/seed0.rescore.json").exists()
    # and a --method that is not the checkpoint's is refused
    assert main(["evaluate", "--checkpoint", str(ckpt), "--method", "gsd", "--out", str(out2)]) == 2
    assert "conflicts with the checkpoint" in capsys.readouterr().err


def test_a_record_credits_the_commit_that_trained_it_not_one_made_during_the_run(tmp_path, monkeypatch):
    from gsd_bench import population, runner

    # Given a source tree committed to while a run trains (git_commit reads "trained" first, then "later")
    reads = iter(["trained", "later"] * 4)
    monkeypatch.setattr(runner, "git_commit", lambda: next(reads))
    monkeypatch.setattr(population, "git_commit", runner.git_commit)
    assert main(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(tmp_path), "--no-progress"]) == 0
    # then the record names the commit its training started from, and says the source moved on
    rec = _record(tmp_path, "bc")
    assert rec["git_commit"] == "trained" and rec["git_commit_at_end"] == "later"
    # and a population's members likewise (the commit read before the population's fit)
    monkeypatch.setattr(population, "git_commit", lambda: "trained")
    monkeypatch.setattr(runner, "git_commit", lambda: "later")
    (member,) = population.run_population([runner.JobSpec(method="gsd", domain="pointmaze", split="interpolation",
                                                           seed=0, budget="smoke")], tmp_path / "pop")
    assert member["git_commit"] == "trained" and member["git_commit_at_end"] == "later"
    # and a run whose source did not move says nothing more
    monkeypatch.setattr(runner, "git_commit", lambda: "same")
    assert main(["evaluate", "--method", "bc", "--seed", "1", "--budget", "smoke", "--out", str(tmp_path),
                 "--no-progress"]) == 0
    rec = _record(tmp_path, "bc", seed=1)
    assert rec["git_commit"] == "same" and "git_commit_at_end" not in rec


def test_replace_record_rescores_into_the_training_record_and_keeps_the_old_values(tmp_path, capsys, monkeypatch):
    assert main(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(tmp_path), "--no-progress"]) == 0
    path = tmp_path / "pointmaze/extrapolation/bc/seed0.json"
    ckpt = tmp_path / "pointmaze/extrapolation/bc/seed0.ckpt"
    rec = json.loads(path.read_text())
    # given a metric whose definition changed since the record was made (here: one extra key)
    from gsd_bench import runner

    real = runner.evaluate_pool

    def changed_metric(*a, **kw):
        result = real(*a, **kw)
        result.metrics["extra_metrics"] = {**result.metrics["extra_metrics"], "new_metric": 1.0}
        return result

    monkeypatch.setattr(runner, "evaluate_pool", changed_metric)
    # when the checkpoint is re-scored into its record
    assert main(["evaluate", "--checkpoint", str(ckpt), "--replace-record"]) == 0
    assert "replaced extra_metrics in" in capsys.readouterr().out
    new = json.loads(path.read_text())
    # then only the evaluation changed, training provenance stays, and the old value is kept
    assert new["extra_metrics"] == {**rec["extra_metrics"], "new_metric": 1.0}
    assert new["recovery_error"] == rec["recovery_error"]  # the same model scored again: the same numbers
    for key in ("job_key", "config", "command", "git_commit", "fit_time_s", "env_steps", "finished_at"):
        assert new.get(key) == rec.get(key), key
    assert new["rescored"]["previous"] == {"extra_metrics": rec["extra_metrics"]}
    assert new["rescored"]["command"][:3] == ["gsd-bench", "evaluate", "--checkpoint"]
    assert not (tmp_path / "pointmaze/extrapolation/bc/seed0.rescore.json").exists()
    # and a record of another job beside the checkpoint is refused, untouched (exit 2)
    other = dict(new, job_key="someone-else")
    path.write_text(json.dumps(other))
    before = path.read_bytes()
    assert main(["evaluate", "--checkpoint", str(ckpt), "--replace-record"]) == 2
    assert "record of another job" in capsys.readouterr().err and path.read_bytes() == before
    # and without a checkpoint the flag is a usage error
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--method", "bc", "--replace-record"])
    assert exit_.value.code == 2


def test_bc_same_seed_same_numbers(tmp_path):
    for out in ("a", "b"):
        main(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(tmp_path / out), "--no-progress"])
    assert _record(tmp_path / "a", "bc")["recovery_error"] == _record(tmp_path / "b", "bc")["recovery_error"]


@pytest.mark.parametrize("split", ["interpolation", "extrapolation"])
def test_oracle_figures(tmp_path, split):
    for m in ("oracle-full", "oracle-train"):
        assert main(["evaluate", "--method", m, "--split", split, "--budget", "paper", "--out", str(tmp_path)]) == 0
    full, train = _record(tmp_path, "oracle-full", split), _record(tmp_path, "oracle-train", split)
    assert full["pool_size"] == 1500
    # oracle-full: near zero (1500 uniform samples over Ω = [−1, 1], K = 50 -> ~ 2 / 50 / 2).
    assert full["recovery_error"]["average"]["50"] < 0.04
    # oracle-train: about the distance from each test midpoint to the nearest train interval.
    iv = intervals((-1.0, 1.0))
    width = iv[0, 1] - iv[0, 0]
    assert train["recovery_error"]["average"]["50"] == pytest.approx(width / 2, abs=0.03)
    assert train["recovery_error"]["worst"]["50"] == pytest.approx(width / 2, abs=0.04)
    assert train["train_recovery_error"]["average"]["50"] < 0.04
    assert full["normalized_return"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["evaluate", "--method", "nope", "--budget", "smoke"], "valid methods: bc"),
        (["evaluate", "--method", "bc", "--domain", "nope"], "invalid choice: 'nope'"),
        (["evaluate", "--method", "bc", "--split", "sideways"], "invalid choice: 'sideways'"),
        (["evaluate", "--method", "bc", "--budget", "huge"], "invalid choice: 'huge'"),
        (["evaluate", "--method", "bc", "--set", "nokey", "--budget", "smoke"], "key=value"),
        (["evaluate", "--method", "bc", "--set", "wings=2", "--budget", "smoke"], "valid keys: hidden"),
        (["evaluate", "--method", "oracle-full", "--set", "a=1"], "takes no --set options"),
        (["evaluate", "--method", "nomodule.x:Y", "--budget", "smoke"], "cannot import"),
    ],
)
def test_bad_input_exits_2_with_choices(tmp_path, capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        code = main([*argv, "--out", str(tmp_path)])
        raise SystemExit(code)
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err
    assert not any(tmp_path.rglob("*.json"))


def test_bad_demo_file_exits_2_naming_it(tmp_path, capsys, monkeypatch):
    d = tmp_path / "demos"
    shutil.copytree(demos.default_demos_dir(), d)
    p = d / "pointmaze/demos.npz"
    p.write_bytes(p.read_bytes()[:-10])
    monkeypatch.setenv("GSD_BENCH_DEMOS", str(d))
    out = tmp_path / "out"
    assert main(["evaluate", "--method", "bc", "--budget", "smoke", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and "gsd-bench generate-demos --domain pointmaze" in err
    assert not out.exists() or not any(out.rglob("*.json"))


def test_out_that_is_a_file_is_a_clear_error(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("not a folder")
    assert main(["evaluate", "--method", "oracle-full", "--budget", "smoke", "--out", str(f)]) == 2
    assert "cannot write results" in capsys.readouterr().err
    assert f.read_text() == "not a folder"
    assert main(["evaluate", "--method", "oracle-full", "--budget", "smoke", "--out", str(f / "sub")]) == 2
    assert "choose another --out" in capsys.readouterr().err


BAD_PLUGIN = textwrap.dedent(
    """
    import numpy as np

    class _B:
        def __init__(self, n, kind):
            self.n, self.kind = n, kind
        def reset(self):
            pass
        def act(self, obs):
            if self.kind == "shape":
                return np.zeros((self.n, 3))
            return np.full((self.n, 2), np.nan)

    class WrongShape:
        def fit(self, task, demos, *, budget, seed):
            pass
        def behaviors(self, n, *, seed):
            return _B(n, "shape")

    class NaNActions(WrongShape):
        def behaviors(self, n, *, seed):
            return _B(n, "nan")

    class ExitsInFit(WrongShape):
        def fit(self, task, demos, *, budget, seed):
            raise SystemExit(0)

    class NoBehaviors(WrongShape):
        def behaviors(self, n, *, seed):
            return None

    class NaNConfig(WrongShape):
        def behaviors(self, n, *, seed):
            return _B(n, "ok")
        def config(self):
            return {"lr": float("nan")}
    """
)


@pytest.mark.parametrize("cls, needle", [("ExitsInFit", "called sys.exit(0) during fit()"),
                                         ("NaNConfig", "non-finite number")])
def test_a_plugin_that_exits_or_reports_nan_fails_loudly_with_no_record(tmp_path, monkeypatch, capsys, cls, needle):
    (tmp_path / "badplug.py").write_text(BAD_PLUGIN.replace('return np.full((self.n, 2), np.nan)',
                                                            'return np.zeros((self.n, 2)) if self.kind == "ok" '
                                                            'else np.full((self.n, 2), np.nan)'))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("GSD_BENCH_LOG_DIR", str(tmp_path / "logs"))
    out = tmp_path / "out"
    assert main(["evaluate", "--method", f"badplug:{cls}", "--budget", "smoke", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not any(out.rglob("*.json"))
    # --debug shows the traceback too, as the crash log holds it
    monkeypatch.delenv("GSD_BENCH_DEBUG", raising=False)
    assert main(["--debug", "evaluate", "--method", f"badplug:{cls}", "--budget", "smoke", "--out", str(out)]) == 1
    assert "Traceback" in capsys.readouterr().err
    os.environ.pop("GSD_BENCH_DEBUG", None)  # set by main itself, not through monkeypatch
    sys.modules.pop("badplug", None)


@pytest.mark.parametrize("cls, needle", [("WrongShape", "shape (100, 3), expected (100, 2)"), ("NaNActions", "NaN"),
                                         ("NoBehaviors", "has no act(obs) and reset()")])
def test_bad_plugin_actions(tmp_path, monkeypatch, capsys, cls, needle):
    (tmp_path / "badplug.py").write_text(BAD_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    assert main(["evaluate", "--method", f"badplug:{cls}", "--budget", "smoke", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"badplug:{cls}" in err and needle in err
    assert not any(out.rglob("*.json"))
    sys.modules.pop("badplug", None)


def test_list_shows_domains_and_methods(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "pointmaze" in out and "oracle-train" in out and "gsd_bench/PointMaze-v0" in out


def test_generate_demos_check(capsys):
    assert main(["generate-demos", "--domain", "pointmaze", "--check"]) == 0
    assert "ok pointmaze: identical" in capsys.readouterr().out
    assert main(["generate-demos", "--domain", "pointmaze", "--check", "--strict"]) == 0
    assert "bit for bit" in capsys.readouterr().out


def test_generate_demos_strict_without_check_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["generate-demos", "--domain", "pointmaze", "--strict"])
    assert exc.value.code == 2 and "--check --strict" in capsys.readouterr().err


def test_generate_demos_out(tmp_path):
    assert main(["generate-demos", "--domain", "pointmaze", "--out", str(tmp_path)]) == 0
    shipped = demos.load("pointmaze")
    fresh = demos.load("pointmaze", tmp_path)
    np.testing.assert_array_equal(shipped.obs, fresh.obs)


def test_a_subcommand_module_that_fails_to_import_is_an_error_with_its_cause(monkeypatch):
    import sys

    from gsd_bench import cli

    monkeypatch.setattr(cli, "SUBCOMMAND_MODULES", (*cli.SUBCOMMAND_MODULES, "gsd_bench.no_such_module"))
    monkeypatch.delitem(sys.modules, "gsd_bench.no_such_module", raising=False)
    with pytest.raises(RuntimeError, match="gsd_bench.no_such_module failed to import"):
        cli.build_parser()


@pytest.mark.parametrize("damage", ["missing", "truncated", "garbage"])
def test_generate_demos_check_reads_the_shipped_file(tmp_path, damage, capsys):
    from gsd_bench import demos

    shipped = demos.default_demos_dir()
    copy = tmp_path / "demos"
    shutil.copytree(shipped, copy)
    target = copy / "pointmaze" / "demos.npz"
    if damage == "missing":
        target.unlink()
    elif damage == "truncated":
        target.write_bytes(target.read_bytes()[:100])
    else:
        target.write_bytes(b"\0" * target.stat().st_size)  # same size, wrong bytes
    code = main(["generate-demos", "--domain", "pointmaze", "--check", "--out", str(copy)])
    err = capsys.readouterr().err
    assert code == 1 and "MISMATCH" in err and str(target) in err
    assert {"missing": "missing", "truncated": "truncated", "garbage": "checksum"}[damage] in err


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys):
    from gsd_bench import cli

    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), interrupted))
    assert cli.main(["list"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "gsd-bench: interrupted"


def _with_func(parser, func):
    for action in parser._subparsers._group_actions:
        for sub in action.choices.values():
            sub.set_defaults(func=func)
    return parser


def test_an_unexpected_failure_exits_1_with_one_paragraph_and_the_traceback_in_a_log(monkeypatch, capsys, tmp_path):
    from gsd_bench import cli

    def broken(args):
        raise ZeroDivisionError("a bug")

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), broken))
    monkeypatch.setenv("GSD_BENCH_LOG_DIR", str(tmp_path / "logs"))
    assert cli.main(["list"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "ZeroDivisionError: a bug" in err
    (log,) = (tmp_path / "logs").iterdir()
    assert str(log) in err
    text = log.read_text()
    assert "Traceback" in text and "ZeroDivisionError" in text and "broken" in text
