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
