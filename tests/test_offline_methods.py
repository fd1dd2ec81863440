"""The offline baselines: multimodality (the point of them), determinism, files, smoke runs, bad input."""

import json

import numpy as np
import pytest
import torch

from gsd_bench.api import Budget, Task
from gsd_bench.cli import main
from gsd_bench.methods.bc import BC
from gsd_bench.methods.bc_vae import BCVAE
from gsd_bench.methods.bet import BeT
from gsd_bench.methods.diffusion import Diffusion, cosine_betas
from gsd_bench.methods.ibc import IBC
from gsd_bench.types import Trajectory

OFFLINE = {"bc-vae": BCVAE, "ibc": IBC, "bet": BeT, "diffusion": Diffusion}
BIMODAL_STEPS = {"bc-vae": 1500, "ibc": 200, "bet": 800, "diffusion": 1500, "bc": 800}


def _bimodal_task():
    """States s ~ U(-1, 1)² and, at every state, the action +0.8 or −0.8 (both dims) with equal odds."""
    rng = np.random.default_rng(0)
    demos = []
    for i in range(40):
        obs = rng.uniform(-1, 1, size=(11, 2))
        sign = 1.0 if i % 2 else -1.0
        acts = np.full((10, 2), 0.8 * sign) + rng.normal(0, 0.02, size=(10, 2))
        demos.append(Trajectory(obs=obs, acts=acts))
    task = Task(domain_id="synthetic", split="extrapolation", obs_dim=2, act_dim=2,
                action_low=-np.ones(2), action_high=np.ones(2), horizon=10,
                make_env=lambda n, seed: None, validation_demos=tuple(demos[:4]))
    return task, demos


def _fit(cls, name, seed=0, **options):
    task, demos = _bimodal_task()
    m = cls()
    m.set_overrides({"grad_steps": str(BIMODAL_STEPS[name]), **options})
    m.fit(task, demos, budget=Budget(tier="smoke", env_steps=0, pool_size=100), seed=seed)
    return m


def _mode_masses(m, n=600):
    beh = m.behaviors(n, seed=1)
    beh.reset()
    obs = np.tile(np.array([[0.3, -0.2]], dtype=np.float32), (n, 1))
    a = np.asarray(beh.act(obs))[:, 0]
    return float(np.mean(np.abs(a - 0.8) < 0.3)), float(np.mean(np.abs(a + 0.8) < 0.3)), float(np.mean(np.abs(a) < 0.4))


@pytest.mark.parametrize("name", sorted(OFFLINE))
def test_offline_method_puts_mass_on_both_modes_and_little_between(name):
    # BC-VAE at the paper's KL weight 5 collapses to the mean on this data (the next test); below
    # 2 it does not, so its ability to hold two modes is checked at 0.5.
    options = {"kl_weight": "0.5"} if name == "bc-vae" else {}
    high, low, middle = _mode_masses(_fit(OFFLINE[name], name, **options))
    assert high > 0.2 and low > 0.2, (high, low, middle)
    assert middle < 0.15, (high, low, middle)


def test_bc_vae_at_the_papers_kl_weight_collapses_to_one_mode_and_says_so():
    # A measured property of the paper's setting, reported in docs/offline-baselines.md: with
    # KL weight 5 the posterior collapses (KL ≈ 0), the latent is ignored and BC-VAE is BC.
    m = _fit(BCVAE, "bc-vae")
    high, low, middle = _mode_masses(m)
    assert middle > 0.9
    assert m.diagnostics()["posterior_kl"] < 0.05
    assert _fit(BCVAE, "bc-vae", kl_weight="0.5").diagnostics()["posterior_kl"] > 0.2


def test_bc_lands_between_the_modes_so_the_bimodal_check_can_fail():
    task, demos = _bimodal_task()
    m = BC()
    m.set_overrides({"grad_steps": "800"})
    m.fit(task, demos, budget=Budget(tier="smoke", env_steps=0, pool_size=100), seed=0)
    high, low, middle = _mode_masses(m)
    assert not (high > 0.2 and low > 0.2) and middle > 0.9


@pytest.mark.parametrize("name", sorted(OFFLINE))
def test_same_seed_same_actions_and_distinct_behaviours(name):
    a, b = (_fit(OFFLINE[name], name, grad_steps="30") for _ in range(2))
    obs = np.zeros((50, 2), dtype=np.float32)
    x, y = a.behaviors(50, seed=3), b.behaviors(50, seed=3)
    x.reset(), y.reset()
    ax, ay = x.act(obs), y.act(obs)
    np.testing.assert_array_equal(ax, ay)
    assert len(np.unique(ax.round(6), axis=0)) > 10  # 50 behaviours are not one policy


