"""Figures that load a trained model (a ``…/seed<N>.ckpt`` folder) and roll its behaviours out with
the protocol's evaluator: a latent method's latent map (paper Fig. 6) and PointMaze's Fig. 2."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from gsd_bench.plots.style import pyplot, save
from gsd_bench.runner import LoadedModel, load_checkpoint

def _latent_dim(model: LoadedModel) -> int:
    from gsd_bench.runner import ConfigError

    m = model.method
    if not callable(getattr(m, "behaviors_for_latents", None)):
        raise ConfigError(f"method {model.job.method!r} has no behaviors_for_latents(z); latent plots need a "
                          "latent method (latent_dim and behaviors_for_latents, see the method API)")
    dim = int(getattr(m, "latent_dim", 2))
    if dim < 2:
        raise ConfigError(f"method {model.job.method!r} has latent_dim {dim}; latent maps need at least 2")
    return dim


def latent_grid(model: LoadedModel, *, extent: float = 3.0, resolution: int = 51,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Factor and normalised return of the behaviour at each latent of a resolution² grid over
    [−extent, extent]² (latent dims beyond the first two held at 0). Returns (axis, factor, return),
    the maps with shape (resolution, resolution) indexed [z1, z0]."""
    axis, factors, returns, _ = _latent_outcomes(model, extent=extent, resolution=resolution, seed=seed)
    return axis, factors, returns


def _latent_outcomes(model: LoadedModel, *, extent: float, resolution: int, seed: int):
    """``latent_grid``'s maps and the success-fraction map (None when the domain declares no
    ``succeeded``)."""
    from gsd_bench.evaluator import behavior_outcomes

    dim = _latent_dim(model)
    axis = np.linspace(-extent, extent, resolution)
    z0, z1 = np.meshgrid(axis, axis)
    z = np.zeros((resolution * resolution, dim), dtype=np.float32)
    z[:, 0], z[:, 1] = z0.ravel(), z1.ravel()
    behaviors = model.method.behaviors_for_latents(z)
    factors, returns, _, success = behavior_outcomes(model.spec, behaviors, len(z), seed=seed,
                                                     who=f"method {model.job.method!r}")
    shape = (resolution, resolution)
    return axis, factors.reshape(shape), returns.reshape(shape), None if success is None else success.reshape(shape)


COLOR_RADIUS = 2.0
"""Latent radius at full saturation (≈ 86 % of N(0, I) samples in 2-d lie inside it)."""


def latent_colors(z: np.ndarray, radius: float = COLOR_RADIUS) -> np.ndarray:
    """A 2-d colour wheel: hue = angle of (z0, z1), saturation = radius / ``radius`` (clipped)."""
    from matplotlib.colors import hsv_to_rgb

    z = np.asarray(z, dtype=np.float64)
    hue = (np.arctan2(z[:, 1], z[:, 0]) / (2 * np.pi)) % 1.0
    sat = np.clip(np.hypot(z[:, 0], z[:, 1]) / radius, 0.0, 1.0)
    return hsv_to_rgb(np.stack([hue, sat, np.full_like(hue, 0.9)], axis=1))


