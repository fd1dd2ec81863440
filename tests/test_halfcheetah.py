"""HalfCheetah: parity with gymnasium's HalfCheetah-v5, determinism, reward / factor, the expert.

Parity, given / when / then: MuJoCo's solver output depends on its warm start at the 1e-14 level,
and ``mujoco.rollout`` cannot hand the warm start back, so our simulator starts each policy step
cold (domain docstring). Hence three parity tests: (1) with gymnasium's warm start injected, our
batched step reproduces gymnasium's trajectory bit for bit for 100 steps; (2) cold, every single
step from gymnasium's state agrees to ≤ 1e-8 (in fact ~1e-13) for 100 steps; (3) free-running,
the two agree to ≤ 1e-8 for the first 15 steps, after which the chaotic contact dynamics amplify
round-off (measured: the 1e-8 mark is crossed between steps 21 and 73 under uniform random
actions, as it would be for gymnasium against itself with a 1e-15 perturbation).
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from gsd_bench import demos
from gsd_bench.domains.halfcheetah import DT, HORIZON, SPEC, HalfCheetahEnv, measure_factor
from gsd_bench.domains.halfcheetah.expert import (
    EXPERT_FILE,
    VelocityExpert,
    accuracy,
    load_shipped_expert,
    tracking_reward,
)
from gsd_bench.rollout import collect
from gsd_bench.types import Rollout



def _gym():
    env = gym.make("HalfCheetah-v5")
    return env, env.unwrapped


def _actions(seed: int, n: int, batch: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, batch, 6))


def _shipped(rel: str) -> bool:
    return rel in demos.read_manifest(demos.default_demos_dir())["files"]


# -- parity with gymnasium ------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_reset_is_gymnasiums_reset_bit_for_bit(seed):
    ref, _ = _gym()
    ref_obs, ref_info = ref.reset(seed=seed)
    env = HalfCheetahEnv(1)
    obs, info = env.reset(seed=seed)
    assert np.array_equal(env.obs64()[0], ref_obs)
    assert np.array_equal(obs[0], ref_obs.astype(np.float32))
    assert info["x_position"][0] == ref_info["x_position"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_trajectory_as_gymnasium_given_its_warm_start(seed):
    # Given the same initial state, when our env carries its own qpos/qvel and only the solver's
    # warm start is taken from gymnasium, then 100 steps give gymnasium's observations exactly.
    ref, u = _gym()
    ref.reset(seed=seed)
    env = HalfCheetahEnv(1)
    env.reset(seed=seed)
    errors = []
    for a in _actions(seed, 100):
        env.set_state(env.qpos, env.qvel, u.data.qacc_warmstart.copy())
        ref_obs, *_ = ref.step(a[0])
        _, _, info = env.step(a)
        errors.append(np.abs(env.obs64()[0] - ref_obs).max())
        assert info["x_position"][0] == u.data.qpos[0]
    assert max(errors) <= 1e-8
    assert max(errors) == 0.0  # measured: bit-identical


@pytest.mark.parametrize("seed", [3, 4])
def test_every_cold_started_step_matches_gymnasium(seed):
    ref, u = _gym()
    ref.reset(seed=seed)
    env = HalfCheetahEnv(1)
    for a in _actions(seed, 100):
        env.set_state(u.data.qpos.copy(), u.data.qvel.copy())
        ref_obs, *_ = ref.step(a[0])
        env.step(a)
        assert np.abs(env.obs64()[0] - ref_obs).max() <= 1e-8


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_running_trajectory_matches_gymnasium_until_chaos(seed):
    ref, u = _gym()
    ref.reset(seed=seed)
    env = HalfCheetahEnv(1)
    env.reset(seed=seed)
    for a in _actions(seed, 15):
        ref_obs, *_ = ref.step(a[0])
        env.step(a)
        assert np.abs(env.obs64()[0] - ref_obs).max() <= 1e-8


def test_batched_threaded_copies_are_independent_and_equal_to_single_copies():
    # Given enough copies in different states that 2 threads are used, stepping them together
    # equals stepping each alone without threads.
    from gsd_bench.domains.halfcheetah import MIN_COPIES_PER_THREAD

    n = 2 * MIN_COPIES_PER_THREAD
    batch = HalfCheetahEnv(n, nthread=2)
    assert batch._chunk < n  # the thread pool is in use
    batch.reset(seed=5)
    q0, v0 = batch.qpos, batch.qvel
    acts = _actions(11, 30, n)
    for a in acts:
        batch.step(a)
    for i in range(n):
        single = HalfCheetahEnv(1, nthread=1)
        single.set_state(q0[i], v0[i])
        for a in acts:
            single.step(a[i : i + 1])
        assert np.array_equal(single.obs64()[0], batch.obs64()[i])


def test_actions_are_clipped_to_the_box():
    a, b = HalfCheetahEnv(2), HalfCheetahEnv(2)
    a.reset(seed=0)
    b.reset(seed=0)
    big = np.array([[5.0, -3.0, 2.0, -1.5, 1.0, 0.3]] * 2)
    a.step(big)
    b.step(np.clip(big, -1, 1))
    assert np.array_equal(a.obs64(), b.obs64())


# -- determinism, shapes -----------------------------------------------------------------------


def test_same_seed_same_numbers_and_different_seed_different_numbers():
    def run(seed):
        env = SPEC.make_env(6, seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in _actions(0, 40, 6):
            obs, r, info = env.step(a)
            out += [obs, r[:, None], info["x_position"][:, None]]
        return np.concatenate([np.asarray(o, dtype=np.float64) for o in out], axis=1)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_unseeded_resets_continue_the_constructor_seed():
    a, b = HalfCheetahEnv(3, seed=9), HalfCheetahEnv(3, seed=9)
    first = [a.reset()[0], a.reset()[0]]
    second = [b.reset()[0], b.reset()[0]]
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert not np.array_equal(first[0], first[1])


def test_batched_env_protocol_shapes_and_dtypes():
    env = SPEC.make_env(5, 0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (5, 17) and obs.dtype == np.float32
    assert info["x_position"].shape == (5,)
    obs, r, info = env.step(np.zeros((5, 6), dtype=np.float32))
    assert obs.shape == (5, 17) and obs.dtype == np.float32
    assert r.shape == (5,) and set(np.unique(r)) <= {0.0, 1.0}
    assert info["x_position"].shape == (5,)


# -- reward and factor ---------------------------------------------------------------------------


def test_reward_counts_forward_steps():
    # Given copies launched forward / backward along x with no torque, the Eq. 5 reward is 1 / 0.
    env = HalfCheetahEnv(2)
    qvel = np.zeros((2, 9))
    qvel[:, 0] = [2.0, -2.0]
    env.set_state(np.zeros(9), qvel)
    _, r, info = env.step(np.zeros((2, 6)))
    assert r.tolist() == [1.0, 0.0]
    assert info["x_position"][0] > 0 > info["x_position"][1]


def test_factor_is_mean_forward_velocity_by_hand():
    # x goes from 1.0 to 151.0 in 1000 steps of 0.05 s: 150 m / 50 s = 3 m/s; the second copy
    # runs 0.5 m backwards in 10 steps (0.5 s): −1 m/s whatever happens in between.
    t = np.arange(HORIZON + 1)
    x = np.stack([1.0 + 0.15 * t, np.where(t == 3, 9.0, -0.05 * np.minimum(t, 10))])
    ro = Rollout(
        obs=np.zeros((2, HORIZON + 1, 17), np.float32), acts=np.zeros((2, HORIZON, 6), np.float32),
        rewards=np.zeros((2, HORIZON)), info={"x_position": x},
    )
    assert measure_factor(ro)[0] == pytest.approx(3.0)
    assert measure_factor(ro)[1] == pytest.approx(-0.5 / (HORIZON * DT))


def test_collect_reports_x_position_and_return_in_range():
    class Forward:
        def reset(self):
            pass

        def act(self, obs):
            return np.zeros((len(obs), 6), np.float32)

    env = SPEC.make_env(3, 0)
    ro = collect(env, Forward(), horizon=20, act_dim=6, action_low=SPEC.action_low,
                 action_high=SPEC.action_high, seed=0)
    assert ro.info["x_position"].shape == (3, 21)
    assert np.all((ro.returns >= 0) & (ro.returns <= 20))
    assert np.allclose(measure_factor(ro), (ro.info["x_position"][:, -1] - ro.info["x_position"][:, 0]) / (20 * DT))


def test_tracking_reward_formula():
    r = tracking_reward(np.array([2.0, 1.0]), np.array([2.0, 2.0]), np.array([[0.0] * 6, [1.0] * 6]))
    assert r.tolist() == pytest.approx([1.0, 1.0 - 0.25 - 0.1])  # 0.1 × mean of the squared actions
    assert tracking_reward(np.array([1.0]), np.array([2.0]), np.ones((1, 6)), 0.1)[0] == pytest.approx(0.15)


# -- the expert as plain data ----------------------------------------------------------------------


def _random_expert(seed: int = 0, calibration=None) -> VelocityExpert:
    g = torch.Generator().manual_seed(seed)
    dims = [18, 32, 32, 6]
    layers = [(torch.randn(o, i, generator=g) * 0.3, torch.randn(o, generator=g) * 0.1) for i, o in zip(dims[:-1], dims[1:])]
    return VelocityExpert(layers, calibration, {"trained_steps": "0"})


def test_expert_file_round_trip_and_calibration_inversion(tmp_path):
    cal = (np.array([0.5, 1.0, 2.0, 3.0]), np.array([0.4, 0.9, 1.7, 2.9]))
    e = _random_expert(calibration=cal)
    path = e.save(tmp_path / "expert.safetensors")
    back = VelocityExpert.load(path)
    obs = np.random.default_rng(0).normal(size=(7, 17)).astype(np.float32)
    cmd = np.linspace(0.5, 5.5, 7)
    assert np.array_equal(e.act(obs, cmd), back.act(obs, cmd))
    assert np.all(np.abs(back.act(obs, cmd)) <= 1.0)
    assert back.command_for(np.array([0.9, 2.3])) == pytest.approx([1.0, 2.5])
    assert back.hidden == [32, 32]
    assert back.metadata["trained_steps"] == "0"


def test_expert_file_refuses_other_formats(tmp_path):
    from safetensors.torch import save_file

    save_file({"x": torch.zeros(1)}, str(tmp_path / "other.safetensors"), metadata={"format": "nope"})
    with pytest.raises(ValueError, match="not a gsd_bench/halfcheetah-expert"):
        VelocityExpert.load(tmp_path / "other.safetensors")


def test_export_matches_sb3_greedy_actions(tmp_path):
    pytest.importorskip("stable_baselines3")
    from gsd_bench.domains.halfcheetah.sac import VelocityTrackingVecEnv, _new_model, export_actor

    env = VelocityTrackingVecEnv(4, seed=0)
    model = _new_model(env, seed=0)
    expert = VelocityExpert.load(export_actor(model, tmp_path / "e.safetensors", {}))
    obs = env.reset()
    sb3, _ = model.predict(obs, deterministic=True)
    ours = expert.act(obs[:, :17], env.command)
    assert np.abs(sb3 - ours).max() < 1e-5
    env.close()


def test_training_env_reward_and_time_limit():
    pytest.importorskip("stable_baselines3")
    from gsd_bench.domains.halfcheetah.sac import VelocityTrackingVecEnv

    env = VelocityTrackingVecEnv(2, seed=1)
    obs = env.reset()
    assert obs.shape == (2, 18) and np.allclose(obs[:, 17], (env.command - 3.0) / 2.5, atol=1e-6)
    rng = np.random.default_rng(0)
    for t in range(HORIZON):
        x0, cmd = env._x.copy(), env.command.copy()
        a = rng.uniform(-1, 1, (2, 6)).astype(np.float32)
        env.step_async(a)
        obs, r, done, infos = env.step_wait()
        if t < HORIZON - 1:
            assert not done.any()
            assert r == pytest.approx(tracking_reward((env._x - x0) / DT, cmd, a), rel=1e-5, abs=1e-5)
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert "terminal_observation" in infos[0] and not np.array_equal(env.command, cmd)
    env.close()


# -- the shipped expert and demos ----------------------------------------------------------------


def test_shipped_demos_regenerate_as_shipped():
    """Every byte where this CPU computes the SAC expert's first actions as the shipped file has
    them. Elsewhere (its matrix kernels round differently on other instruction sets: AVX-512
    Intel, where the demos were made, vs AMD EPYC with AVX2 or AVX-512) the first actions differ
    in the last bits and 1000 chaotic steps amplify that: `demos.compare` bounds the difference
    (same targets, intervals and first observations, first actions within 1e-4, measured
    velocities within a quarter interval)."""
    assert _shipped(demos.demo_file("halfcheetah")) and _shipped(EXPERT_FILE)
    [r] = demos.regenerate(["halfcheetah"])
    assert r.verdict in ("identical", "round-off"), r.detail
    if r.verdict == "round-off":  # the round-off starts in the expert's first actions, nowhere else
        assert r.first_action_diff > 0, r.detail
    ds = demos.load("halfcheetah")
    assert ds.obs.shape == (25, HORIZON + 1, 17) and ds.acts.shape == (25, HORIZON, 6)
    # ω of a demo is the measured velocity; one episode each lands near the desired value.
    assert np.abs(ds.omega_measured - ds.omega_target).max() < 0.3
    assert np.all(np.diff(ds.omega_measured.reshape(5, 5).mean(axis=1)) > 0.5)


def _check_accuracy(targets):
    table = accuracy(load_shipped_expert(), targets, episodes=5, seed=2024)
    assert np.abs(table["error"]).max() <= 0.15, json.dumps({k: np.asarray(v).tolist() for k, v in table.items()})
    assert table["flipped_fraction"].max() == 0.0  # a forward running gait, never on its back


def test_shipped_expert_tracks_desired_velocities():
    assert _shipped(EXPERT_FILE)
    _check_accuracy(np.array([0.5, 1.0, 2.5, 4.0, 5.5]))


@pytest.mark.slow
def test_shipped_expert_accuracy_table_over_omega():
    # The bar: 21 desired velocities across Ω, 5 episodes each, all within 0.15 m/s.
    _check_accuracy(np.linspace(0.5, 5.5, 21))
