"""The six online methods as plug-ins: configs and presets, smoke runs, save/load, resume."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from gsd_bench.domains import get_domain
from gsd_bench.methods import configs
from gsd_bench.methods.online import OnlineImitation
from gsd_bench.plugins import load_method_class, make_method
from gsd_bench.runner import JobSpec, rescore, run

ONLINE = ["ig", "ig-lipz", "ig-con", "ig-condist", "ig-condist-lipz", "gsd"]
PRESET_DOMAINS = ["pointmaze", "halfcheetah", "drivelaneshift", "fetchpickplace"]
SPLITS = ["interpolation", "extrapolation"]
FAST = {"bc_warmstart_steps": "50"}
NUMBERS = ("recovery_error", "train_recovery_error", "normalized_return", "extra_metrics", "factor_summary",
           "factor_spread", "diagnostics", "env_steps", "curve", "demo_reproduction")


# --------------------------------------------------------------------------- configs and presets
@pytest.mark.parametrize("name", ONLINE)
def test_every_config_field_has_a_one_line_doc(name):
    cls = load_method_class(name).Config
    docs = configs.field_docs(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
    assert not missing, f"{name}: fields without a docstring: {missing}"


@pytest.mark.parametrize("domain", PRESET_DOMAINS)
@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("name", ONLINE)
def test_every_preset_builds_every_method_config(name, domain, split):
    cls = load_method_class(name)
    preset, values = configs.preset_values(cls.Config, cls.method_id, domain, split)
    cfg = cls.Config(**values)
    assert preset == f"{domain}/{split}"
    # the file's own values, read independently of preset_values, are what the config holds
    raw = json.loads((Path(configs.__file__).parent / "presets" / f"{domain}.json").read_text())
    fields = {f.name for f in dataclasses.fields(cls.Config)}
    entry = raw.get("methods", {}).get(cls.method_id, {})
    mine = {**raw.get("all", {}), **raw.get(split, {}), **entry.get("all", {}), **entry.get(split, {})}
    mine = {k: v for k, v in mine.items() if k in fields}
    held = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items() if k in mine}
    assert held == mine


@pytest.mark.parametrize("domain", PRESET_DOMAINS)
def test_preset_domain_keys_are_real_fields(domain):
    fields = set().union(*({f.name for f in dataclasses.fields(load_method_class(n).Config)} for n in ONLINE))
    assert configs.domain_level_keys(domain) <= fields
    assert set(configs.load_preset_file(domain)["methods"]) <= set(ONLINE)


def test_presets_mirror_table_2():
    gsd = load_method_class("gsd").Config
    drive = gsd(**configs.preset_values(gsd, "gsd", "drivelaneshift", "extrapolation")[1])
    assert (drive.bc_weight, drive.bc_halflife, drive.update_interval, drive.dec_lr) == (0.2, 0.1, 1000, 1e-4)
    assert (drive.dec_reward_low, drive.dec_reward_high, drive.dec_grad_clip) == (-20.0, 5.0, 25.0)
    fetch = gsd(**configs.preset_values(gsd, "gsd", "fetchpickplace", "interpolation")[1])
    assert fetch.hidden == (32, 32) and fetch.obs_norm and fetch.lambda_init == 5000.0 and fetch.distill_weight == 1e-4
    cheetah = gsd(**configs.preset_values(gsd, "gsd", "halfcheetah", "extrapolation")[1])
    assert cheetah.bc_weight == 0.0 and cheetah.policy_weight_decay == 1e-3 and cheetah.lambda_init == 500.0


def test_set_overrides_coerces_types_and_config_reports_them():
    m = make_method("gsd")
    m.set_overrides({"lambda_c": "0.5", "hidden": "32,32", "obs_norm": "true", "update_interval": "2e3",
                     "dec_grad_clip": "inf"})
    cfg = m.config()
    assert cfg["lambda_c"] == 0.5 and cfg["hidden"] == (32, 32) and cfg["obs_norm"] is True
    assert cfg["update_interval"] == 2000 and cfg["dec_grad_clip"] is None and cfg["method"] == "gsd"
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.cfg.lambda_c = 2.0


@pytest.mark.parametrize("spelling", ["NaN", "nan", "Infinity", "-Infinity", "inf", "1e400"])
def test_non_finite_numbers_are_refused_in_every_spelling(spelling):
    with pytest.raises(ValueError, match="lambda_c"):
        make_method("gsd").set_overrides({"lambda_c": spelling})
    # an optional bound reads infinity as "no limit", but NaN is never a limit
    m = make_method("gsd")
    if "nan" in spelling.lower():
        with pytest.raises(ValueError, match="finite"):
            m.set_overrides({"dec_grad_clip": spelling})
    else:
        m.set_overrides({"dec_grad_clip": spelling})
        assert m.cfg.dec_grad_clip is None


def test_unknown_or_bad_override_names_the_valid_keys():
    with pytest.raises(ValueError, match=r"unknown option.*'lambda_x'.*valid keys:.*lambda_c"):
        make_method("gsd").set_overrides({"lambda_x": "1"})
    with pytest.raises(ValueError, match="lambda_c"):  # IG has no λ_C
        make_method("ig").set_overrides({"lambda_c": "1"})
    with pytest.raises(ValueError, match="integer"):
        make_method("ig").set_overrides({"disc_steps": "2.5"})
    with pytest.raises(ValueError, match="lambda_i"):
        make_method("ig").set_overrides({"lambda_i": "1.5"})


# --------------------------------------------------------------------------- runs
@pytest.mark.parametrize("name", ONLINE)
def test_smoke_run_of_every_method(name, tmp_path):
    rec = run(JobSpec(method=name, budget="smoke", overrides=FAST), tmp_path, progress=False)
    assert rec["env_steps"] <= 4000 and rec["env_steps"] > 0
    assert rec["config"]["preset"] == "pointmaze/extrapolation" and rec["config"]["method"] == name
    assert 0.0 <= rec["normalized_return"] <= 1.0
    assert np.isfinite(rec["recovery_error"]["average"]["10"])


@pytest.mark.parametrize("domain", ["drivelaneshift", "halfcheetah"])
def test_smoke_run_of_gsd_on_each_paper_domain(domain, tmp_path):
    rec = run(JobSpec(method="gsd", domain=domain, budget="smoke", overrides=FAST), tmp_path, progress=False)
    assert rec["config"]["preset"] == f"{domain}/extrapolation"
    assert 0 < rec["env_steps"] <= get_domain(domain).budgets["smoke"].env_steps
    assert rec["episodes_per_behavior"] == (5 if domain == "halfcheetah" else 1)
    assert 0.0 <= rec["normalized_return"] <= 1.2  # DriveLaneshift's per-step maximum 4 × 50 exceeds the paper's 175
    assert all(np.isfinite(v) for v in rec["recovery_error"]["average"].values())
    assert json.loads((tmp_path / rec["checkpoint"] / "config.json").read_text())["method"] == "gsd"


def test_a_three_dimensional_latent_runs_end_to_end_and_reloads(tmp_path):
    job = JobSpec(method="ig", budget="smoke", overrides={**FAST, "latent_dim": "3"})
    rec = run(job, tmp_path, progress=False)
    m = make_method("ig")
    from gsd_bench.runner import get_domain, make_task
    m.load(tmp_path / rec["checkpoint"], make_task(get_domain("pointmaze"), "extrapolation", ()))
    assert m.latent_dim == 3
    assert m.behaviors_for_latents(np.zeros((4, 3))).act(np.zeros((4, 2), np.float32)).shape == (4, 2)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        m.behaviors_for_latents(np.zeros((4, 2)))


def test_latent_behaviours_keep_their_latent_and_save_load_rescores_identically(tmp_path):
    job = JobSpec(method="gsd", budget="smoke", overrides=FAST)
    rec = run(job, tmp_path, progress=False)
    again = rescore(tmp_path / rec["checkpoint"], tmp_path / "rescored")
    assert (tmp_path / "rescored/pointmaze/extrapolation/gsd/seed0.rescore.json").exists()
    for key in ("recovery_error", "normalized_return", "factor_summary", "factor_spread", "diagnostics"):
        assert again[key] == rec[key]
    assert set(rec["diagnostics"]) >= {"log_q_gain", "decoder_log_q", "lambda_final", "lambda_max",
                                       "constraint_violation"}
    m = make_method("gsd")
    from gsd_bench.runner import get_domain, make_task
    m.load(tmp_path / rec["checkpoint"], make_task(get_domain("pointmaze"), "extrapolation", ()))
    z = np.array([[0.0, 0.0], [2.0, -2.0], [0.0, 0.0]])
    beh = m.behaviors_for_latents(z)
    obs = np.array([[-2.0, 0.0]] * 3, dtype=np.float32)
    a0 = beh.act(obs)
    beh.reset()
    assert np.array_equal(beh.act(obs), a0) and np.array_equal(a0[0], a0[2]) and a0.shape == (3, 2)
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        m.behaviors_for_latents(np.zeros((3, 3)))


class Interrupt(RuntimeError):
    pass


def test_resumed_run_ends_with_the_same_numbers(tmp_path, monkeypatch):
    # given a GSD run of 8 iterations that checkpoints every 2
    overrides = {**FAST, "update_interval": "500", "checkpoint_every": "2"}
    job = JobSpec(method="gsd", budget="smoke", overrides=overrides)
    straight = run(job, tmp_path / "a", progress=False)

    # when a second run is killed after iteration 5 (its last checkpoint is iteration 4) and resumed
    def kill(method: OnlineImitation, iteration: int) -> None:
        if iteration == 5:
            raise Interrupt("killed")

    monkeypatch.setattr(OnlineImitation, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run(job, tmp_path / "b", progress=False)
    monkeypatch.setattr(OnlineImitation, "iteration_hook", None)
    resumed_from = []
    monkeypatch.setattr(OnlineImitation, "iteration_hook", staticmethod(lambda m, it: resumed_from.append(it)))
    resumed = run(job, tmp_path / "b", resume=True, progress=False)

    # then it continued from iteration 4 and ends with exactly the uninterrupted run's numbers
    assert resumed_from[0] == 5 and resumed_from[-1] == 8
    for key in NUMBERS:
        assert resumed[key] == straight[key], key


def test_same_seed_same_numbers_and_tensorboard_scalars(tmp_path):
    job = JobSpec(method="ig-condist", budget="smoke", overrides={**FAST, "update_interval": "1000"})
    first = run(job, tmp_path / "a", progress=False, tensorboard_dir=tmp_path / "tb")
    second = run(job, tmp_path / "b", progress=True)
    for key in NUMBERS:
        assert first[key] == second[key], key
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    cfg = json.loads((tmp_path / "a" / first["checkpoint"] / "config.json").read_text())
    assert cfg["update_interval"] == 1000


def test_resume_refuses_a_state_written_with_another_config(tmp_path):
    job = JobSpec(method="ig", budget="smoke", overrides=FAST)
    run(job, tmp_path, progress=False)
    other = JobSpec(method="ig", budget="smoke", overrides={**FAST, "lambda_i": "0.5"})
    with pytest.raises(ValueError, match="different config"):
        run(other, tmp_path, resume=True, progress=False)


def test_a_state_saved_before_an_option_existed_still_resumes(tmp_path, monkeypatch):
    # given a run killed after its iteration-2 checkpoint, its state rewritten as a version without
    # the newest option (bc_warmstart_loss) would have saved it
    import torch

    from gsd_bench.api import ResumeError
    from gsd_bench.methods.persistence import TRAIN_STATE

    job = JobSpec(method="ig", budget="smoke", overrides={**FAST, "update_interval": "500", "checkpoint_every": "2"})

    def kill(method: OnlineImitation, iteration: int) -> None:
        if iteration == 3:
            raise Interrupt("killed")

    monkeypatch.setattr(OnlineImitation, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run(job, tmp_path, progress=False)
    monkeypatch.setattr(OnlineImitation, "iteration_hook", None)
    path = job.checkpoint_dir(tmp_path) / TRAIN_STATE
    state = torch.load(path, weights_only=True)
    config = json.loads(state["config"])
    assert config.pop("bc_warmstart_loss") == "mse"
    torch.save({**state, "config": json.dumps(config, sort_keys=True)}, path)
    # then it resumes: the missing key reads at its legacy value, the one every earlier run had
    from gsd_bench.api import RunContext
    from gsd_bench.methods.ig import IG
    from gsd_bench.runner import make_task

    m = IG()
    m.set_overrides(dict(job.overrides))
    m.preset, m.cfg = m._resolve("pointmaze", "extrapolation")
    m._build(make_task(get_domain("pointmaze"), "extrapolation", ()))
    m.ctx = RunContext(checkpoint_dir=job.checkpoint_dir(tmp_path), resume=True, progress=False)
    assert m._resume(torch.Generator()) == 2
    # and a state whose option differs from the run's is still refused
    torch.save({**state, "config": json.dumps({**config, "bc_warmstart_loss": "nll"}, sort_keys=True)}, path)
    with pytest.raises(ResumeError, match="different config"):
        m._resume(torch.Generator())
