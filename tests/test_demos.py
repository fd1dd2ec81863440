import shutil

import numpy as np
import pytest

from gsd_bench import demos
from gsd_bench.demos import DemoFileError
from gsd_bench.domains import get_domain
from gsd_bench.io import load_npz
from gsd_bench.splits import intervals


def test_shipped_pointmaze_demos_are_bit_reproducible():
    assert demos.check(["pointmaze"]) == []


def _arrays(rng):
    return {"obs": rng.normal(size=(25, 4, 2)).astype(np.float32), "acts": rng.normal(size=(25, 3, 2)).astype(np.float32),
            "omega_target": rng.uniform(0.2, 1.0, 25), "omega_measured": rng.uniform(0.2, 1.0, 25),
            "interval": np.repeat(np.arange(5), 5)}


@pytest.mark.parametrize("change,verdict", [
    ("roundoff", "round-off"),        # last bits of the first actions, later steps and factors
    ("first_action", "different"),    # an expert that acts differently from the first step
    ("factor", "different"),          # a demo whose factor moved by more than a quarter interval
    ("target", "different"),          # another commanded factor: a change of the sampler
    ("first_obs", "different"),       # another reset
    ("dtype", "different"),
    ("missing_key", "different"),
])
def test_compare_tells_round_off_from_a_different_demo_set(change, verdict):
    shipped = _arrays(np.random.default_rng(0))
    fresh = {k: v.copy() for k, v in shipped.items()}
    width = np.diff(get_domain("pointmaze").factor_range)[0] / 5
    if change == "roundoff":
        fresh["acts"] = np.nextafter(fresh["acts"], np.float32(np.inf))
        fresh["obs"][:, 1:] += 1e-3
        fresh["omega_measured"] += 0.2 * width
    elif change == "first_action":
        fresh["acts"][3, 0, 1] += 1e-3
    elif change == "factor":
        fresh["omega_measured"][7] += 0.3 * width
    elif change == "target":
        fresh["omega_target"][0] = np.nextafter(fresh["omega_target"][0], 2.0)
    elif change == "first_obs":
        fresh["obs"][0, 0, 0] += 1e-3
    elif change == "dtype":
        fresh["obs"] = fresh["obs"].astype(np.float64)
    else:
        del fresh["omega_measured"]
    r = demos.compare("pointmaze", shipped, fresh)
    assert r.verdict == verdict, r.detail


def test_generation_is_deterministic(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    demos.write("pointmaze", a)
    demos.write("pointmaze", b)
    assert (a / "pointmaze/demos.npz").read_bytes() == (b / "pointmaze/demos.npz").read_bytes()


def test_demo_set_contents():
    ds = demos.load("pointmaze")
    spec = get_domain("pointmaze")
    assert ds.obs.shape == (25, spec.horizon + 1, spec.obs_dim)
    assert ds.acts.shape == (25, spec.horizon, spec.act_dim)
    np.testing.assert_array_equal(np.bincount(ds.interval), [5] * 5)
    iv = intervals(spec.factor_range)
    assert np.all((ds.omega_measured >= iv[ds.interval, 0]) & (ds.omega_measured <= iv[ds.interval, 1]))
    manifest = demos.read_manifest(demos.default_demos_dir())
    listed = [d["omega_measured"] for d in manifest["domains"]["pointmaze"]["demos"]]
    np.testing.assert_allclose(listed, ds.omega_measured)


def test_split_hands_out_train_intervals_only():
    ds = demos.load("pointmaze")
    train, val = ds.split("extrapolation")
    assert len(train) == 10 and len(val) == 10  # I3 is neither train nor test in extrapolation
    train_set = {tuple(t.obs[12]) for t in train}
    expected = {tuple(ds.obs[i, 12]) for i in np.flatnonzero(np.isin(ds.interval, [1, 3]))}
    assert train_set == expected


@pytest.fixture
def demo_copy(tmp_path):
    dst = tmp_path / "demos"
    shutil.copytree(demos.default_demos_dir(), dst)
    return dst


def test_missing_file(demo_copy):
    (demo_copy / "pointmaze/demos.npz").unlink()
    with pytest.raises(DemoFileError, match="missing.*generate-demos --domain pointmaze"):
        demos.load("pointmaze", demo_copy)


def test_truncated_file(demo_copy):
    p = demo_copy / "pointmaze/demos.npz"
    p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(DemoFileError, match="truncated.*generate-demos --domain pointmaze"):
        demos.load("pointmaze", demo_copy)


def test_checksum_mismatch(demo_copy):
    p = demo_copy / "pointmaze/demos.npz"
    data = bytearray(p.read_bytes())
    data[-30] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(DemoFileError, match="sha256"):
        demos.load("pointmaze", demo_copy)


def test_npz_has_no_pickled_objects():
    arrays = load_npz(demos.default_demos_dir() / "pointmaze/demos.npz")  # allow_pickle=False
    assert all(a.dtype != object for a in arrays.values())
