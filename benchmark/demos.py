"""Demonstration sets: deterministic generation, shipping with a sha256 manifest, verified loading.

Layout under the demos folder (``demos/`` in the repository, or ``$GSD_BENCH_DEMOS``)::

    manifest.json            {"files": {"<rel path>": {"sha256", "bytes"}}, "domains": {...}}
    <domain>/demos.npz       obs (25, T+1, obs_dim) float32, acts (25, T, act_dim) float32,
                             omega_target (25,), omega_measured (25,), interval (25,) int64

Demos are interval-major (5 of I1, then I2, …). ``omega_measured`` is the factor measured from the
rollout (what the protocol treats as the demo's ω); ``omega_target`` is the value the expert was
commanded with.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gsd_bench.domains import get_domain
from gsd_bench.domains.base import DomainSpec
# re-exported: the data folder's helpers were here first (gsd_bench.datafiles now)
from gsd_bench.datafiles import (MANIFEST, DemoFileError, _regenerate_hint, default_demos_dir,  # noqa: F401
                                 read_manifest, register_file, verify_file)
from gsd_bench.io import atomic_write_bytes, load_npz, npz_bytes, sha256_file
from gsd_bench.rollout import collect
from gsd_bench.splits import check_split, sample_demo_factors
from gsd_bench.types import Trajectory

DEMO_SEED = 0


def demo_file(domain_id: str) -> str:
    return f"{domain_id}/demos.npz"


@dataclass(frozen=True)
class DemoSet:
    """All 25 demonstrations of a domain, with their factors (evaluation-side only)."""

    domain_id: str
    obs: np.ndarray
    """(25, T+1, obs_dim)"""
    acts: np.ndarray
    """(25, T, act_dim)"""
    omega_target: np.ndarray
    """(25,) commanded factor values"""
    omega_measured: np.ndarray
    """(25,) factor measured from each demo"""
    interval: np.ndarray
    """(25,) interval index 0..4"""

    def __post_init__(self) -> None:
        n = len(self.obs)
        for name in ("acts", "omega_target", "omega_measured", "interval"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"demo set {self.domain_id}: {name} has {len(getattr(self, name))} rows, obs has {n}")
        problem = self._problem()
        if problem:
            raise ValueError(f"demo set {self.domain_id}: {problem}")

    def _problem(self) -> str | None:
        """What is wrong with the arrays for this domain (shapes, horizon, finiteness, intervals)."""
        spec = get_domain(self.domain_id)
        n, t = len(self.obs), spec.horizon
        if n == 0:
            return "no demonstrations"
        if np.shape(self.obs) != (n, t + 1, spec.obs_dim):
            return f"obs has shape {np.shape(self.obs)}, expected ({n}, {t + 1}, {spec.obs_dim}) (horizon {t})"
        if np.shape(self.acts) != (n, t, spec.act_dim):
            return f"acts has shape {np.shape(self.acts)}, expected ({n}, {t}, {spec.act_dim}) (horizon {t})"
        for name in ("obs", "acts", "omega_target", "omega_measured"):
            values = np.asarray(getattr(self, name))
            if values.dtype.kind != "f" or not np.all(np.isfinite(values)):
                return f"{name} must hold finite floats"
        interval = np.asarray(self.interval)
        if interval.dtype.kind not in "iu" or interval.min() < 0 or interval.max() > 4:
            return "interval must hold integers 0..4"
        return None

    def trajectories(self, intervals: tuple[int, ...]) -> list[Trajectory]:
        """The demos of the given intervals as method-facing trajectories (no ω)."""
        keep = np.isin(self.interval, intervals)
        return [Trajectory(self.obs[i], self.acts[i]) for i in np.flatnonzero(keep)]

    def split(self, split: str) -> tuple[list[Trajectory], list[Trajectory]]:
        """(train demos, validation demos) for a split."""
        train, test = check_split(split)
        return self.trajectories(train), self.trajectories(test)

    def train_factors(self, split: str) -> np.ndarray:
        """The measured factor of each of ``split(split)[0]``'s demos, in that order (evaluation
        side: a method never sees it)."""
        train, _ = check_split(split)
        return self.omega_measured[np.isin(self.interval, train)]


def generate(spec: DomainSpec, seed: int = DEMO_SEED) -> dict[str, np.ndarray]:
    """Roll out the expert on the 25 sampled factor targets (deterministic for a given seed)."""
    omega, interval = sample_demo_factors(spec.factor_range, seed)
    command = spec.demo_omegas(omega) if spec.demo_omegas else omega
    env = spec.make_env(len(omega), seed)
    expert = spec.make_expert(command, seed)
    ro = collect(
        env, expert, horizon=spec.horizon, act_dim=spec.act_dim,
        action_low=spec.action_low, action_high=spec.action_high, seed=seed, who="expert",
    )
    return {
        "obs": ro.obs.astype(np.float32),
        "acts": ro.acts.astype(np.float32),
        "omega_target": omega.astype(np.float64),
        "omega_measured": spec.measure_factor(ro).astype(np.float64),
        "interval": interval.astype(np.int64),
    }


def write(domain_id: str, demos_dir: Path, seed: int = DEMO_SEED) -> Path:
    """Generate a domain's demos into ``demos_dir`` and update the manifest."""
    spec = get_domain(domain_id)
    arrays = generate(spec, seed)
    rel = demo_file(domain_id)
    atomic_write_bytes(Path(demos_dir) / rel, npz_bytes(arrays))
    entry = {
        "file": rel,
        "seed": seed,
        "factor_range": list(spec.factor_range),
        "demos": [
            {
                "index": i,
                "interval": int(arrays["interval"][i]),
                "omega_target": float(arrays["omega_target"][i]),
                "omega_measured": float(arrays["omega_measured"][i]),
            }
            for i in range(len(arrays["interval"]))
        ],
    }
    register_file(demos_dir, rel, (domain_id, entry))
    return Path(demos_dir) / rel


