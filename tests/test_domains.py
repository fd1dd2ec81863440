"""Every registered domain: Gymnasium registration, check_env, same-seed determinism."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gsd_bench.envs  # noqa: F401  (registers gsd_bench/* ids)
from gsd_bench.domains import domain_ids, get_domain
from gsd_bench.rollout import collect
from gsd_bench.splits import intervals


def _available():
    out = []
    for d in domain_ids():
        try:
            get_domain(d)
        except ImportError:
            continue
        out.append(d)
    return out


DOMAINS = _available()


@pytest.mark.parametrize("domain", DOMAINS)
def test_check_env(domain):
    env = gym.make(get_domain(domain).gym_id)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("domain", DOMAINS)
def test_vector_entry_point(domain):
    spec = get_domain(domain)
    venv = gym.make_vec(spec.gym_id, num_envs=4, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (4, spec.obs_dim)
    venv.action_space.seed(0)
    for t in range(spec.horizon):
        obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
        assert obs.shape == (4, spec.obs_dim) and rew.shape == (4,)
        assert not term.any()
        assert trunc.all() == (t == spec.horizon - 1)


def _random_rollout(spec, seed):
    rng = np.random.default_rng(123)

    class Random:
        def reset(self):
            pass

        def act(self, obs):
            return rng.uniform(spec.action_low, spec.action_high, size=(len(obs), spec.act_dim))

    env = spec.make_env(3, seed)
    return collect(env, Random(), horizon=spec.horizon, act_dim=spec.act_dim,
                   action_low=spec.action_low, action_high=spec.action_high, seed=seed)


@pytest.mark.parametrize("domain", DOMAINS)
def test_same_seed_same_rollout(domain):
    spec = get_domain(domain)
    a, b = _random_rollout(spec, 7), _random_rollout(spec, 7)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.rewards, b.rewards)


@pytest.mark.parametrize("domain", DOMAINS)
def test_expert_covers_each_interval(domain):
    """The expert commanded at each interval's midpoint produces a factor inside that interval."""
    spec = get_domain(domain)
    mids = intervals(spec.factor_range).mean(axis=1)
    command = spec.demo_omegas(mids) if spec.demo_omegas else mids
    env = spec.make_env(len(mids), 0)
    ro = collect(env, spec.make_expert(command, 0), horizon=spec.horizon, act_dim=spec.act_dim,
                 action_low=spec.action_low, action_high=spec.action_high, seed=0)
    got = spec.measure_factor(ro)
    iv = intervals(spec.factor_range)
    assert np.all((got >= iv[:, 0]) & (got <= iv[:, 1])), got


def test_pointmaze_expert_passes_through_waypoint_and_reaches_goal():
    spec = get_domain("pointmaze")
    omega = np.linspace(-1, 1, 41)
    env = spec.make_env(len(omega), 0)
    ro = collect(env, spec.make_expert(omega, 0), horizon=spec.horizon, act_dim=2,
                 action_low=spec.action_low, action_high=spec.action_high, seed=0)
    np.testing.assert_allclose(spec.measure_factor(ro), omega, atol=1e-6)
    np.testing.assert_allclose(spec.normalize_return(ro.returns), 1.0, atol=1e-6)
    assert spec.extra_metrics(ro)["success_rate"] == 1.0


def test_pointmaze_factor_of_a_trajectory_that_never_crosses():
    from gsd_bench.domains.pointmaze import measure_factor
    from gsd_bench.types import Rollout

    obs = np.zeros((1, 4, 2), dtype=np.float32)
    obs[0, :, 0] = [-2.0, -1.5, -0.5, -0.3]
    obs[0, :, 1] = [0.0, 0.2, 0.4, 0.6]
    ro = Rollout(obs=obs, acts=np.zeros((1, 3, 2), np.float32), rewards=np.zeros((1, 3)))
    assert measure_factor(ro)[0] == pytest.approx(0.6)  # closest to x = 0


@pytest.mark.parametrize("domain", DOMAINS)
def test_the_env_seed_matters_exactly_where_the_domain_is_stochastic(domain):
    # given the same (zero) actions, the environment seed alone decides the episode:
    # a stochastic domain (E > 1 evaluation episodes) must differ between seeds, a deterministic
    # one must not (else its E = 1 would be wrong)
    spec = get_domain(domain)

    class Still:
        def reset(self):
            pass

        def act(self, obs):
            return np.zeros((len(obs), spec.act_dim))

    def obs(seed):
        env = spec.make_env(3, seed)
        return collect(env, Still(), horizon=spec.horizon, act_dim=spec.act_dim, action_low=spec.action_low,
                       action_high=spec.action_high, seed=seed).obs

    same = np.array_equal(obs(7), obs(8))
    assert same == (spec.episodes_per_behavior == 1), (domain, spec.episodes_per_behavior)
