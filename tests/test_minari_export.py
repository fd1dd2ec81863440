"""`gsd-bench demos export --format minari`: a bit-identical, self-describing copy of the shipped demos."""

import importlib.metadata
import os
import sys

import numpy as np
import pytest

from gsd_bench import demos
from gsd_bench.cli import main
from gsd_bench.domains import domain_ids, get_domain
from gsd_bench.export import dataset_id
from gsd_bench.splits import SPLITS

minari = pytest.importorskip("minari")


@pytest.fixture(autouse=True)
def _no_home_minari(tmp_path, monkeypatch):
    """Minari would fall back to ~/.minari: point HOME at a scratch folder and check it stays empty."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    yield
    assert not (home / ".minari").exists()


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_every_domain_round_trips_bit_for_bit(tmp_path, monkeypatch, capsys):
    out = tmp_path / "datasets"
    assert main(["demos", "export", "--format", "minari", "--out", str(out)]) == 0
    assert "MINARI_DATASETS_PATH" not in os.environ  # the export restores the environment
    printed = capsys.readouterr().out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    assert sorted(minari.list_local_datasets()) == sorted(dataset_id(d) for d in domain_ids())
    for d in domain_ids():
        assert dataset_id(d) == f"gsd_bench/{d}/demos-v0" and dataset_id(d) in printed
        spec, shipped = get_domain(d), demos.load(d)
        ds = minari.load_dataset(dataset_id(d))
        assert ds.total_episodes == len(shipped.obs) == 25
        assert ds.observation_space.shape == (spec.obs_dim,) and ds.observation_space.dtype == np.float32
        np.testing.assert_array_equal(ds.action_space.low, spec.action_low)
        np.testing.assert_array_equal(ds.action_space.high, spec.action_high)
        meta = ds.storage.metadata
        assert (meta["ref_min_score"], meta["ref_max_score"]) == tuple(float(x) for x in spec.return_range)
        returns = np.array([-3.0, 0.0, 17.5, 400.0])
        np.testing.assert_allclose(minari.get_normalized_score(ds, returns), spec.normalize_return(returns))
        assert meta["gsd_bench_version"] == importlib.metadata.version("gsd-bench")
        assert meta["gym_id"] == spec.gym_id and meta["rewards_recorded"] is False
        assert meta["source_sha256"] == demos.read_manifest(demos.default_demos_dir())["files"][demos.demo_file(d)]["sha256"]
        assert "zeros" in meta["description"]
        episode_meta = list(ds.storage.get_episode_metadata(ds.episode_indices))
        for i, (ep, em) in enumerate(zip(ds.iterate_episodes(), episode_meta, strict=True)):
            assert ep.id == i and em["demo_index"] == i
            assert ep.observations.dtype == shipped.obs.dtype and ep.actions.dtype == shipped.acts.dtype
            np.testing.assert_array_equal(ep.observations, shipped.obs[i])
            np.testing.assert_array_equal(ep.actions, shipped.acts[i])
            T = spec.horizon
            np.testing.assert_array_equal(ep.rewards, np.zeros(T))
            assert not ep.terminations.any() and ep.truncations.tolist() == [False] * (T - 1) + [True]
            assert em["omega_measured"] == shipped.omega_measured[i]  # exact: stored as float64
            assert em["omega_target"] == shipped.omega_target[i]
            assert em["interval"] == shipped.interval[i] and em["interval_name"] == f"I{shipped.interval[i] + 1}"
            for split, (train, held_out) in SPLITS.items():
                role = "train" if shipped.interval[i] in train else "held_out" if shipped.interval[i] in held_out else "unused"
                assert em["split"][split] == role
        # The roles match what DemoSet.split hands a method as train and validation demos.
        for split in SPLITS:
            for role, trajs in zip(("train", "held_out"), shipped.split(split), strict=True):
                picked = [i for i, em in enumerate(episode_meta) if em["split"][split] == role]
                assert len(picked) == len(trajs)
                for i, traj in zip(picked, trajs, strict=True):
                    np.testing.assert_array_equal(traj.obs, shipped.obs[i])
        assert [em["split"]["extrapolation"] for em in episode_meta].count("unused") == 5  # I3


def test_export_refuses_to_overwrite(tmp_path, monkeypatch, capsys):
    out = tmp_path / "datasets"
    assert main(["demos", "export", "--domain", "pointmaze", "--out", str(out)]) == 0
    before = _files(out)
    capsys.readouterr()
    assert main(["demos", "export", "--domain", "pointmaze", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(out / "gsd_bench/pointmaze/demos-v0") in err and "delete it or choose another --out" in err
    # All domains: refused up front, so none of the others is written either.
    assert main(["demos", "export", "--out", str(out)]) == 2
    assert _files(out) == before
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    ds = minari.load_dataset("gsd_bench/pointmaze/demos-v0")
    np.testing.assert_array_equal(ds[0].observations, demos.load("pointmaze").obs[0])


def test_missing_minari_is_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "minari", None)  # `import minari` now raises ImportError
    assert main(["demos", "export", "--out", str(tmp_path / "datasets")]) == 2
    assert "install it with pip install 'gsd-bench[minari]'" in capsys.readouterr().err
    assert not (tmp_path / "datasets").exists()