def _draw_latent_map(fig, ax, model: LoadedModel, axis, factors, returns, min_return: float,
                     success: np.ndarray | None = None) -> None:
    """The latent → factor map; white where the behaviour fails the domain's ``succeeded`` test
    in most of its episodes, or, for a domain without one, where its return is below ``min_return``."""
    plt = pyplot()
    cmap = plt.get_cmap("viridis").with_extremes(bad="white")
    lo, hi = model.spec.factor_range
    failed_mask = _failed(returns, success, min_return)
    shown = np.ma.masked_where(failed_mask, factors)
    ext = (axis[0], axis[-1], axis[0], axis[-1])
    im = ax.imshow(shown, origin="lower", extent=ext, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
    fig.colorbar(im, ax=ax, label=f"factor ω ({model.spec.factor_name})")
    ax.set_xlabel("z₀")
    ax.set_ylabel("z₁")
    why = "the task failed" if success is not None else f"return < {min_return:g}"
    ax.set_title(f"{model.job.method} on {model.job.domain}/{model.job.split} (seed {model.job.seed}): "
                 f"latent → factor; white: {why} ({float(np.mean(failed_mask)):.0%})", fontsize=9)


def _failed(returns: np.ndarray, success: np.ndarray | None, min_return: float) -> np.ndarray:
    """The white cells: most episodes fail the domain's ``succeeded``, or without one, return < ``min_return``."""
    return (success < 0.5) if success is not None else (returns < min_return)


@dataclass(frozen=True)
class LatentCoverage:
    """How a latent map's cells fall over the factor intervals: the paper's reading of Fig. 6
    ("represents all regions well", "ignores the test region"), counted.

    ``grid_share[i]`` is the fraction of the map's cells whose behaviour succeeds with its factor in
    interval I(i+1); ``prior_share[i]`` weighs each cell by the N(0, I) density at its latent, so it
    estimates how often a behaviour drawn from the prior lands there (which drives recovery error).
    ``failed`` is the white share and ``outside`` the successes with a factor outside the domain's
    range; with the five intervals each row sums to 1."""

    intervals: tuple[tuple[float, float], ...]
    roles: tuple[str, ...]  # "train" / "test" / "unused" (I3 in extrapolation), per interval, for the split
    grid_share: tuple[float, ...]
    prior_share: tuple[float, ...]
    failed: tuple[float, float]  # (grid, prior)
    outside: tuple[float, float]

    @classmethod
    def from_dict(cls, d: dict) -> "LatentCoverage":
        """Back from its JSON (``dataclasses.asdict`` written, lists for tuples); ``KeyError`` /
        ``TypeError`` for a file of another kind."""
        return cls(**{f.name: tuple(tuple(v) if isinstance(v, list) else v for v in d[f.name])
                      for f in fields(cls)})

    @property
    def test_balance(self) -> float:
        """The smaller test interval's prior share over the larger one's: 1 = the test regions are
        represented equally, 0 = one is ignored."""
        test = [self.prior_share[k] for k, role in enumerate(self.roles) if role == "test"]
        return min(test) / max(max(test), 1e-12)

    def table(self) -> str:
        rows = [f"{'cells':<24} {'grid':>6} {'prior':>6}"]
        for k, ((lo, hi), role) in enumerate(zip(self.intervals, self.roles, strict=True)):
            label = f"I{k + 1} [{lo:.3g}, {hi:.3g}) {role}"
            rows.append(f"{label:<24} {self.grid_share[k]:>6.3f} {self.prior_share[k]:>6.3f}")
        rows.append(f"{'outside the range':<24} {self.outside[0]:>6.3f} {self.outside[1]:>6.3f}")
        rows.append(f"{'failed (white)':<24} {self.failed[0]:>6.3f} {self.failed[1]:>6.3f}")
        return "\n".join(rows)


def latent_coverage(axis: np.ndarray, factors: np.ndarray, failed: np.ndarray, *,
                    factor_range: tuple[float, float], split: str) -> LatentCoverage:
    """Count a latent map (``latent_grid``'s axis and [z1, z0] maps, and its white cells) over the
    split's five factor intervals; intervals are [lo, hi), the last one closed."""
    from gsd_bench.splits import check_split, intervals

    train, test = check_split(split)
    iv = intervals(factor_range)
    z0, z1 = np.meshgrid(axis, axis)
    prior = np.exp(-0.5 * (z0 ** 2 + z1 ** 2))
    prior = prior / prior.sum()
    ok = ~np.asarray(failed, dtype=bool)
    f = np.asarray(factors, dtype=np.float64)
    grid, weighted = [], []
    for k, (lo, hi) in enumerate(iv):
        inside = ok & (f >= lo) & ((f < hi) if k < len(iv) - 1 else (f <= hi))
        grid.append(float(np.mean(inside)))
        weighted.append(float(prior[inside].sum()))
    out = ok & ((f < iv[0, 0]) | (f > iv[-1, 1]) | ~np.isfinite(f))
    return LatentCoverage(
        intervals=tuple((float(lo), float(hi)) for lo, hi in iv),
        roles=tuple("train" if k in train else "test" if k in test else "unused" for k in range(len(iv))),
        grid_share=tuple(grid), prior_share=tuple(weighted),
        failed=(float(np.mean(~ok)), float(prior[~ok].sum())), outside=(float(np.mean(out)), float(prior[out].sum())))


def plot_latent(checkpoint: Path, out: Path, *, extent: float = 3.0, resolution: int = 51,
                min_return: float = 0.5, seed: int = 0, coverage_out: Path | None = None,
                method: str | None = None) -> Path:
    """Draw the latent map to ``out``; with ``coverage_out``, also write its ``LatentCoverage`` there (JSON)."""
    from gsd_bench.io import atomic_write_json

    model = load_checkpoint(checkpoint, method=method)  # method: a module:Class name the user typed
    axis, factors, returns, success = _latent_outcomes(model, extent=extent, resolution=resolution, seed=seed)
    if coverage_out is not None:
        cov = latent_coverage(axis, factors, _failed(returns, success, min_return),
                              factor_range=model.spec.factor_range, split=model.job.split)
        atomic_write_json(Path(coverage_out), {
            "checkpoint": str(checkpoint), "domain": model.job.domain, "split": model.job.split,
            "method": model.job.method, "seed": model.job.seed, "extent": extent, "resolution": resolution,
            "rollout_seed": seed, "white_test": "succeeded" if success is not None else f"return < {min_return:g}",
            **asdict(cov)}, strict=True)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    _draw_latent_map(fig, ax, model, axis, factors, returns, min_return, success)
    return save(fig, out)


def plot_pointmaze(checkpoint: Path, out: Path, *, n_trajectories: int = 50, extent: float = 3.0,
                   resolution: int = 51, min_return: float = 0.5, seed: int = 0, method: str | None = None) -> Path:
    """Paper Fig. 2 for any latent method trained on PointMaze."""
    from gsd_bench import demos as demos_mod
    from gsd_bench.domains.pointmaze import GOAL, START
    from gsd_bench.rollout import collect
    from gsd_bench.runner import ConfigError
    from gsd_bench.splits import check_split, test_midpoints

    model = load_checkpoint(checkpoint, method=method)  # method: a module:Class name the user typed
    if model.job.domain != "pointmaze":
        raise ConfigError(f"plot pointmaze needs a PointMaze checkpoint; this one is {model.job.domain!r} "
                          "(use `gsd-bench plot latent` for other domains)")
    dim = _latent_dim(model)
    axis, factors, returns = latent_grid(model, extent=extent, resolution=resolution, seed=seed)
    z = np.zeros((n_trajectories, dim), dtype=np.float32)
    z[:] = np.random.default_rng(seed).standard_normal((n_trajectories, dim))
    spec = model.spec
    ro = collect(spec.make_env(n_trajectories, seed), model.method.behaviors_for_latents(z), horizon=spec.horizon,
                 act_dim=spec.act_dim, action_low=spec.action_low, action_high=spec.action_high, seed=seed,
                 who=f"method {model.job.method!r}")
    colors = latent_colors(z)

    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.5, 10), gridspec_kw={"height_ratios": [1, 1]})
    _draw_latent_map(fig, top, model, axis, factors, returns, min_return)
    top.scatter(z[:, 0], z[:, 1], c=colors, s=18, edgecolors="k", linewidths=0.5, label="latents rolled out below")
    top.legend(fontsize=7, loc="upper right")

    demo_set = demos_mod.load("pointmaze")
    _, test_iv = check_split(model.job.split)
    labelled: set[str] = set()
    for i in range(len(demo_set.obs)):
        held_out = int(demo_set.interval[i]) in test_iv
        label = "held-out demos" if held_out else "train demos"
        bottom.plot(demo_set.obs[i, :, 0], demo_set.obs[i, :, 1], color="0.5" if held_out else "k",
                    linestyle="--" if held_out else "-", lw=0.9, alpha=0.8, zorder=3,
                    label=None if label in labelled else label)
        labelled.add(label)
    for i in range(n_trajectories):
        bottom.plot(ro.obs[i, :, 0], ro.obs[i, :, 1], color=colors[i], lw=1.3, alpha=0.9, zorder=2)
    bottom.scatter(*START, marker="o", s=80, color="tab:green", zorder=4, label="start")
    bottom.scatter(*GOAL, marker="*", s=160, color="tab:red", zorder=4, label="goal")
    want = test_midpoints(spec.factor_range, model.job.split)
    bottom.scatter(np.zeros_like(want), want, marker="x", s=70, color="tab:purple", zorder=4,
                   label="desired ω (test midpoints)")
    bottom.axvline(0.0, color="0.8", lw=0.8, zorder=1)
    bottom.set_aspect("equal")
    bottom.set_xlabel("x")
    bottom.set_ylabel("y")
    bottom.set_title(f"{n_trajectories} behaviours, z ~ N(0, I), coloured by latent (hue = angle, "
                     "saturation = radius); demos in black / grey", fontsize=9)
    bottom.legend(fontsize=7, loc="lower left")
    _draw_wheel(bottom)
    return save(fig, out)


def _draw_wheel(ax, radius: float = COLOR_RADIUS) -> None:
    """A small colour-wheel key (z₀ right, z₁ up, full saturation at ``radius``) in a corner of ``ax``."""
    inset = ax.inset_axes([0.83, 0.74, 0.16, 0.24])
    g = np.linspace(-radius, radius, 101)
    gx, gy = np.meshgrid(g, g)
    rgb = latent_colors(np.stack([gx.ravel(), gy.ravel()], axis=1), radius).reshape(101, 101, 3)
    alpha = (np.hypot(gx, gy) <= radius).astype(float)[..., None]
    inset.imshow(np.concatenate([rgb, alpha], axis=2), origin="lower", extent=(-radius, radius, -radius, radius))
    inset.set_xticks([])
    inset.set_yticks([])
    inset.text(0.5, -0.12, f"z key (|z| = {radius:g} saturated)", transform=inset.transAxes, ha="center",
               va="top", fontsize=6)
    for s in inset.spines.values():
        s.set_visible(False)