def load(domain_id: str, demos_dir: Path | None = None) -> DemoSet:
    """Load and verify a domain's shipped demos."""
    get_domain(domain_id)  # unknown domain -> clear error first
    demos_dir = Path(demos_dir) if demos_dir is not None else default_demos_dir()
    path = verify_file(demos_dir, demo_file(domain_id), domain_id)
    try:
        arrays = load_npz(path)
        return DemoSet(domain_id=domain_id, **arrays)
    except (ValueError, TypeError, OSError, KeyError) as exc:
        raise DemoFileError(f"demo file {path} cannot be read ({exc}); {_regenerate_hint(domain_id)}") from exc


# What "the same demo set, up to another CPU's round-off" means (see `compare`).
FIRST_ACTION_ATOL = 1e-4
"""The expert's first actions, from identical first observations, may differ by this much."""
FACTOR_SHIFT_OF_INTERVAL = 0.25
"""A demo's measured factor may move by this fraction of one factor interval's width."""


@dataclass(frozen=True)
class Regeneration:
    """How a domain's demos regenerated on this machine compare with the shipped file.

    ``verdict`` is ``identical`` (every byte), ``round-off`` (not bit-identical, but the same demo
    set up to another CPU's floating-point round-off, amplified by the rollout: same keys, shapes
    and dtypes, the same targets and intervals, the same first observations, first actions within
    ``FIRST_ACTION_ATOL`` and every measured factor within ``FACTOR_SHIFT_OF_INTERVAL`` of an
    interval's width), ``different`` (more than that) or ``damaged`` (the shipped file is missing,
    truncated or fails its checksum).
    """

    domain_id: str
    verdict: str
    detail: str
    first_action_diff: float | None = None
    """Largest difference of the expert's first actions (None when not compared)."""
    factor_shift: float | None = None
    """Largest difference of a demo's measured factor (None when not compared)."""


