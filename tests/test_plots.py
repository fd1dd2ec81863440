"""``gsd-bench plot``: every figure renders a real, non-blank PNG; latent maps measure what they draw."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gsd_bench import plots
from gsd_bench.cli import main
from gsd_bench.records import load_paper
from gsd_bench.runner import ConfigError, JobSpec, run

# A latent method for the latent figures without the real GSD: latent z behaves as the PointMaze
# expert with ω = tanh(z₀), except that it stands still (task failed) where z₁ > 2.
TOYS = textwrap.dedent('''
    import json
    from pathlib import Path

    import numpy as np

    from gsd_bench.domains.pointmaze import PointMazeExpert
    from gsd_bench.io import atomic_write_json


    class _Latents:
        def __init__(self, z):
            self.expert = PointMazeExpert(np.tanh(z[:, 0]))
            self.still = z[:, 1] > 2.0

        def reset(self):
            self.expert.reset()

        def act(self, obs):
            a = self.expert.act(obs)
            a[self.still] = 0.0
            return a


    class LatentToy:
        latent_dim = 2

        def fit(self, task, demos, *, budget, seed):
            self.fitted_on = task.split

        def behaviors(self, n, *, seed):
            return self.behaviors_for_latents(np.random.default_rng(seed).standard_normal((n, 2)))

        def behaviors_for_latents(self, z):
            return _Latents(np.asarray(z, dtype=np.float64))

        def save(self, directory):
            atomic_write_json(Path(directory) / "toy.json", {"fitted_on": self.fitted_on})

        def load(self, directory, task):
            self.fitted_on = json.loads((Path(directory) / "toy.json").read_text())["fitted_on"]


    class NoLatents(LatentToy):
        behaviors_for_latents = None

        def behaviors(self, n, *, seed):
            return PointMazeExpert(np.zeros(n))
''')
TOY_MODULE = "gsd_plot_toys"


@pytest.fixture(scope="module")
def toy_checkpoints(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plot_toys")
    (folder / f"{TOY_MODULE}.py").write_text(TOYS)
    sys.path.insert(0, str(folder))
    out = folder / "results"
    ckpts = {}
    for cls in ("LatentToy", "NoLatents"):
        job = JobSpec(method=f"{TOY_MODULE}:{cls}", domain="pointmaze", split="interpolation", seed=0, budget="smoke")
        run(job, out, progress=False)
        ckpts[cls] = job.checkpoint_dir(out)
    yield ckpts
    sys.path.remove(str(folder))


def assert_real_png(path: Path, min_kb: float = 10.0) -> None:
    from matplotlib.image import imread

    assert path.exists() and path.stat().st_size > min_kb * 1024, f"{path} is missing or tiny"
    pixels = imread(path)[..., :3]
    assert pixels.std() > 0.05, f"{path} looks blank (pixel std {pixels.std():.3f})"
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50


def make_record(method, seed, *, split="interpolation", domain="halfcheetah", budget="quick", base=0.3, ret=0.8):
    errs = {stat: {str(k): base * (1.5 if stat == "worst" else 1.0) * (1 + 10 / k) + 0.01 * seed
                   for k in (10, 20, 30, 40, 50)} for stat in ("average", "worst")}
    return {"schema_version": 1, "method": method, "domain": domain, "split": split, "seed": seed,
            "budget": budget, "pool_size": 1500, "recovery_error": errs, "train_recovery_error": errs,
            "normalized_return": ret + 0.01 * seed, "extra_metrics": {},
            "desired": {"test": [2, 4], "train": [1, 3, 5]}}


@pytest.fixture
def records():
    recs = []
    for split in ("interpolation", "extrapolation"):
        rows = (("oracle-full", 0.02, 0.95), ("oracle-train", 0.4, 0.95), ("ig", 0.5, 0.6), ("gsd", 0.2, 0.7))
        for m, base, ret in rows:
            recs += [make_record(m, s, split=split, base=base, ret=ret) for s in range(3)]
    return recs


def test_recovery_plot(records, tmp_path):
    path = plots.plot_recovery(records, tmp_path / "recovery.png", paper=load_paper())
    assert_real_png(path)


def test_tradeoff_plot(records, tmp_path):
    path = plots.plot_tradeoff(records, tmp_path / "tradeoff.png", k=30, stat="worst")
    assert_real_png(path)


def test_record_plots_refuse_mixed_tiers(records, tmp_path):
    mixed = records + [make_record("bc", 0, budget="smoke")]
    with pytest.raises(ConfigError, match="several budget tiers"):
        plots.plot_recovery(mixed, tmp_path / "x.png")
    assert_real_png(plots.plot_recovery(mixed, tmp_path / "smoke.png", budget="smoke"), min_kb=5)


def test_latent_grid_measures_the_factor(toy_checkpoints):
    model = plots.load_checkpoint(toy_checkpoints["LatentToy"], method=f"{TOY_MODULE}:LatentToy")
    assert model.method.fitted_on == "interpolation"  # load() ran
    axis, factors, returns = plots.latent_grid(model, extent=3.0, resolution=13)
    still = axis[:, None].repeat(13, axis=1) > 2.0  # maps are indexed [z1, z0]
    assert np.all(returns[still] < 0.5) and np.all(returns[~still] > 0.99)
    expected = np.tanh(axis)[None, :].repeat(13, axis=0)
    assert np.allclose(factors[~still], expected[~still], atol=1e-3)


def test_latent_plot(toy_checkpoints, tmp_path):
    assert_real_png(plots.plot_latent(toy_checkpoints["LatentToy"], tmp_path / "latent.png", resolution=31,
                                      method=f"{TOY_MODULE}:LatentToy"))


def test_latent_coverage_counts_cells_per_interval_and_weighs_them_by_the_prior():
    from gsd_bench.plots.from_checkpoints import latent_coverage

    # Given a 3 × 3 map over factor range [0, 5) (intervals of width 1) with one white cell
    axis = np.array([-1.0, 0.0, 1.0])
    factors = np.array([[0.5, 1.5, 2.5], [4.5, 4.5, 9.0], [0.5, 0.5, 3.999]])  # [z1, z0]
    failed = np.zeros((3, 3), dtype=bool)
    failed[0, 0] = True  # the I1 cell at z = (−1, −1)
    cov = latent_coverage(axis, factors, failed, factor_range=(0.0, 5.0), split="extrapolation")
    # then each interval's grid share counts its successful cells, 9.0 is outside, I5 holds 4.5
    assert cov.roles == ("test", "train", "unused", "train", "test")
    assert np.allclose(cov.grid_share, np.array([2, 1, 1, 1, 2]) / 9)
    assert cov.failed[0] == pytest.approx(1 / 9) and cov.outside[0] == pytest.approx(1 / 9)
    # and the prior share weighs the centre cell (z = 0, factor 4.5 in I5) most
    w = np.exp(-0.5 * (axis[None, :] ** 2 + axis[:, None] ** 2))
    w /= w.sum()
    assert cov.prior_share[4] == pytest.approx(w[1, 0] + w[1, 1])
    assert cov.outside[1] == pytest.approx(w[1, 2]) and cov.failed[1] == pytest.approx(w[0, 0])
    assert sum(cov.grid_share) + cov.failed[0] + cov.outside[0] == pytest.approx(1.0)
    assert sum(cov.prior_share) + cov.failed[1] + cov.outside[1] == pytest.approx(1.0)


def test_latent_plot_via_cli_writes_the_map_and_its_coverage(toy_checkpoints, tmp_path, capsys):
    import json

    from gsd_bench.splits import intervals

    # Given the toy: ω = tanh(z₀) on PointMaze (range [−1, 1]), standing still where z₁ > 2
    assert main(["plot", "latent", "--checkpoint", str(toy_checkpoints["LatentToy"]), "--out", str(tmp_path),
                 "--resolution", "13", "--method", f"{TOY_MODULE}:LatentToy"]) == 0
    (png,) = tmp_path.glob("latent-pointmaze-interpolation-*-seed0.png")
    assert_real_png(png, min_kb=5)
    cov = json.loads(png.with_name(png.stem + ".coverage.json").read_text())
    assert "failed (white)" in capsys.readouterr().out
    # then the white share is the rows above z₁ = 2 (the toy's still behaviours fail on return)
    axis = np.linspace(-3, 3, 13)
    assert cov["failed"][0] == pytest.approx(np.mean(axis > 2.0))
    # and each interval holds the columns whose tanh(z₀) falls in it, over the rows that succeed
    omega = np.tanh(axis)
    for k, (lo, hi) in enumerate(intervals((-1.0, 1.0))):
        cols = np.mean((omega >= lo) & ((omega < hi) if k < 4 else (omega <= hi)))
        assert cov["grid_share"][k] == pytest.approx(cols * np.mean(axis <= 2.0), abs=1.5 / 169)
    assert cov["roles"] == ["train", "test", "train", "test", "train"]
    # and the seeds' summary script reads it back (a file of another kind is refused, exit 2)
    import runpy

    table = runpy.run_path(str(Path(__file__).parents[1] / "scripts" / "latent_coverage_table.py"))["main"]
    capsys.readouterr()
    assert table([str(png.with_name(png.stem + ".coverage.json"))]) == 0
    printed = capsys.readouterr().out
    assert "seeds [0]" in printed and f"white (failed)          {cov['failed'][1]:.3f}" in printed
    (tmp_path / "other.json").write_text("{}")
    assert table([str(tmp_path / "other.json")]) == 2
    assert "not a coverage file" in capsys.readouterr().err


def test_pointmaze_plot_via_cli(toy_checkpoints, tmp_path, capsys):
    ckpt = toy_checkpoints["LatentToy"]
    assert main(["plot", "pointmaze", "--checkpoint", str(ckpt), "--out", str(tmp_path), "--resolution", "25",
                 "--method", f"{TOY_MODULE}:LatentToy"]) == 0
    (png,) = tmp_path.glob("fig2-pointmaze-interpolation-*-seed0.png")
    assert_real_png(png, min_kb=30)


def test_latent_plots_need_a_latent_method(toy_checkpoints, tmp_path, capsys):
    with pytest.raises(ConfigError, match="no behaviors_for_latents"):
        plots.plot_latent(toy_checkpoints["NoLatents"], tmp_path / "x.png", method=f"{TOY_MODULE}:NoLatents")
    assert main(["plot", "latent", "--checkpoint", str(toy_checkpoints["NoLatents"]), "--out", str(tmp_path),
                 "--method", f"{TOY_MODULE}:NoLatents"]) == 2
    assert "latent method" in capsys.readouterr().err
    # a checkpoint naming an unregistered module is not loaded unless the user names it
    assert main(["plot", "latent", "--checkpoint", str(toy_checkpoints["LatentToy"]), "--out", str(tmp_path)]) == 2
    assert "never imported" in capsys.readouterr().err
    assert main(["plot", "latent", "--checkpoint", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "not a checkpoint folder" in capsys.readouterr().err


def test_a_row_orders_of_magnitude_worse_puts_the_panel_on_a_log_axis(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from gsd_bench.plots import _needs_log_axis

    fig, (flat, spread) = plt.subplots(1, 2)
    flat.plot([10, 50], [0.5, 0.4])
    flat.plot([10, 50], [0.3, 0.2])
    spread.plot([10, 50], [0.5, 0.4])
    spread.plot([10, 50], [90.0, 55.0])  # BC on DriveLaneshift
    assert not _needs_log_axis(flat) and flat.get_yscale() == "linear"
    assert _needs_log_axis(spread) and spread.get_yscale() == "log"
    plt.close(fig)


def test_offline_figure_keeps_only_the_named_methods(records, tmp_path):
    offline = records + [make_record("bc-vae", s, base=0.6, ret=0.5) for s in range(3)]
    path = plots.plot_tradeoff(offline, tmp_path / "fig12.png", methods=["gsd", "bc-vae"], title="Fig. 12")
    assert_real_png(path)
    with pytest.raises(ConfigError, match="no records of the methods"):
        plots.plot_tradeoff(records, tmp_path / "none.png", methods=["diffusion"])


def test_reference_curves_come_first_dotted_grey_and_dicts_are_validated(records):
    # given records as dicts (a notebook's): one with a --set option and a broken one
    recs = plots.as_records(records + [make_record("oracle-full", 0, split="interpolation") | {"overrides": {"x": "1"}}])
    # then the declared reference rows lead the legend and are drawn dotted grey, in their order
    methods = plots._methods(recs)
    assert methods[:2] == ["oracle-full", "oracle-train"] and "oracle-full (x=1)" in methods[2:]
    style = plots._colors(methods, plots._reference_ranks(recs), {r.label: r.method for r in recs})
    assert style["oracle-full"] == {"color": "0.2", "linestyle": ":"}
    assert style["oracle-train"] == {"color": "0.55", "linestyle": ":"} and style["gsd"]["linestyle"] == "-"
    with pytest.raises(ValueError, match="normalized_return is not a finite number"):
        plots.plot_tradeoff(records + [make_record("bc", 0) | {"normalized_return": float("nan")}], Path("x.png"))


def test_checkpoint_figure_names_parse_back():
    assert plots.parse_checkpoint_figure("fig2-pointmaze-extrapolation-ig-condist-seed3") == (
        "pointmaze", "pointmaze", "extrapolation", "ig-condist", "3")
    assert plots.parse_checkpoint_figure("latent-halfcheetah-interpolation-gsd-seed0")[0] == "latent"
    assert plots.parse_checkpoint_figure("recovery-quick") is None


def test_a_domain_that_declares_success_is_painted_white_where_the_task_fails(toy_checkpoints):
    import dataclasses

    from gsd_bench.plots.from_checkpoints import _latent_outcomes

    model = plots.load_checkpoint(toy_checkpoints["LatentToy"], method=f"{TOY_MODULE}:LatentToy")
    # Given PointMaze declaring that only behaviours crossing x = 0 above y = 0.2 succeed
    spec = dataclasses.replace(model.spec, succeeded=lambda ro: model.spec.measure_factor(ro) > 0.2)
    axis, factors, returns, success = _latent_outcomes(dataclasses.replace(model, spec=spec), extent=3.0,
                                                       resolution=13, seed=0)
    # then the success map is that test, per behaviour (one episode each here)
    assert success is not None and set(np.unique(success)) <= {0.0, 1.0}
    assert np.array_equal(success == 1.0, factors > 0.2)
    # and without the hook there is none, so the map falls back to the return threshold
    assert _latent_outcomes(model, extent=3.0, resolution=13, seed=0)[3] is None


def test_two_extra_metrics_plot_against_each_other(tmp_path, capsys, monkeypatch):
    # Given records of a domain with success_rate and knn_entropy (TableTennis' pair, Fig. 7 right)
    recs = []
    for m, succ, ent in (("oracle-full", 1.0, -0.6), ("gsd", 0.7, -1.5), ("ig", 0.4, -2.5)):
        for s in range(3):
            r = make_record(m, s, domain="tabletennis")
            r["extra_metrics"] = {"success_rate": succ - 0.02 * s, "knn_entropy": ent + 0.1 * s}
            recs.append(r)
    assert_real_png(plots.plot_metrics(recs, tmp_path / "m.png", x="knn_entropy", y="success_rate"), min_kb=5)
    # and records with success but no entropy (fewer than 2 successful latents) are named, not dropped unsaid
    for s in range(2):
        r = make_record("bc", s, domain="tabletennis")
        r["extra_metrics"] = {"success_rate": 0.0}
        recs.append(r)
    from gsd_bench.plots.from_records import _foot_lines, _missing
    from gsd_bench.records import as_records

    missing = _missing(as_records(recs), "knn_entropy", "success_rate", "quick")
    assert {cell: _foot_lines(by) for cell, by in missing.items()} == {
        ("tabletennis", "interpolation"): ["not shown: bc, 2 seeds without knn entropy"]}
    assert_real_png(plots.plot_metrics(recs, tmp_path / "m2.png", x="knn_entropy", y="success_rate"), min_kb=5)
    # and a point drawn from fewer seeds than its method has says so beside it
    r = make_record("gsd", 3, domain="tabletennis")
    r["extra_metrics"] = {"success_rate": 0.0}
    from gsd_bench.plots import from_records

    drawn = []
    monkeypatch.setattr(from_records, "save", lambda fig, out: drawn.append(fig) or out)
    plots.plot_metrics([*recs, r], tmp_path / "m3.png", x="knn_entropy", y="success_rate")
    monkeypatch.undo()
    texts = [t.get_text() for ax in drawn[0].axes for t in ax.texts]
    assert "gsd (n=3 of 4)" in texts and "ig" in texts
    assert "not shown: bc, 2 seeds without knn entropy\nnot shown: gsd, 1 seed without knn entropy" in texts
    # and a pair no record holds is a clear error
    with pytest.raises(ConfigError, match="no records hold both"):
        plots.plot_metrics(recs, tmp_path / "x.png", x="knn_entropy", y="crash_rate")
    # and the CLI writes the figure from a records folder
    from gsd_bench.io import atomic_write_json

    for r in recs:
        folder = tmp_path / "records" / "tabletennis" / "interpolation" / r["method"]
        atomic_write_json(folder / f"seed{r['seed']}.json", r)
    assert main(["plot", "metrics", "--results", str(tmp_path / "records"), "--out", str(tmp_path / "figs")]) == 0
    assert_real_png(tmp_path / "figs" / "metrics-success_rate-vs-knn_entropy-all.png", min_kb=5)


def test_a_method_keeps_its_colour_across_figures_and_its_variants_differ_by_line_style():
    from gsd_bench.plots.from_records import _colors, method_colour

    one = _colors(["gsd", "ig"], {}, {"gsd": "gsd", "ig": "ig"})
    other = _colors(["bc", "diffusion", "gsd", "gsd (lambda_c=5)"], {},
                    {"bc": "bc", "diffusion": "diffusion", "gsd": "gsd", "gsd (lambda_c=5)": "gsd"})
    assert one["gsd"]["color"] == other["gsd"]["color"] == method_colour("gsd")
    assert other["gsd (lambda_c=5)"]["color"] == other["gsd"]["color"]
    assert other["gsd (lambda_c=5)"]["linestyle"] != other["gsd"]["linestyle"]
    from gsd_bench.plugins import registered

    learners = [m for m in registered() if not m.startswith("oracle")]
    assert len({method_colour(m) for m in learners}) == len(learners)  # no two registered methods share a colour
    assert method_colour("my_pkg:Method") == method_colour("my_pkg:Method")
