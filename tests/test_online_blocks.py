"""Unit tests of the online methods' building blocks, on hand-made inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from gsd_bench.methods.blocks import MLP, DemoTensors, mlp, sample_rows
from gsd_bench.methods.constraints import (LagrangeMultiplier, TransitionPairs, constrained_decoder_step,
                                           constraint_term, multiplier_step, relevance_delta)
from gsd_bench.methods.decoder import GaussianDecoder, gaussian_log_prob, infer_demo_latents, product_of_gaussians
from gsd_bench.methods.discriminators import (ConditionedDistillation, bce_loss, conditioned_samples,
                                              distillation_penalty, gradient_penalty, imitation_reward,
                                              mismatched_demos)
from gsd_bench.methods.ppo import GaussianPolicy, PPOConfig, bc_weight, gae, make_optimizer, ppo_update


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


# --------------------------------------------------------------------------- Eq. 2 and λ
def test_delta_of_eq2_on_hand_made_inputs():
    # given f(s,a) = 0.5, f(s',a') = 1, ‖s⊕a − s'⊕a'‖ = 2, λ_C = 1
    f, f_next, pair = torch.tensor([0.5, 0.5, 0.0]), torch.tensor([1.0, 1.0, 1.0]), torch.tensor([2.0, 2.0, 2.0])
    latent = torch.tensor([1.0, 3.0, 3.0])
    delta = relevance_delta(f, f_next, pair, latent, lambda_c=1.0)
    # then δ = 0.5 · (2 − 1) satisfied, 0.5 · (2 − 3) violated, and 0 when the start pair is irrelevant
    assert torch.allclose(delta, torch.tensor([0.5, -0.5, 0.0]))


def test_delta_scales_the_allowance_by_relevance_of_the_next_pair():
    delta = relevance_delta(torch.ones(2), torch.tensor([1.0, 0.1]), torch.ones(2), torch.full((2,), 0.5), lambda_c=1.0)
    assert delta[0] > 0 > delta[1]  # a low-relevance destination must keep the same latent


def test_squared_form_has_the_same_feasible_set_and_a_force_that_vanishes_with_the_gap():
    f, f_next, pair = torch.ones(3), torch.ones(3), torch.full((3,), 2.0)
    latent = torch.tensor([1.0, 2.0, 3.0], requires_grad=True)
    squared = relevance_delta(f, f_next, pair, latent, lambda_c=1.0, form="squared")
    plain = relevance_delta(f, f_next, pair, latent, lambda_c=1.0, form="norm")
    # same sign everywhere: ‖Δμ‖ ≤ λ_C d f' either way
    assert torch.equal(torch.sign(squared.detach()), torch.sign(plain.detach()))
    assert torch.allclose(squared.detach(), torch.tensor([4.0 - 1.0, 0.0, 4.0 - 9.0]))
    # ∂δ/∂‖Δμ‖: constant −1 for the plain norm, −2‖Δμ‖ for the squared form (→ 0 with the gap)
    (g_sq,) = torch.autograd.grad(squared.sum(), latent)
    latent2 = latent.detach().clone().requires_grad_(True)
    (g_norm,) = torch.autograd.grad(relevance_delta(f, f_next, pair, latent2, 1.0, "norm").sum(), latent2)
    assert torch.allclose(g_norm, -torch.ones(3)) and torch.allclose(g_sq, -2 * latent.detach())
    with pytest.raises(ValueError, match="constraint form"):
        relevance_delta(f, f_next, pair, latent, 1.0, "cubed")


def test_bounded_multiplier_stops_at_its_maximum():
    lam = LagrangeMultiplier(100.0, maximum=150.0)
    opt = torch.optim.Adam(lam.parameters(), lr=0.1)
    values = [multiplier_step(lam, opt, torch.full((4,), -1.0)) for _ in range(50)]
    assert max(values) == pytest.approx(150.0, rel=1e-5) and values[-1] == pytest.approx(150.0, rel=1e-5)


def test_mean_lambda_update_lets_satisfied_pairs_outweigh_a_violated_one():
    # one pair violated a little, three satisfied with room: min(δ, ε) averages < 0, δ averages > 0
    delta = torch.tensor([-0.1, 1.0, 1.0, 1.0])
    for update, grows in (("slack", True), ("mean", False)):
        torch.manual_seed(0)
        dec = GaussianDecoder(2, 2, (8,))
        lam = LagrangeMultiplier(10.0)
        lam_opt = torch.optim.Adam(lam.parameters(), lr=1e-2)
        term = constraint_term(delta, 1e-6) if update == "slack" else delta
        after = multiplier_step(lam, lam_opt, term)
        assert (after > 10.0) == grows, update
    with pytest.raises(ValueError, match="lambda_update"):
        from gsd_bench.methods.gsd import GSDConfig
        GSDConfig(lambda_update="sometimes")


def test_constraint_term_caps_at_the_slack():
    assert torch.equal(constraint_term(torch.tensor([-1.0, 0.0, 5.0]), 1e-6), torch.tensor([-1.0, 0.0, 1e-6]))


def test_multiplier_grows_while_violated_and_shrinks_through_the_slack_when_satisfied():
    def run(delta: float, steps: int) -> list[float]:
        lam = LagrangeMultiplier(100.0)
        opt = torch.optim.Adam(lam.parameters(), lr=1e-2)
        term = constraint_term(torch.full((8,), delta), 1e-6)
        return [multiplier_step(lam, opt, term) for _ in range(steps)]

    grown = run(-0.3, 20)  # violated: min(δ, ε) = δ < 0
    assert all(b > a for a, b in zip([100.0] + grown, grown))
    shrunk = run(2.0, 20)  # satisfied: min(δ, ε) = ε > 0, a small but positive gradient
    assert all(b < a for a, b in zip([100.0] + shrunk, shrunk))
    assert run(1e-7, 5)[-1] < 100.0  # 0 ≤ δ < ε still counts as satisfied-with-slack


def test_constrained_step_pulls_latent_means_together_when_violated():
    torch.manual_seed(0)
    dec = GaussianDecoder(2, 2, (16,))
    with torch.no_grad():
        dec.mean_head.weight.mul_(20)  # very different latents for nearby pairs
    sa = torch.randn(64, 2)
    pairs = TransitionPairs(sa=sa, sa_next=sa + 0.01, z=torch.zeros(64, 2), f=torch.ones(64), f_next=torch.zeros(64),
                            pair_distance=torch.full((64,), 0.01 * math.sqrt(2)))
    gap = lambda: float(torch.linalg.vector_norm(dec(pairs.sa)[0] - dec(pairs.sa_next)[0], dim=-1).mean().detach())
    before = gap()
    lam = LagrangeMultiplier(100.0)
    opt, lam_opt = torch.optim.Adam(dec.parameters(), lr=1e-2), torch.optim.Adam(lam.parameters(), lr=1e-3)
    for _ in range(100):
        m = constrained_decoder_step(dec, opt, lam, lam_opt, pairs, lambda_c=1.0, slack=1e-6, batch=64, gen=gen(),
                                     grad_clip=None)
    assert gap() < 0.5 * before
    assert m["charts/lambda"] > 100.0 and m["charts/constraint_violation"] > 0


# --------------------------------------------------------------------------- decoder
def test_product_of_gaussians_hand_computed():
    # N(0, 1) · N(3, 2²): precision 1 + 1/4, mean (0 + 3/4) / 1.25 = 0.6, variance 0.8
    mu = torch.tensor([[0.0], [3.0]])
    log_std = torch.log(torch.tensor([[1.0], [2.0]]))
    mean, var = product_of_gaussians(mu, log_std)
    assert torch.allclose(mean, torch.tensor([[0.6]])) and torch.allclose(var, torch.tensor([[0.8]]))


def test_product_of_gaussians_pools_by_group():
    mu = torch.tensor([[0.0, 1.0], [2.0, 1.0], [5.0, -1.0]])
    log_std = torch.zeros(3, 2)
    mean, var = product_of_gaussians(mu, log_std, torch.tensor([0, 0, 1]), 2)
    assert torch.allclose(mean, torch.tensor([[1.0, 1.0], [5.0, -1.0]]))
    assert torch.allclose(var, torch.tensor([[0.5, 0.5], [1.0, 1.0]]))


def test_infer_demo_latents_is_the_per_demo_product():
    torch.manual_seed(0)
    dec = GaussianDecoder(3, 2, (8,))
    demo = DemoTensors(obs=torch.randn(5, 2), acts=torch.randn(5, 1), demo=torch.tensor([0, 0, 1, 1, 1]), num_demos=2)
    z = infer_demo_latents(dec, demo)
    mu, log_std = dec(torch.cat([demo.obs, demo.acts], -1))
    expected = product_of_gaussians(mu[2:], log_std[2:])[0][0]
    assert z.shape == (2, 2) and torch.allclose(z[1], expected)


def test_decoder_log_std_is_clamped():
    dec = GaussianDecoder(2, 2, (4,))
    with torch.no_grad():
        dec.log_std_head.bias.fill_(50.0)
    assert float(dec(torch.zeros(1, 2))[1].max().detach()) == 2.0


def test_gaussian_log_prob_matches_torch():
    z, mu, ls = torch.randn(4, 2), torch.randn(4, 2), torch.randn(4, 2)
    ref = torch.distributions.Normal(mu, ls.exp()).log_prob(z).sum(-1)
    assert torch.allclose(gaussian_log_prob(z, mu, ls), ref, atol=1e-5)


@pytest.mark.parametrize("lambda_c", [0.1, 2.0])
def test_spectral_norm_bounds_the_decoder_lipschitz_constant(lambda_c):
    torch.manual_seed(1)
    dec = GaussianDecoder(6, 2, (100, 256), lipschitz_scale=lambda_c)
    for _ in range(30):  # let the power iteration converge, as it does during training
        dec(torch.randn(8, 6))
    dec.eval()
    x, y = torch.randn(4000, 6) * 3, torch.randn(4000, 6) * 3
    with torch.no_grad():
        ratio = torch.linalg.vector_norm(dec(x)[0] - dec(y)[0], dim=-1) / torch.linalg.vector_norm(x - y, dim=-1)
    assert float(ratio.max()) <= lambda_c * 1.01


def test_unconstrained_decoder_is_not_bounded_by_a_small_lambda_c():
    torch.manual_seed(1)
    dec = GaussianDecoder(6, 2, (100, 256))
    x, y = torch.randn(4000, 6), torch.randn(4000, 6)
    with torch.no_grad():
        ratio = torch.linalg.vector_norm(dec(x)[0] - dec(y)[0], dim=-1) / torch.linalg.vector_norm(x - y, dim=-1)
    assert float(ratio.max()) > 0.1


# --------------------------------------------------------------------------- discriminators
class Linear(nn.Module):
    def __init__(self, w: list[float], c: float) -> None:
        super().__init__()
        self.w, self.c = torch.tensor(w), c

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x @ self.w + self.c


def test_gradient_penalty_of_a_linear_discriminator():
    # ∇_x (w·x + c) = w everywhere, ‖w‖ = 5, so the two-sided penalty is (5 − 1)² = 16 at any interpolate
    gp = gradient_penalty(Linear([3.0, 4.0], 1.0), torch.randn(32, 2), torch.randn(32, 2), gen())
    assert float(gp) == pytest.approx(16.0)
    unit = gradient_penalty(Linear([0.6, 0.8], 0.0), torch.randn(8, 2), torch.randn(8, 2), gen())
    assert float(unit) == pytest.approx(0.0, abs=1e-12)  # ‖w‖ = 1: no penalty


def test_bce_and_reward_from_logits():
    assert float(bce_loss(torch.zeros(4), torch.zeros(4))) == pytest.approx(2 * math.log(2))
    d = torch.tensor([0.1, 0.5, 0.9])
    logit = torch.log(d / (1 - d))
    assert torch.allclose(imitation_reward(logit), -torch.log(1 - d), atol=1e-6)


def test_conditioned_distillation_structure():
    torch.manual_seed(0)
    disc = ConditionedDistillation(3, 2, (8,), lambda_s=10.0, b_init=-5.0)
    x = torch.randn(16, 5)
    with torch.no_grad():
        f, g = disc.task_relevance(x), disc.residual(x)
    assert float(f.min()) >= 0 and float(f.max()) <= 1 and float(g.min()) >= 0 and float(g.max()) <= 1
    assert torch.allclose(disc(x), 10.0 * (f + g) - 5.0)
    assert torch.allclose(disc.task_relevance(x[:, :3]), f)  # f ignores z
    pen = distillation_penalty(disc, x[:8], x[8:], 0.5)
    assert float(pen.detach()) == pytest.approx(0.5 * float(g[:8].pow(2).mean() + g[8:].pow(2).mean()), rel=1e-6)


def test_mismatched_demos_never_pick_their_own_and_cover_the_others():
    idx = torch.tensor([0, 1, 2] * 200)
    wrong = mismatched_demos(idx, 3, gen())
    assert not bool((wrong == idx).any())
    assert set(wrong[idx == 0].tolist()) == {1, 2}


def test_conditioned_samples_pair_expert_states_with_mismatched_latents_as_fakes():
    demo = DemoTensors(obs=torch.arange(12.0).reshape(6, 2), acts=torch.zeros(6, 1),
                       demo=torch.tensor([0, 0, 1, 1, 2, 2]), num_demos=3)
    latents = torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    policy_saz = torch.full((10, 5), -7.0)
    real, fake = conditioned_samples(demo, latents, policy_saz, 16, gen())
    assert len(real) == len(fake) == 32  # real rows up-sampled to balance the classes
    assert bool((fake[:16] == -7.0).all())  # policy fakes first
    row_demo = lambda rows: torch.div(rows[:, 0], 4, rounding_mode="floor").long()  # obs row i -> demo i // 2
    assert torch.equal(real[:, 3:], latents[row_demo(real)])
    assert not bool((fake[16:, 3] == row_demo(fake[16:]).float()).any())


# --------------------------------------------------------------------------- PPO core
def test_gae_hand_computed_with_terminal_horizon():
    r = torch.tensor([[1.0], [1.0]])
    v = torch.tensor([[0.5], [0.5]])
    adv, ret = gae(r, v, gamma=0.5, lam=0.5)
    # δ1 = 1 − 0.5 = 0.5; δ0 = 1 + 0.5·0.5 − 0.5 = 0.75; A0 = 0.75 + 0.25·0.5
    assert torch.allclose(adv, torch.tensor([[0.875], [0.5]]))
    assert torch.allclose(ret, adv + v)
    boot, _ = gae(r, v, gamma=0.5, lam=0.5, last_value=torch.tensor([2.0]))
    assert float(boot[1]) == pytest.approx(1.5)


@torch.no_grad()
def test_policy_log_prob_is_the_gaussian_around_the_squashed_mean():
    torch.manual_seed(0)
    pi = GaussianPolicy(3, 2, (8,), np.array([-1.0, 0.0]), np.array([1.0, 4.0]), init_log_std=-0.5)
    x = torch.randn(6, 3) * 10
    mean = pi.mean(x)
    assert bool((mean[:, 0].abs() <= 1).all()) and bool((mean[:, 1] >= 0).all() and (mean[:, 1] <= 4).all())
    a = torch.randn(6, 2) * 3  # samples outside the box are fine: no squashing of the sample
    ref = torch.distributions.Normal(mean, torch.exp(pi.log_std)).log_prob(a).sum(-1)
    assert torch.allclose(pi.log_prob(x, a), ref, atol=1e-5)
    ent = torch.distributions.Normal(torch.zeros(2), torch.exp(pi.log_std)).entropy().sum()
    assert float(pi.entropy()) == pytest.approx(float(ent), rel=1e-6)


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("spectral", [False, True])
def test_mlp_is_nn_sequential_bit_for_bit(activation, spectral):
    """The dispatch-free forward must not change a single bit of values or gradients."""
    from torch.nn.utils.parametrizations import spectral_norm

    torch.manual_seed(0)
    net = mlp(5, (16, 16), 3, activation)
    if spectral:
        net = MLP(*[spectral_norm(m) if isinstance(m, nn.Linear) else m for m in net])
    ref = nn.Sequential(*net)  # the very same modules, called through nn.Sequential
    x = torch.randn(64, 5)
    net.eval(), ref.eval()  # spectral norm: no power-iteration update, so both see the same weights
    out, ref_out = net(x), ref(x)
    assert torch.equal(out, ref_out)
    grads = torch.autograd.grad(out.pow(2).sum(), list(net.parameters()))
    ref_grads = torch.autograd.grad(ref_out.pow(2).sum(), list(ref.parameters()))
    assert all(torch.equal(a, b) for a, b in zip(grads, ref_grads))
    assert list(net.state_dict()) == list(ref.state_dict())  # saved models keep their keys


def test_ppobc_step_with_demo_rows_in_the_same_pass_is_the_two_pass_loss():
    """ppo_update's one policy pass over policy ⊕ demo rows gives the PPOBC loss of Jena et al.
    written with separate passes (checked on one minibatch, one epoch)."""
    torch.manual_seed(0)
    cfg = PPOConfig(hidden=(16,), minibatch_size=8, ppo_epochs=1, bc_weight=0.3, max_grad_norm=1e9)
    low, high = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    pi, v = GaussianPolicy(4, 2, (16,), low, high, -0.5), mlp(4, (16,), 1)
    pi_ref, v_ref = GaussianPolicy(4, 2, (16,), low, high, -0.5), mlp(4, (16,), 1)
    pi_ref.load_state_dict(pi.state_dict()), v_ref.load_state_dict(v.state_dict())
    x, raw, adv, ret = torch.randn(8, 4), torch.randn(8, 2), torch.randn(8), torch.randn(8)
    demo_x, demo_a = torch.randn(20, 4), torch.rand(20, 2) * 2 - 1
    opt, opt_ref = make_optimizer(pi, v, cfg), make_optimizer(pi_ref, v_ref, cfg)
    ppo_update(pi, v, opt, x=x, raw=raw, advantages=adv, returns=ret, cfg=cfg, gen=gen(3), bc=(demo_x, demo_a, 0.3))
    g = gen(3)  # the reference draws the same permutation and demo rows
    idx = torch.randperm(8, generator=g)
    j = sample_rows(20, 8, g)
    with torch.no_grad():
        old = pi_ref.log_prob(x, raw)
    a = (adv - adv.mean()) / (adv.std() + 1e-8)
    ratio = torch.exp(pi_ref.log_prob(x[idx], raw[idx]) - old[idx])
    pg = -torch.min(ratio * a[idx], torch.clamp(ratio, 0.8, 1.2) * a[idx]).mean()
    vl = (v_ref(x[idx]).squeeze(-1) - ret[idx]).pow(2).mean()
    bc = -pi_ref.log_prob(demo_x[j], demo_a[j]).mean()
    (pg + 0.5 * vl - cfg.entropy_coef * pi_ref.entropy() + 0.3 * bc).backward()
    opt_ref.step()
    for p, q in zip(list(pi.parameters()) + list(v.parameters()), list(pi_ref.parameters()) + list(v_ref.parameters())):
        assert torch.allclose(p, q, atol=1e-6), "the one-pass PPOBC step differs from the two-pass loss"
    assert not torch.equal(pi.log_std, torch.full((2,), -0.5)), "the step changed nothing"


def test_convex_ppobc_opens_as_pure_bc_and_hands_over_to_ppo():
    from gsd_bench.methods.ppo import rl_weight

    additive = PPOConfig(bc_weight=0.2, bc_halflife=0.1)
    convex = PPOConfig(bc_weight=0.2, bc_halflife=0.1, bc_mixing="convex")
    assert rl_weight(additive, 0.0) == rl_weight(additive, 0.5) == 1.0
    assert rl_weight(convex, 0.0) == 0.0 and rl_weight(convex, 0.1) == pytest.approx(0.5)
    assert rl_weight(convex, 1.0) == pytest.approx(1 - 0.5 ** 10)
    assert rl_weight(PPOConfig(bc_mixing="convex"), 0.0) == 1.0  # no BC weight: plain PPO
    with pytest.raises(ValueError, match="bc_mixing"):
        PPOConfig(bc_mixing="sum")


def test_ppobc_weight_halves_every_halflife():
    cfg = PPOConfig(bc_weight=0.2, bc_halflife=0.1)
    assert bc_weight(cfg, 0.0) == pytest.approx(0.2)
    assert bc_weight(cfg, 0.1) == pytest.approx(0.1)
    assert bc_weight(cfg, 0.3) == pytest.approx(0.025)
    assert bc_weight(PPOConfig(), 0.5) == 0.0


# --------------------------------------------------------------------------- reward composition
class FirstColumn(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, 0]


class LastColumn(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, -1]


class SecondColumnLogQ:
    def log_prob(self, z: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        return sa[:, 1]


def policy_batch(sa: torch.Tensor, z: torch.Tensor):
    from gsd_bench.methods.online import PolicyBatch

    n = len(sa)
    return PolicyBatch(sa=sa, z=z, x=torch.zeros(n, 4), raw=torch.zeros(n, 1), next_obs=torch.zeros(n, 1),
                       demo_latents=torch.zeros(1, 2), progress=0.0)


def test_reward_is_softplus_of_the_logit_plus_one_minus_lambda_i_times_clipped_log_q():
    from gsd_bench.methods.ig import IG

    m = IG()
    m.set_overrides({"lambda_i": "0.7", "dec_reward_low": "-2", "dec_reward_high": "1"})
    m.nets = {"disc": FirstColumn(), "decoder": SecondColumnLogQ()}
    sa = torch.tensor([[0.0, 0.5], [2.0, -5.0], [-1.0, 3.0]])
    r, stats = m.rewards(policy_batch(sa, torch.zeros(3, 2)))
    expected = torch.log1p(torch.exp(sa[:, 0])) + 0.3 * torch.tensor([0.5, -2.0, 1.0])
    assert torch.allclose(r, expected, atol=1e-6)
    # the gain over the prior is taken before the clip: log q = (0.5, -5, 3), log p(0) = -log 2π
    assert stats["charts/log_q_gain"] == pytest.approx((0.5 - 5.0 + 3.0) / 3 + math.log(2 * math.pi), abs=1e-5)


def test_conditioned_methods_reward_with_the_policys_own_latent():
    from gsd_bench.methods.gsd import GSD
    from gsd_bench.methods.ig_con import IGCon

    for cls in (IGCon, GSD):
        m = cls()
        m.set_overrides({"lambda_i": "1.0"})  # imitation term only
        m.nets = {"disc": LastColumn(), "decoder": SecondColumnLogQ()}
        z = torch.tensor([[0.0, -3.0], [0.0, 4.0]])
        r, _ = m.rewards(policy_batch(torch.zeros(2, 2), z))
        assert torch.allclose(r, torch.log1p(torch.exp(z[:, 1])), atol=1e-6), cls.__name__


# --------------------------------------------------------------------------- observation norm.
def test_authors_normaliser_adds_their_variance_floor_and_clips():
    from gsd_bench.methods.blocks import normalise, obs_clip, observation_normaliser
    from gsd_bench.types import Trajectory

    obs = np.array([[0.0, 5.0], [2.0, 5.0], [4.0, 5.0]], dtype=np.float32)
    demo = Trajectory(obs=np.vstack([obs, obs[-1:]]), acts=np.zeros((3, 1), np.float32))
    shift, scale = observation_normaliser([demo], True, "authors")
    states = demo.obs.astype(np.float64)
    assert np.allclose(scale, np.sqrt(states.var(axis=0) + 0.1))
    far = normalise(torch.tensor([[1e3, 5.0]]), torch.as_tensor(shift), torch.as_tensor(scale), obs_clip("authors"))
    assert far[0, 0] == 10.0 and obs_clip("floor") is None


def test_observation_normaliser_standardises_varying_features_and_only_centres_constant_ones():
    from gsd_bench.methods.blocks import STD_FLOOR, observation_normaliser
    from gsd_bench.types import Trajectory

    rng = np.random.default_rng(0)
    obs = np.stack([rng.normal(100.0, 30.0, 11), np.full(11, 0.5), 0.5 + rng.normal(0, STD_FLOOR / 10, 11)], 1)
    demo = Trajectory(obs=obs.astype(np.float32), acts=np.zeros((10, 1), np.float32))
    shift, scale = observation_normaliser([demo], enabled=True)
    normed = (obs - shift) / scale
    assert abs(normed[:, 0].mean()) < 1e-5 and abs(normed[:, 0].std() - 1) < 1e-5
    assert scale[1] == scale[2] == 1.0 and np.allclose(normed[:, 1:], obs[:, 1:] - obs[:, 1:].mean(0), atol=1e-6)
    off, unit = observation_normaliser([demo], enabled=False)
    assert not off.any() and (unit == 1).all()