def compare(domain_id: str, shipped: dict[str, np.ndarray], fresh: dict[str, np.ndarray]) -> Regeneration:
    """The verdict on two generations of one domain's demos that are not byte-identical."""
    def different(why: str) -> Regeneration:
        return Regeneration(domain_id, "different", why)

    if sorted(shipped) != sorted(fresh):
        return different(f"keys {sorted(fresh)} against the shipped {sorted(shipped)}")
    for k in shipped:
        if shipped[k].shape != fresh[k].shape or shipped[k].dtype != fresh[k].dtype:
            return different(f"{k} is {fresh[k].dtype}{fresh[k].shape}, shipped {shipped[k].dtype}{shipped[k].shape}")
    for k in ("omega_target", "interval"):
        if not np.array_equal(shipped[k], fresh[k]):
            return different(f"{k} differs (these come from the seeded sampler, not from arithmetic)")
    if not np.allclose(shipped["obs"][:, 0], fresh["obs"][:, 0], rtol=0.0, atol=1e-6):
        return different("the first observations differ (resets are seeded)")
    first = float(np.abs(shipped["acts"][:, 0] - fresh["acts"][:, 0]).max())
    lo, hi = get_domain(domain_id).factor_range
    width = (hi - lo) / 5
    shift = float(np.abs(shipped["omega_measured"] - fresh["omega_measured"]).max())
    detail = (f"first actions differ by at most {first:.2g} (bound {FIRST_ACTION_ATOL:g}); measured factors by "
              f"at most {shift:.3g} (bound {FACTOR_SHIFT_OF_INTERVAL:g} x interval width = "
              f"{FACTOR_SHIFT_OF_INTERVAL * width:.3g})")
    within = first <= FIRST_ACTION_ATOL and shift <= FACTOR_SHIFT_OF_INTERVAL * width
    return Regeneration(domain_id, "round-off" if within else "different", detail, first, shift)


def regenerate(domain_ids: list[str], demos_dir: Path | None = None) -> list[Regeneration]:
    """Regenerate each domain's demos into a temp folder and compare them with what is shipped:
    the manifest's hash *and* the shipped file itself (a missing, truncated or garbage file is
    damaged even when regeneration matches the manifest)."""
    demos_dir = Path(demos_dir) if demos_dir is not None else default_demos_dir()
    shipped = read_manifest(demos_dir)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in domain_ids:
            rel = demo_file(d)
            if rel not in shipped["files"]:
                out.append(Regeneration(d, "damaged", f"{rel} is not in the shipped manifest"))
                continue
            try:  # a damaged shipped file is the verdict; no need to regenerate
                verify_file(demos_dir, rel, d)
            except DemoFileError as exc:
                out.append(Regeneration(d, "damaged", str(exc)))
                continue
            seed = shipped["domains"].get(d, {}).get("seed", DEMO_SEED)
            # Files the generator reads (e.g. an expert checkpoint) come from the shipped folder.
            for extra in shipped["files"]:
                if extra.startswith(f"{d}/") and extra != rel:
                    (Path(tmp) / extra).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(demos_dir / extra, Path(tmp) / extra)
            fresh_arrays = generate(get_domain(d), seed)
            fresh = Path(tmp) / rel
            fresh.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(fresh, npz_bytes(fresh_arrays))
            if sha256_file(fresh) == shipped["files"][rel]["sha256"] and \
                    (demos_dir / rel).read_bytes() == fresh.read_bytes():
                out.append(Regeneration(d, "identical", "every byte"))
                continue
            out.append(compare(d, load_npz(demos_dir / rel), fresh_arrays))
    return out


def check(domain_ids: list[str], demos_dir: Path | None = None) -> list[str]:
    """Problems that keep each domain's regenerated demos from being bit-identical to the shipped
    ones (empty when every file is)."""
    return [f"{r.domain_id}: {r.verdict}: {r.detail}" for r in regenerate(domain_ids, demos_dir)
            if r.verdict != "identical"]
