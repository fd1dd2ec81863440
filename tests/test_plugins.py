"""A third-party method registered through a real entry point (dist-info on sys.path)."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gsd_bench.cli import main
from gsd_bench.plugins import PluginError, load_method_class, registered

PLUGIN = textwrap.dedent(
    """
    import numpy as np

    class _Straight:
        def __init__(self, n):
            self.n = n
        def reset(self):
            pass
        def act(self, obs):
            return np.tile([1.0, 0.0], (self.n, 1))

    class StraightLine:
        '''Drives straight to the goal: a minimal third-party method.'''
        def fit(self, task, demos, *, budget, seed):
            assert task.obs_dim == 2 and len(demos) > 0 and demos[0].obs.shape[1] == 2
        def behaviors(self, n, *, seed):
            return _Straight(n)
    """
)


def _install_fake_dist(root: Path, name: str = "toy-plugin") -> None:
    (root / "toy_plugin.py").write_text(PLUGIN)
    info = root / "toy_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[gsd_bench.methods]\nstraight = toy_plugin:StraightLine\n")
    (info / "top_level.txt").write_text("toy_plugin\n")


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    _install_fake_dist(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("toy_plugin", None)


def test_entry_point_plugin_is_listed_and_runs(plugin_path, tmp_path, capsys):
    assert "straight" in registered()
    assert main(["list"]) == 0
    assert "straight" in capsys.readouterr().out
    out = tmp_path / "out"
    assert main(["evaluate", "--method", "straight", "--budget", "smoke", "--out", str(out)]) == 0
    rec = json.loads((out / "pointmaze/extrapolation/straight/seed0.json").read_text())
    # Straight along y = 0: factor 0 for every behaviour -> error 0.8 at both test midpoints;
    # 25 steps of 0.2 overshoot the goal to x = 3, one unit away: normalised return 1 − 1/4.
    assert rec["recovery_error"]["average"]["50"] == pytest.approx(0.8, abs=1e-6)
    assert rec["normalized_return"] == pytest.approx(0.75)


def test_a_plugin_record_names_its_source_and_goes_stale_when_it_changes(plugin_path, tmp_path):
    from gsd_bench.runner import JobSpec, run
    from gsd_bench.staleness import check_stale

    job = JobSpec(method="straight", budget="smoke")
    rec = run(job, tmp_path / "out", progress=False)
    source = rec["method_source"]
    assert source["distribution"] == "toy-plugin" and source["version"] == "0.1"
    assert source["module"] == "toy_plugin" and len(source["sha256"]) == 64
    assert not check_stale(job, rec).stale
    (plugin_path / "toy_plugin.py").write_text(PLUGIN + "\n# a changed plug-in\n")
    check = check_stale(job, rec)
    assert check.stale and "source changed" in check.reason  # a sweep re-runs it, a leaderboard leaves it out
    builtin = run(JobSpec(method="oracle-full", budget="smoke"), tmp_path / "out", progress=False)
    assert "method_source" not in builtin  # the project's commit covers its own methods


def test_module_colon_class_without_installing(plugin_path, tmp_path):
    assert load_method_class("toy_plugin:StraightLine").__name__ == "StraightLine"


def test_plugin_in_a_fresh_process(plugin_path):
    env = {"PYTHONPATH": str(plugin_path)}
    import os

    env = {**os.environ, **env}
    res = subprocess.run([sys.executable, "-m", "gsd_bench.cli", "list"], capture_output=True, text=True, env=env)
    assert res.returncode == 0 and "toy_plugin:StraightLine" in res.stdout


def test_not_a_method(tmp_path, monkeypatch):
    (tmp_path / "notmethod.py").write_text("class X:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PluginError, match="has no fit"):
        load_method_class("notmethod:X")
