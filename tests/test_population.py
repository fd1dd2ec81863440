"""Population training (docs/population.md): P members of one online method as one batched
computation, each member's numbers those of its own single run.

Equivalence is asserted bit for bit (``torch.equal`` on every network tensor, ``==`` on every
record number), for P = 1 against today's single run and for P = 3 against each member alone in
a P = 1 population, on CPU. Budgets are tiny (a few 500-step iterations); the building blocks are
checked on their own first.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import torch
from torch import nn

from gsd_bench import demos as demos_mod
from gsd_bench.api import Budget
from gsd_bench.domains import get_domain
from gsd_bench.methods.blocks import adam, mlp
from gsd_bench.methods.decoder import GaussianDecoder
from gsd_bench.methods.ig_lipz import IGLipz
from gsd_bench.methods.constraints import relevance_delta
from gsd_bench.methods.population import PER_MEMBER, PopulationError, PopulationOnline, population_class
from gsd_bench.methods.population import elementwise, objectives
from gsd_bench.methods.population.ensemble import (EnsembleDecoder, EnsembleGaussianPolicy, EnsembleMLP,
                                                   EnsembleSpectralLinear, ensemble_of)
from gsd_bench.methods.population.envs import MemberEnvs
from gsd_bench.methods.population.optim import MemberAdam, MemberRandom, clip_grad_norm_members, scale_members_
from gsd_bench.methods.ppo import GaussianPolicy, PPOConfig, make_optimizer
from gsd_bench.plugins import make_method
from gsd_bench.population import PopulationJobError, can_share, group_jobs, run_population, state_path
from gsd_bench.runner import JobSpec, make_task, run

FAST = {"bc_warmstart_steps": "50", "update_interval": "500"}
DEVICE = os.environ.get("GSD_BENCH_TEST_DEVICE", "cpu")
"""Where the tests that compare populations only with populations train (member independence,
resume). CPU here and in CI; ``GSD_BENCH_TEST_DEVICE=cuda`` runs them on a GPU
(scripts/device_population.sh). Tests against single runs stay on CPU: only there are they exact."""
NUMBERS = ("recovery_error", "train_recovery_error", "normalized_return", "extra_metrics", "factor_summary",
           "factor_spread", "diagnostics", "env_steps", "curve", "demo_reproduction", "config", "job_key", "overrides")


class Interrupt(RuntimeError):
    pass


def _model_tensors(record_dir, record) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return load_file(str(record_dir / record["checkpoint"] / "model.safetensors"))


def _same_models(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _same_numbers(a: dict, b: dict) -> list[str]:
    return [k for k in NUMBERS if a[k] != b[k]]


def _task(domain: str = "pointmaze", split: str = "extrapolation"):
    spec = get_domain(domain)
    train, val = demos_mod.load(domain).split(split)
    return make_task(spec, split, val), train


def _members(method: str, overrides: list[dict[str, str]]):
    out = []
    for o in overrides:
        m = make_method(method)
        m.set_overrides({**FAST, **o})
        out.append(m)
    return out


def _fit_population(method, seeds, overrides=None, *, domain="pointmaze", steps=1000, **kwargs):
    task, train = _task(domain)
    members = _members(method, overrides or [{}] * len(seeds))
    population_class(members[0])(members, seeds, **kwargs).fit(task, train, budget=Budget(
        tier="smoke", env_steps=steps, pool_size=10))
    return members


def _nets_equal(a, b) -> list[str]:
    return [f"{name}.{k}" for name in a.nets for k, v in a.nets[name].state_dict().items()
            if not torch.equal(v, b.nets[name].state_dict()[k])]


# ------------------------------------------------------------------------------ building blocks
@pytest.mark.parametrize("n", [7, 31, 32, 33, 500, 1000])
def test_member_wise_sigmoid_and_softplus_equal_each_members_own(n):
    # the plain ops are not member-exact here (vectorised body vs scalar tail): these must be
    torch.manual_seed(0)
    x = (torch.randn(3, n, 1) * 4).requires_grad_(True)
    for fn, plain in ((elementwise.sigmoid, torch.sigmoid), (elementwise.softplus, nn.functional.softplus)):
        y = fn(x)
        g = torch.randn_like(y)
        (gx,) = torch.autograd.grad(y, x, g)
        for k in range(3):
            xk = x.detach()[k].clone().requires_grad_(True)
            yk = plain(xk)
            (gk,) = torch.autograd.grad(yk, xk, g[k])
            assert torch.equal(y[k], yk) and torch.equal(gx[k], gk), (fn.__name__, n, k)


def test_member_wise_sigmoid_second_order_equals_each_members_own():
    torch.manual_seed(1)
    x = torch.randn(3, 45, 1).requires_grad_(True)
    w = torch.randn(3, 45, 1)
    (g,) = torch.autograd.grad((elementwise.sigmoid(x) * w).sum(), x, create_graph=True)
    (gg,) = torch.autograd.grad(g.pow(2).sum(), x)
    for k in range(3):
        xk = x.detach()[k].clone().requires_grad_(True)
        (g1,) = torch.autograd.grad((torch.sigmoid(xk) * w[k]).sum(), xk, create_graph=True)
        (gg1,) = torch.autograd.grad(g1.pow(2).sum(), xk)
        assert torch.equal(g[k], g1) and torch.equal(gg[k], gg1)


@pytest.mark.parametrize("members,rows,inp,out", [(3, 37, 5, 16), (3, 37, 16, 1), (3, 37, 16, 16), (5, 256, 100, 6),
                                                  (2, 3, 8, 2), (3, 1000, 4, 100)])
def test_an_ensemble_linear_is_its_members_linear_layers_to_second_order(members, rows, inp, out, monkeypatch):
    # whichever way the shape probe decides on this CPU (one baddbmm, or P F.linear calls), and
    # also when it is forced to the per-member path: output, gradients and a gradient penalty's
    # second-order gradients are each member's own nn.Linear's bit for bit
    from gsd_bench.methods.population import ensemble, linear

    def grads(layer, x, g):
        x = x.clone().requires_grad_()
        h = torch.tanh(layer(x))
        (gx,) = torch.autograd.grad((h * g).sum(), x, create_graph=True)
        (gx.pow(2).sum() + (h * g).sum()).backward()
        return [h.detach(), gx.detach(), x.grad] + [p.grad for p in layer.parameters()]

    for forced in (None, False):
        if forced is not None:
            monkeypatch.setattr(linear, "_exact_here", lambda x, out: forced)
        torch.manual_seed(0)
        singles = [nn.Linear(inp, out) for _ in range(members)]
        lin = ensemble.EnsembleLinear(members, inp, out)
        lin.load_members(singles)
        x, g = torch.randn(members, rows, inp), torch.randn(members, rows, out)
        batched = grads(lin, x, g)
        for k in range(members):
            own = grads(singles[k], x[k], g[k])
            assert all(torch.equal(a[k], c) for a, c in zip(batched, own)), (members, rows, inp, out, forced, k)


def test_the_shape_probe_refuses_a_batched_product_that_is_off_by_one_ulp(monkeypatch):
    from gsd_bench.methods.population import linear

    assert not linear.batched_linear_is_exact(3, 0, 4, 4, torch.float32, 1)  # nothing to compare: per member
    real = torch.baddbmm
    fake = type("T", (), {"__getattr__": lambda self, name: getattr(torch, name)})()
    # one member's output one ulp off (and so its gradients): the probe must say "not exact"
    fake.baddbmm = lambda b, x, w: real(b, x, w).index_put((torch.tensor([1]),), real(b, x, w)[1].nextafter(
        torch.tensor(float("inf"))))
    linear.batched_linear_is_exact.cache_clear()
    monkeypatch.setattr(linear, "torch", fake)
    try:
        assert not linear.batched_linear_is_exact(3, 16, 8, 8, torch.float32, 1)
    finally:
        monkeypatch.undo()
        linear.batched_linear_is_exact.cache_clear()


def test_member_adam_and_clipping_equal_single_optimisers():
    # three single-run policy/value pairs with PPO's optimiser and clip, against their stacked twin
    torch.manual_seed(0)
    low, high = -np.ones(2), np.ones(2)
    cfg = PPOConfig(policy_weight_decay=1e-4)
    pols = [GaussianPolicy(5, 2, (16, 16), low, high, -0.5) for _ in range(3)]
    vals = [mlp(5, (16, 16), 1) for _ in range(3)]
    opts = [make_optimizer(p, v, cfg) for p, v in zip(pols, vals)]
    stacked_pol, stacked_val = EnsembleGaussianPolicy(pols), EnsembleMLP(vals)
    stacked_of = {}
    for ens, mods in ((stacked_pol, pols), (stacked_val, vals)):
        mine = dict(ens.named_parameters())
        for m in mods:
            stacked_of.update({id(p): mine[n] for n, p in m.named_parameters()})
    pop_opt = MemberAdam.like(opts, stacked_of)
    params = [stacked_of[id(p)] for g in opts[0].param_groups for p in g["params"]]
    max_norm = torch.tensor([0.5, 0.5, 0.5])
    for step in range(4):
        x = torch.randn(3, 37, 5)
        loss = stacked_pol.mean(x).pow(2).mean((1, 2)) + stacked_val(x).pow(2).mean((1, 2))
        pop_opt.zero_grad()
        loss.sum().backward()
        clip_grad_norm_members(params, max_norm)
        pop_opt.step()
        for k in range(3):
            single = pols[k].mean(x[k]).pow(2).mean() + vals[k](x[k]).pow(2).mean()
            opts[k].zero_grad(set_to_none=True)
            single.backward()
            nn.utils.clip_grad_norm_([p for g in opts[k].param_groups for p in g["params"]], 0.5)
            opts[k].step()
    for k in range(3):
        for name, p in pols[k].named_parameters():
            assert torch.equal(dict(stacked_pol.named_parameters())[name][k], p), name
        for name, p in vals[k].named_parameters():
            assert torch.equal(dict(stacked_val.named_parameters())[name][k], p), name


@pytest.mark.parametrize("domain", ["pointmaze", "drivelaneshift", "halfcheetah"])
def test_member_envs_are_each_members_own_env(domain):
    spec = get_domain(domain)
    members, copies, seeds = 3, 4, [11, 12, 13]
    env = MemberEnvs(spec.make_env, members, copies, seeds)
    own = [spec.make_env(copies, s) for s in seeds]
    assert env.mode in ("one", "state")  # batched, not P separate simulators
    rng = np.random.default_rng(0)
    reset_seeds = [101, 102, 103]
    obs = env.reset(reset_seeds)
    mine = [e.reset(seed=s)[0] for e, s in zip(own, reset_seeds)]
    assert np.array_equal(obs, np.concatenate(mine))
    for _ in range(min(spec.horizon, 30)):
        act = rng.uniform(spec.action_low, spec.action_high, (members * copies, spec.act_dim)).astype(np.float32)
        obs = env.step(act)
        mine = [e.step(act[k * copies:(k + 1) * copies])[0] for k, e in enumerate(own)]
        assert np.array_equal(obs, np.concatenate(mine))


# ------------------------------------------------------------------------------ equivalence
def test_p1_population_record_is_the_single_run_record(tmp_path):
    job = JobSpec(method="gsd", budget="smoke", seed=3, overrides=FAST)
    single = run(job, tmp_path / "single", progress=False)
    (member,) = run_population([job], tmp_path / "pop")
    assert not _same_numbers(single, member)
    assert _same_models(_model_tensors(tmp_path / "single", single), _model_tensors(tmp_path / "pop", member))
    assert member["device"] == "cpu" and member["population"]["size"] == 1
    assert (tmp_path / "pop" / "pointmaze/extrapolation/gsd/seed3.json").exists()


@pytest.mark.parametrize("method", ["ig", "ig-con", "ig-condist", "gsd"])
def test_p3_members_equal_members_alone(method):
    # member k of a 3-member population against a 1-member population of its own: every
    # network tensor and every diagnostic equal (PointMaze, 2 iterations of 20 copies)
    together = _fit_population(method, [0, 1, 2])
    for k, seed in enumerate([0, 1, 2]):
        (alone,) = _fit_population(method, [seed])
        assert not _nets_equal(together[k], alone), (method, k, _nets_equal(together[k], alone))
        assert together[k].trace.summary() == alone.trace.summary()
    assert _nets_equal(together[0], together[1])  # and the members did differ


def test_p3_members_equal_single_runs_on_drivelaneshift():
    # obs normalisation (authors' clip), decoder gradient clipping, policy weight decay, PPOBC
    task, train = _task("drivelaneshift")
    budget = Budget(tier="smoke", env_steps=2000, pool_size=10)
    overrides = {"bc_warmstart_steps": "30", "update_interval": "1000"}
    members = []
    for _ in range(3):
        m = make_method("gsd")
        m.set_overrides(overrides)
        members.append(m)
    population_class(members[0])(members, [5, 6, 7]).fit(task, train, budget=budget)
    for k, seed in enumerate([5, 6, 7]):
        single = make_method("gsd")
        single.set_overrides(overrides)
        single.fit(task, train, budget=budget, seed=seed)
        assert not _nets_equal(members[k], single), k


def test_the_authors_warm_start_per_transition_with_nll_keeps_members_equal_to_single_runs():
    task, train = _task("pointmaze")
    budget = Budget(tier="smoke", env_steps=1000, pool_size=10)
    overrides = {"bc_warmstart_steps": "40", "update_interval": "500", "bc_warmstart_loss": "nll",
                 "bc_warmstart_latent": "transition"}
    members = []
    for _ in range(2):
        m = make_method("ig-condist")
        m.set_overrides(overrides)
        members.append(m)
    population_class(members[0])(members, [3, 4]).fit(task, train, budget=budget)
    for k, seed in enumerate([3, 4]):
        single = make_method("ig-condist")
        single.set_overrides(overrides)
        single.fit(task, train, budget=budget, seed=seed)
        assert not _nets_equal(members[k], single), k


def test_the_nll_warm_start_trains_the_log_std_and_the_mse_one_keeps_it():
    from gsd_bench.methods.ppo import GaussianPolicy, bc_warmstart

    g = torch.Generator().manual_seed(0)
    x, acts = torch.randn(64, 4, generator=g), torch.rand(64, 2, generator=g) * 0.2
    for loss, moves in (("mse", False), ("nll", True)):
        torch.manual_seed(0)
        policy = GaussianPolicy(4, 2, [16], -np.ones(2), np.ones(2), -0.5)
        bc_warmstart(policy, x, acts, steps=20, lr=1e-2, minibatch=32, gen=torch.Generator().manual_seed(1), loss=loss)
        assert (not torch.equal(policy.log_std.detach(), torch.full((2,), -0.5))) == moves, loss


def test_p3_members_equal_single_runs_on_halfcheetah():
    # member-seeded resets of one batched MuJoCo simulator (one copy per member, 2 iterations)
    task, train = _task("halfcheetah")
    budget = Budget(tier="smoke", env_steps=2000, pool_size=10)
    overrides = {"bc_warmstart_steps": "30", "update_interval": "1000", "ppo_epochs": "2"}
    members = []
    for _ in range(3):
        m = make_method("gsd")
        m.set_overrides(overrides)
        members.append(m)
    population_class(members[0])(members, [0, 1, 2]).fit(task, train, budget=budget)
    for k in range(3):
        single = make_method("gsd")
        single.set_overrides(overrides)
        single.fit(task, train, budget=budget, seed=k)
        assert not _nets_equal(members[k], single), k


def test_the_fast_path_stays_within_round_off_of_the_exact_one():
    # exact=False (the CUDA default): one baddbmm for one-output layers too, which is not
    # member-exact on CPU; after one iteration every tensor is within 1e-5 of the exact run's
    exact = _fit_population("gsd", [0, 1], steps=500)
    fast = _fit_population("gsd", [0, 1], steps=500, exact=False)
    for a, b in zip(exact, fast):
        for name in a.nets:
            for k, v in a.nets[name].state_dict().items():
                assert torch.allclose(v, b.nets[name].state_dict()[k], rtol=0, atol=1e-5), (name, k)


def test_population_mixing_lambda_c_gives_each_member_its_own_loss():
    # one population, two λ_C values (and a λ_I): each member ends exactly as its own single run
    task, train = _task()
    budget = Budget(tier="smoke", env_steps=1000, pool_size=10)
    settings = [{"lambda_c": "0.2"}, {"lambda_c": "5.0", "lambda_i": "0.8"}]
    members = _members("gsd", settings)
    population_class(members[0])(members, [4, 4]).fit(task, train, budget=budget)
    for k, o in enumerate(settings):
        (single,) = _members("gsd", [o])
        single.fit(task, train, budget=budget, seed=4)
        assert not _nets_equal(members[k], single), k
        assert members[k].trace.summary() == single.trace.summary()
    assert _nets_equal(members[0], members[1])  # same seed, different λ_C: different training


def test_the_constraint_step_uses_each_members_lambda_c():
    # the batched δ of Eq. 2 against the single-run formula with each member's own λ_C
    torch.manual_seed(0)
    f, f_next, dist, latent = (torch.rand(2, 40) for _ in range(4))
    lambda_c = objectives.column([0.5, 3.0])
    delta = relevance_delta(f, f_next, dist, latent, lambda_c, "squared")
    for k, lc in enumerate([0.5, 3.0]):
        assert torch.equal(delta[k], relevance_delta(f[k], f_next[k], dist[k], latent[k], lc, "squared"))
    assert not torch.equal(delta[0], delta[1])


# ------------------------------------------------------------------------------ independence
def test_perturbing_member_0_leaves_member_1_bit_for_bit():
    # member 0 with another seed and another λ_C (its data, draws and losses all change): member 1
    # ends with exactly the same parameters
    base = _fit_population("gsd", [0, 1], device=DEVICE)
    other = _fit_population("gsd", [9, 1], [{"lambda_c": "4.0"}, {}], device=DEVICE)
    assert not _nets_equal(base[1], other[1])
    assert _nets_equal(base[0], other[0])


def test_perturbing_member_0s_batch_leaves_member_1s_update_bit_for_bit():
    # one PPO update and one discriminator step on a two-member batch, then the same with member
    # 0's samples replaced by noise: member 1's parameters are identical, member 0's are not
    def ppo_once(x):
        torch.manual_seed(0)
        low, high = -np.ones(2), np.ones(2)
        cfg = PPOConfig()
        pols = [GaussianPolicy(4, 2, (16, 16), low, high, -0.5) for _ in range(2)]
        vals = [mlp(4, (16, 16), 1) for _ in range(2)]
        opts = [make_optimizer(p, v, cfg) for p, v in zip(pols, vals)]
        pol, val = EnsembleGaussianPolicy(pols), EnsembleMLP(vals)
        stacked_of = {}
        for ens, mods in ((pol, pols), (val, vals)):
            mine = dict(ens.named_parameters())
            for m in mods:
                stacked_of.update({id(p): mine[n] for n, p in m.named_parameters()})
        opt = MemberAdam.like(opts, stacked_of)
        c = objectives.PPOValues(clip_low=objectives.column([0.8] * 2), clip_high=objectives.column([1.2] * 2),
                                 clip=objectives.column([0.2] * 2), value_coef=objectives.column([0.5] * 2),
                                 entropy_coef=objectives.column([1e-4] * 2), max_grad_norm=objectives.column([0.5] * 2))
        g = torch.Generator().manual_seed(1)
        raw, adv, ret = (torch.randn(2, 64, 2, generator=g), torch.randn(2, 64, generator=g),
                         torch.randn(2, 64, generator=g))
        objectives.ppo_update(pol, val, opt, [stacked_of[id(p)] for gr in opts[0].param_groups for p in gr["params"]],
                              x=x, raw=raw, advantages=adv, returns=ret, c=c, epochs=2, minibatch_size=32,
                              rng=MemberRandom([3, 4]), bc=None, rl_weight=objectives.column([1.0] * 2),
                              rl_is_one=[True, True])
        return [t.detach().clone() for t in list(pol.parameters()) + list(val.parameters())]

    x = torch.randn(2, 64, 4, generator=torch.Generator().manual_seed(2))
    perturbed = x.clone()
    perturbed[0] = torch.randn(64, 4) * 5
    a, b = ppo_once(x), ppo_once(perturbed)
    assert all(torch.equal(p[1], q[1]) for p, q in zip(a, b))
    assert not all(torch.equal(p[0], q[0]) for p, q in zip(a, b))


# ------------------------------------------------------------------------------ resume
@pytest.mark.parametrize("method", ["ig-condist", "ig-lipz"])  # ig-lipz: the power iteration's u, v are state too
def test_killed_population_resumes_with_the_same_numbers(method, tmp_path, monkeypatch):
    jobs = [JobSpec(method=method, budget="smoke", seed=s, overrides={**FAST, "checkpoint_every": "2"})
            for s in (0, 1)]
    straight = run_population(jobs, tmp_path / "a", device=DEVICE)

    def kill(population, iteration):
        if iteration == 5:
            raise Interrupt("killed")

    monkeypatch.setattr(PopulationOnline, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run_population(jobs, tmp_path / "b", device=DEVICE)
    seen = []
    monkeypatch.setattr(PopulationOnline, "iteration_hook", staticmethod(lambda p, it: seen.append(it)))
    resumed = run_population(jobs, tmp_path / "b", resume=True, device=DEVICE)
    assert seen[0] == 5 and seen[-1] == 8  # continued after the iteration-4 checkpoint
    for a, b in zip(straight, resumed):
        assert not _same_numbers(a, b)
        assert _same_models(_model_tensors(tmp_path / "a", a), _model_tensors(tmp_path / "b", b))


def test_a_population_state_saved_on_another_device_is_refused_naming_it(tmp_path, monkeypatch):
    # a state's random streams are its device's generators: resuming it elsewhere is an error that
    # names the device to resume on, not a silent restart (nothing is renamed or removed)
    jobs = [JobSpec(method="gsd", budget="smoke", seed=s, overrides={**FAST, "checkpoint_every": "2"}) for s in (0, 1)]

    def kill(population, iteration):
        if iteration == 2:
            raise Interrupt("killed")

    monkeypatch.setattr(PopulationOnline, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run_population(jobs, tmp_path)
    path = state_path(jobs[0], tmp_path)
    state = torch.load(path, weights_only=True)
    assert state["device"] == "cpu"
    state["device"] = "cuda:0"
    torch.save(state, path)
    monkeypatch.setattr(PopulationOnline, "iteration_hook", None)
    with pytest.raises(PopulationJobError, match="resume it with --device cuda:0"):
        run_population(jobs, tmp_path, resume=True)
    assert path.exists()


def test_the_off_cpu_pooling_and_gradient_scaling_equal_the_cpu_paths():
    # off the CPU, demo latents are pooled by a one-hot product (CUDA's index_add_ is not
    # reproducible) and clipped gradients scaled on the device; the same maths as the CPU's
    g = torch.Generator().manual_seed(0)
    mu, log_std = torch.randn(3, 60, 2, generator=g), 0.3 * torch.randn(3, 60, 2, generator=g)
    group = torch.arange(60) // 12
    mean, var = objectives.product_of_gaussians(mu, log_std, group, 5)
    prec = torch.exp(-2 * log_std)
    mean_d, var_d = objectives._pooled(prec, mu * prec, group, 5)
    assert torch.allclose(mean, mean_d, rtol=1e-5, atol=1e-6) and torch.allclose(var, var_d, rtol=1e-5)
    grads = [torch.randn(3, 4, 5, generator=g), torch.randn(3, 7, generator=g)]
    coef = torch.rand(3, generator=g)
    expected = [t * coef.view(-1, *[1] * (t.dim() - 1)) for t in grads]
    scale_members_(grads, coef)
    assert all(torch.equal(a, b) for a, b in zip(grads, expected))


def test_a_killed_populations_member_resumes_alone_as_a_single_run(tmp_path, monkeypatch):
    # each member's checkpoint folder holds an ordinary single-run state: a sweep without
    # --population (or a retry) continues a member on its own, to its single run's numbers
    overrides = {**FAST, "checkpoint_every": "2"}
    jobs = [JobSpec(method="gsd", budget="smoke", seed=s, overrides=overrides) for s in (2, 3)]
    straight = run(jobs[1], tmp_path / "a", progress=False)

    def kill(population, iteration):
        if iteration == 4:
            raise Interrupt("killed")

    monkeypatch.setattr(PopulationOnline, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run_population(jobs, tmp_path / "b")
    monkeypatch.setattr(PopulationOnline, "iteration_hook", None)
    state = torch.load(jobs[1].checkpoint_dir(tmp_path / "b") / "train_state.pt", weights_only=True)
    assert state["iteration"] == 4
    resumed = run(jobs[1], tmp_path / "b", resume=True, progress=False)
    assert not _same_numbers(straight, resumed)


def test_members_saved_at_different_iterations_start_over_together(tmp_path, monkeypatch):
    # member 0 has a single-run state (iteration 2), member 1 none: they cannot be batched from
    # there, so both start from scratch — and still end with their single runs' numbers
    overrides = {**FAST, "checkpoint_every": "2"}
    jobs = [JobSpec(method="ig", budget="smoke", seed=s, overrides=overrides) for s in (5, 6)]

    def kill(method, iteration):
        if iteration == 3:
            raise Interrupt("killed")

    from gsd_bench.methods.online import OnlineImitation

    monkeypatch.setattr(OnlineImitation, "iteration_hook", staticmethod(kill))
    with pytest.raises(Interrupt):
        run(jobs[0], tmp_path / "b", progress=False)
    monkeypatch.setattr(OnlineImitation, "iteration_hook", None)
    seen = []
    monkeypatch.setattr(PopulationOnline, "iteration_hook", staticmethod(lambda p, it: seen.append(it)))
    together = run_population(jobs, tmp_path / "b", resume=True)
    assert seen[0] == 1
    for job, rec in zip(jobs, together):
        assert not _same_numbers(run(job, tmp_path / "a", progress=False), rec)


# ------------------------------------------------------------------------------ what can share
def test_members_that_differ_in_a_shape_are_refused_naming_the_option():
    task, train = _task()
    members = _members("gsd", [{}, {"hidden": "32,32"}])
    with pytest.raises(PopulationError, match="hidden"):
        population_class(members[0])(members, [0, 1]).fit(task, train, budget=Budget(tier="smoke", env_steps=500,
                                                                                         pool_size=10))


class _IGLipzVariant(IGLipz):
    """A plug-in-style subclass that changes the maths: no twin until it names one."""

    method_id = "ig-lipz-variant"


def test_methods_without_a_twin_are_refused():
    with pytest.raises(PopulationError, match="ig-lipz-variant"):
        population_class(_IGLipzVariant())
    with pytest.raises(PopulationError, match="cannot be trained as a population"):
        population_class(make_method("bc"))


def test_per_member_options_are_float_fields():
    cfg = make_method("gsd").Config
    import dataclasses
    import typing

    hints = typing.get_type_hints(cfg)
    for f in dataclasses.fields(cfg):
        if f.name in PER_MEMBER:
            assert hints[f.name] in (float, float | None), f.name


def test_grouping_keeps_seeds_of_one_config_together():
    jobs = [JobSpec(method=m, budget="smoke", seed=s) for m in ("gsd", "bc") for s in range(5)]
    jobs.append(JobSpec(method="gsd", budget="quick", seed=0))
    jobs.append(JobSpec(method="gsd", budget="smoke", seed=9, overrides={"lambda_c": "2.0"}))
    jobs.append(JobSpec(method="gsd", budget="smoke", seed=10, overrides={"hidden": "32,32"}))
    groups = group_jobs(jobs, 3)
    sizes = [(g[0].method, g[0].budget, len(g)) for g in groups]
    assert sizes[:2] == [("gsd", "smoke", 3), ("gsd", "smoke", 2)]
    assert all(n == 1 for m, _, n in sizes if m == "bc")  # no twin: single runs
    assert ("gsd", "quick", 1) in sizes
    assert can_share(jobs[0], jobs[-2]) and not can_share(jobs[0], jobs[-1])


# ------------------------------------------------------------------------------ sweeps
@pytest.mark.slow
def test_sweep_with_population_writes_the_records_a_plain_sweep_writes(tmp_path):
    from gsd_bench.sweep import sweep

    jobs = [JobSpec(method=m, budget="smoke", seed=s, overrides=dict(FAST) if m == "gsd" else {})
            for m in ("gsd", "bc") for s in range(3)]
    plain = sweep(jobs, tmp_path / "plain", workers=1, progress=False)
    pop = sweep(jobs, tmp_path / "pop", workers=1, progress=False, population=2)
    assert len(plain.done) == len(pop.done) == 6
    for job in jobs:
        a = json.loads(job.record_path(tmp_path / "plain").read_text())
        b = json.loads(job.record_path(tmp_path / "pop").read_text())
        assert not _same_numbers(a, b), job
        assert ("population" in b) == (job.method == "gsd" and job.seed < 2)  # seeds 0-1 together; 2 alone
    again = sweep(jobs, tmp_path / "pop", workers=1, progress=False, population=2)
    assert len(again.skipped) == 6


def test_cuda_device_is_refused_without_cuda(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    from gsd_bench.population import PopulationJobError

    with pytest.raises(PopulationJobError, match="CUDA"):
        run_population([JobSpec(method="gsd", budget="smoke")], tmp_path, device="cuda")


def test_math_constants_are_cast_from_the_single_runs_double():
    # (1 − λ_I) computed in double then cast, as ``x * python_float`` casts: not 1 − float32(λ_I)
    assert objectives.column([1.0 - 0.9]).item() == torch.tensor(1.0 - 0.9, dtype=torch.float32).item()
    assert math.isclose(objectives.column([0.99 * 0.97]).item(), 0.99 * 0.97, rel_tol=1e-7)


def test_the_runner_finds_twins_through_the_method_and_agrees_on_the_state_file():
    import gsd_bench.population as pop
    from gsd_bench.methods.population.methods import POPULATION_CLASSES

    for single, twin in POPULATION_CLASSES.items():
        assert pop.twin(single()) is twin and twin.state_file == pop.STATE_FILE
    # a subclass that changes the maths names no twin until it names one, so it runs alone
    assert pop.twin(_IGLipzVariant()) is None
    assert pop.supports("ig-lipz") and pop.supports("ig-condist-lipz")
    assert pop.twin(make_method("bc")) is None and not pop.supports("bc")


# ------------------------------------------------------------------------------ Lipschitz variants
def _lipschitz_decoders(lambdas, inp=7, latent=2, hidden=(33, 16)):
    decoders = []
    for k, lam in enumerate(lambdas):
        torch.manual_seed(20 + k)  # u, v drawn from the global generator, as a single run's _build draws them
        decoders.append(GaussianDecoder(inp, latent, hidden, lipschitz_scale=lam))
    return decoders


@pytest.mark.parametrize("latent", [1, 2])
def test_spectral_decoder_equals_each_members_own_through_adam_steps(latent):
    # torch's spectral_norm (a power iteration per training forward, σ = uᵀWv, W / σ) member by
    # member, each member with its own λ_C, u and v: weights, u, v and log q equal bit for bit
    lambdas = [1.0, 0.2, 5.0]
    decoders = _lipschitz_decoders(lambdas, latent=latent)
    opts = [adam(d.parameters(), lr=1e-3) for d in decoders]
    ens = ensemble_of(decoders)
    assert isinstance(ens, EnsembleDecoder) and isinstance(ens.mean_head, EnsembleSpectralLinear)
    assert list(ens.state_dict()) == list(decoders[0].state_dict())
    assert [n for n, _ in ens.named_parameters()] == [n for n, _ in decoders[0].named_parameters()]
    mine = dict(ens.named_parameters())
    pop_opt = MemberAdam.like(opts, {id(p): mine[n] for d in decoders for n, p in d.named_parameters()})
    max_norm, clipped = torch.full((3,), 0.5), torch.ones(3, dtype=torch.bool)
    g = torch.Generator().manual_seed(0)
    for step in range(4):
        sa, z = torch.randn(3, 45, 7, generator=g) * 3, torch.randn(3, 45, latent, generator=g)
        with torch.no_grad():
            mu = ens(sa)[0]  # a no-grad forward advances u, v too (infer_demo_latents, rewards)
        log_q = ens.log_prob(z, sa).mean(-1)
        pop_opt.zero_grad()
        (-log_q).sum().backward()
        clip_grad_norm_members(list(ens.parameters()), max_norm, clipped)
        pop_opt.step()
        for k, d in enumerate(decoders):
            with torch.no_grad():
                assert torch.equal(d(sa[k])[0], mu[k]), (step, k)
            single = d.log_prob(z[k], sa[k]).mean()
            assert single.item() == log_q[k].item(), (step, k)
            opts[k].zero_grad(set_to_none=True)
            (-single).backward()
            nn.utils.clip_grad_norm_(d.parameters(), 0.5)
            opts[k].step()
    for k, d in enumerate(decoders):
        theirs = ens.member_state(k)
        assert all(torch.equal(t, theirs[n]) for n, t in d.state_dict().items()), k
    # eval mode: no power iteration, in the population as in the single run
    ens.eval()
    before = {n: t.clone() for n, t in ens.state_dict().items()}
    sa = torch.randn(3, 45, 7, generator=g)
    with torch.no_grad():
        mu = ens(sa)[0]
    assert all(torch.equal(before[n], t) for n, t in ens.state_dict().items())
    for k, d in enumerate(decoders):
        d.eval()
        with torch.no_grad():
            assert torch.equal(d(sa[k])[0], mu[k])


def test_the_batched_power_iteration_is_the_per_member_one_within_round_off():
    # exact=False (CUDA's path): one batched power iteration for all members instead of one per
    # member; u, v, σ and the decoder's output agree with the exact path to round-off, gradients too
    exact = ensemble_of(_lipschitz_decoders([1.0, 0.2, 5.0]))
    fast = ensemble_of(_lipschitz_decoders([1.0, 0.2, 5.0]), exact=False)
    g = torch.Generator().manual_seed(3)
    for _ in range(3):
        sa = torch.randn(3, 45, 7, generator=g) * 3
        a, b = exact(sa)[0], fast(sa)[0]
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-6)
    a.sum().backward()
    b.sum().backward()
    grads = [(name, p.grad, q.grad) for (name, p), q in zip(exact.named_parameters(), fast.parameters())]
    assert any(ga is not None for _, ga, _ in grads)
    for name, ga, gb in grads:  # the mean head's parameters (the log-std head's get none)
        assert (ga is None) == (gb is None) and (ga is None or torch.allclose(ga, gb, rtol=1e-4, atol=1e-6)), name
    for (name, t), u in zip(exact.state_dict().items(), fast.state_dict().values()):
        assert torch.allclose(t, u, rtol=1e-5, atol=1e-6), name


def test_spectral_and_plain_decoders_do_not_mix():
    torch.manual_seed(0)
    with pytest.raises(Exception, match="spectral"):
        ensemble_of([GaussianDecoder(4, 2, (8,), lipschitz_scale=1.0), GaussianDecoder(4, 2, (8,))])


@pytest.mark.parametrize("method", ["ig-lipz", "ig-condist-lipz"])
def test_p1_lipschitz_population_record_is_the_single_run_record(tmp_path, method):
    job = JobSpec(method=method, budget="smoke", seed=3, overrides=FAST)
    single = run(job, tmp_path / "single", progress=False)
    (member,) = run_population([job], tmp_path / "pop")
    assert not _same_numbers(single, member)
    models = _model_tensors(tmp_path / "single", single), _model_tensors(tmp_path / "pop", member)
    assert "decoder.mean_head.parametrizations.weight.0._u" in models[0]  # spectral-normalised
    assert _same_models(*models)
    assert member["population"]["size"] == 1


@pytest.mark.parametrize("method", ["ig-lipz", "ig-condist-lipz"])
def test_p3_lipschitz_members_equal_members_alone(method):
    together = _fit_population(method, [0, 1, 2])
    for k, seed in enumerate([0, 1, 2]):
        (alone,) = _fit_population(method, [seed])
        assert not _nets_equal(together[k], alone), (method, k, _nets_equal(together[k], alone))
        assert together[k].trace.summary() == alone.trace.summary()
    assert _nets_equal(together[0], together[1])


def test_lipschitz_population_mixing_lambda_c_gives_each_member_its_own_single_run():
    # λ_C is the decoder's input scale and Lipschitz constant: per member, on one seed
    task, train = _task()
    budget = Budget(tier="smoke", env_steps=1000, pool_size=10)
    settings = [{"lambda_c": "0.2"}, {"lambda_c": "5.0"}]
    members = _members("ig-lipz", settings)
    population_class(members[0])(members, [4, 4]).fit(task, train, budget=budget)
    for k, o in enumerate(settings):
        (single,) = _members("ig-lipz", [o])
        single.fit(task, train, budget=budget, seed=4)
        assert not _nets_equal(members[k], single), k
        assert members[k].trace.summary() == single.trace.summary()
    assert _nets_equal(members[0], members[1])  # same seed, different λ_C: different training


def test_lipschitz_jobs_differing_in_lambda_c_share_a_population():
    jobs = [JobSpec(method="ig-lipz", budget="smoke", seed=s, overrides={"lambda_c": v})
            for s, v in ((0, "0.5"), (1, "5.0"))]
    jobs.append(JobSpec(method="ig-lipz", budget="smoke", seed=2, overrides={"dec_hidden": "32,32"}))
    assert [len(g) for g in group_jobs(jobs, 3)] == [2, 1]



def test_auto_population_size_keeps_every_worker_busy():
    from gsd_bench.sweep.grid import population_arg
    from gsd_bench.sweep.population import AUTO_MAX, auto_size

    assert auto_size(5, 2) == 3 and auto_size(5, 1) == 5 and auto_size(1, 2) == 1 and auto_size(0, 2) == 1
    assert auto_size(10_000, 2) == AUTO_MAX
    assert population_arg("auto") == "auto" and population_arg("4") == 4
    with pytest.raises(Exception, match="≥ 1"):
        population_arg("0")


def test_only_jobs_saved_at_one_point_are_batched_so_no_saved_state_is_thrown_away(tmp_path):
    # given four seeds of ig: 0 and 1 saved after iteration 3 (a killed population), 2 after
    # iteration 5 (a killed single run), 3 never started
    from collections import deque

    from gsd_bench.sweep.backends import Pending
    from gsd_bench.sweep.population import group_pending

    jobs = [JobSpec(method="ig", budget="smoke", seed=s) for s in range(4)]
    for job, iteration in zip(jobs, (3, 3, 5)):
        job.checkpoint_dir(tmp_path).mkdir(parents=True)
        torch.save({"iteration": iteration}, job.checkpoint_dir(tmp_path) / "train_state.pt")

    def tasks(**kw):
        queue = deque(Pending(job=j, attempt=1, resume=False) for j in jobs)
        return [[m.job.seed for m in t.members()] for t in group_pending(queue, 4, **kw)]

    # when a sweep groups them, then each saved point gets a population of its own
    assert tasks(out=tmp_path) == [[0, 1], [2], [3]]
    # a --force sweep starts every job afresh, so all four share one; without a folder nothing is known
    assert tasks(out=tmp_path, force=True) == [[0, 1, 2, 3]]
    assert tasks() == [[0, 1, 2, 3]]


def test_off_the_cpu_every_online_job_is_a_population_so_that_the_device_is_used():
    # --device cuda with --population 1 (or a lone job): each online job is a population of 1 on
    # the device, not a CPU single run; a method without a twin stays an ordinary job
    from collections import deque

    from gsd_bench.sweep.backends import Pending
    from gsd_bench.sweep.population import group_pending

    jobs = [JobSpec(method="gsd", budget="smoke", seed=0), JobSpec(method="gsd", budget="smoke", seed=1),
            JobSpec(method="bc", budget="smoke", seed=0)]
    queue = deque(Pending(job=j, attempt=1, resume=False) for j in jobs)
    on_cpu = group_pending(queue, 1)
    assert all(t.group is None for t in on_cpu)
    tasks = list(group_pending(queue, 1, device="cuda"))
    assert [(t.device, [m.job.seed for m in t.group]) for t in tasks[:2]] == [("cuda", [0]), ("cuda", [1])]
    assert tasks[2].group is None and tasks[2].job.method == "bc"


def test_auto_population_sweep_writes_the_single_runs_records(tmp_path, capsys):
    from gsd_bench.cli import main

    args = ["sweep", "--methods", "ig", "--seeds", "0-2", "--budget", "smoke", "--splits", "extrapolation",
            "--workers", "2", "--no-progress", "--set", "bc_warmstart_steps=50"]
    assert main([*args, "--population", "auto", "--dry-run", "--out", str(tmp_path / "p")]) == 0
    assert "population of 2" in capsys.readouterr().out  # 3 jobs on 2 workers: 2 + 1
    assert main([*args, "--dry-run", "--out", str(tmp_path / "p")]) == 0
    assert "population of 2" in capsys.readouterr().out  # auto is the default
    assert main([*args, "--population", "1", "--dry-run", "--out", str(tmp_path / "p")]) == 0
    assert "population of" not in capsys.readouterr().out
    assert main([*args, "--out", str(tmp_path / "p")]) == 0
    assert main([*args, "--population", "1", "--out", str(tmp_path / "s")]) == 0
    for seed in range(3):
        rel = f"pointmaze/extrapolation/ig/seed{seed}.json"
        a, b = (json.loads((tmp_path / d / rel).read_text()) for d in ("p", "s"))
        assert all(a[k] == b[k] for k in ("recovery_error", "normalized_return", "diagnostics"))


def test_off_the_cpu_a_population_fits_under_deterministic_kernels_and_the_callers_settings_come_back():
    # CUDA adds floats with atomics in no fixed order unless torch's deterministic mode is on, and
    # TF32 products round unlike float32; the population sets both while it fits, off the CPU only
    # (the mode swaps CPU kernels too, which would move CPU records), and restores them after
    from gsd_bench.methods.population.determinism import deterministic_kernels

    before = (torch.are_deterministic_algorithms_enabled(), torch.get_float32_matmul_precision())
    torch.set_float32_matmul_precision("medium")
    try:
        with deterministic_kernels(torch.device("cpu")):
            assert not torch.are_deterministic_algorithms_enabled()
            assert torch.get_float32_matmul_precision() == "medium"
        with pytest.raises(Interrupt):
            with deterministic_kernels(torch.device("cuda")):  # sets flags only: no CUDA needed
                assert torch.are_deterministic_algorithms_enabled()
                assert torch.is_deterministic_algorithms_warn_only_enabled()
                assert torch.get_float32_matmul_precision() == "highest"
                raise Interrupt
        assert not torch.are_deterministic_algorithms_enabled()
        assert torch.get_float32_matmul_precision() == "medium"
    finally:
        torch.use_deterministic_algorithms(before[0])
        torch.set_float32_matmul_precision(before[1])


def test_the_population_fit_runs_inside_the_deterministic_kernels_of_its_device(monkeypatch):
    import contextlib

    import gsd_bench.methods.population.loop as loop

    seen = []

    @contextlib.contextmanager
    def spy(device):
        seen.append(device)
        yield

    monkeypatch.setattr(loop, "deterministic_kernels", spy)
    monkeypatch.setattr(loop.PopulationOnline, "_fit", lambda self, task, demos, budget: None)
    members = [make_method("gsd")]
    population = population_class(members[0])(members, [0], device="cpu")
    population.fit(None, [], budget=None)
    assert seen == [torch.device("cpu")]


def test_off_the_cpu_a_rollout_draws_each_members_noise_at_once_from_its_own_stream():
    # one (T, N, d) draw per member per rollout (P generator calls, not P per step): member k's
    # actions are its mean plus its std times the k-th stream's draw, and reseeding member 0
    # leaves member 1's actions as they were
    from gsd_bench.methods.population.rollout import MemberRollout, collect_rollout

    T, P, N, obs_dim, act_dim = 4, 2, 3, 2, 2

    class Env:
        def reset(self, seeds):
            return np.zeros((P * N, obs_dim))

        def step(self, actions):
            return np.tile(actions[:, :1], (1, obs_dim))

    class Policy:
        log_std = torch.tensor([[0.0, 0.5], [-0.5, 0.2]])

        def mean(self, x):
            return x[..., :act_dim] * 0.5

    def rollout(seeds):
        buf = MemberRollout.empty(T, P, N, obs_dim, act_dim, 0, torch.device("cpu"))
        rng = MemberRandom(seeds)
        collect_rollout(Env(), Policy(), buf, seeds=[0] * P, shift=torch.zeros(obs_dim), scale=torch.ones(obs_dim),
                        low=torch.full((act_dim,), -9.0), high=torch.full((act_dim,), 9.0), rng=rng, clip=None,
                        noise_at_once=True)
        return buf

    buf = rollout([5, 6])
    std = torch.exp(Policy.log_std)
    for k, seed in enumerate([5, 6]):
        noise = torch.randn(T, N, act_dim, generator=torch.Generator().manual_seed(seed))
        for t in range(T):
            expected = Policy().mean(buf.obs[t, k]) + std[k] * noise[t]
            assert torch.equal(buf.raw[t, k], expected), (k, t)
    reseeded = rollout([7, 6])
    assert torch.equal(reseeded.raw[:, 1], buf.raw[:, 1])
    assert not torch.equal(reseeded.raw[:, 0], buf.raw[:, 0])


def test_a_population_state_saved_before_an_option_existed_is_still_its_own():
    members = [make_method("gsd") for _ in range(2)]
    for m in members:
        m.preset, m.cfg = m._resolve("drivelaneshift", "extrapolation")
    pop = population_class(members[0])(members, [0, 1])
    entries = json.loads(pop.identity())
    for e in entries:
        assert e["config"].pop("bc_warmstart_loss") == "mse"
    assert pop._same_members(json.dumps(entries))
    entries[1]["config"]["bc_warmstart_loss"] = "nll"
    assert not pop._same_members(json.dumps(entries))
    assert not pop._same_members(json.dumps(entries[:1]))