def test_bc_vae_per_episode_latent_is_held_and_per_step_is_not():
    m = _fit(BCVAE, "bc-vae")
    obs = np.zeros((20, 2), dtype=np.float32)
    beh = m.behaviors(20, seed=0)
    np.testing.assert_array_equal(beh.act(obs), beh.act(obs))
    m.set_overrides({"latent_mode": "step"})
    beh = m.behaviors(20, seed=0)
    assert not np.array_equal(beh.act(obs), beh.act(obs))
    # behaviours for given latents: one per row, deterministic
    z = np.array([[2.0, 0.0], [-2.0, 0.0]], dtype=np.float32)
    one = m.behaviors_for_latents(z).act(obs[:2])
    np.testing.assert_array_equal(one, m.behaviors_for_latents(z).act(obs[:2]))


def test_cosine_schedule_matches_its_closed_form():
    # ᾱ_t = Π(1 − β) must follow cos²((t/T + s)/(1 + s) · π/2) / cos²(s/(1 + s) · π/2) until β hits its cap.
    b = cosine_betas(24, 0.008)
    ab = torch.cumprod(1 - b, 0)
    t = torch.arange(1, 25, dtype=torch.float64)
    f = torch.cos((t / 24 + 0.008) / 1.008 * torch.pi / 2) ** 2 / np.cos(0.008 / 1.008 * np.pi / 2) ** 2
    capped = b >= 0.999
    assert capped.sum() <= 1 and b.max() <= 0.999 and b.min() > 0
    torch.testing.assert_close(ab[~capped], f[~capped], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", sorted(OFFLINE))
def test_checkpoint_rescore_is_identical_and_validation_choice_is_recorded(tmp_path, name):
    assert main(["evaluate", "--method", name, "--budget", "smoke", "--out", str(tmp_path), "--no-progress",
                 "--set", "grad_steps=60", "--set", "eval_every=20"]) == 0
    rec = json.loads((tmp_path / f"pointmaze/extrapolation/{name}/seed0.json").read_text())
    diag = rec["diagnostics"]
    assert diag["best_step"] in (20.0, 40.0, 60.0) and np.isfinite(diag["validation_loss"])
    ckpt = tmp_path / f"pointmaze/extrapolation/{name}/seed0.ckpt"
    assert main(["evaluate", "--checkpoint", str(ckpt), "--out", str(tmp_path / "re")]) == 0
    again = json.loads((tmp_path / f"re/pointmaze/extrapolation/{name}/seed0.rescore.json").read_text())
    assert again["recovery_error"] == rec["recovery_error"]
    assert again["normalized_return"] == rec["normalized_return"]


@pytest.mark.parametrize("domain", ["drivelaneshift", "halfcheetah"])
@pytest.mark.parametrize("name", sorted(OFFLINE))
def test_smoke_run_on_every_domain(tmp_path, domain, name):
    # the cheapest settings that still run every code path (the sampler's cost is not under test)
    extra = {"ibc": ["infer_candidates=2", "infer_langevin_steps=1", "infer_fine_steps=1", "train_langevin_steps=2"],
             "diffusion": ["denoising_steps=3"]}.get(name, [])
    extra = [a for s in extra for a in ("--set", s)]
    assert main(["evaluate", "--method", name, "--domain", domain, "--budget", "smoke", "--out", str(tmp_path),
                 "--no-progress", "--set", "grad_steps=20", *extra]) == 0
    rec = json.loads((tmp_path / f"{domain}/extrapolation/{name}/seed0.json").read_text())
    assert np.isfinite(rec["recovery_error"]["average"]["10"])


@pytest.mark.parametrize("name, setting, needle", [
    ("diffusion", "denoising_steps=-3", "denoising_steps"),
    ("diffusion", "ema_decay=1.5", "ema_decay"),
    ("ibc", "train_negatives=0", "train_negatives"),
    ("bet", "bins=0", "bins"),
    ("bc-vae", "latent_mode=sometimes", "latent_mode"),
    ("bc-vae", "kl_weight=nan", "kl_weight"),
    ("bet", "batch_size=0", "batch_size"),
    ("ibc", "lr=-1", "lr"),
])
def test_bad_set_exits_2_naming_the_option(tmp_path, capsys, name, setting, needle):
    assert main(["evaluate", "--method", name, "--budget", "smoke", "--out", str(tmp_path), "--set", setting]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert not (tmp_path / "pointmaze").exists()
