"""Gymnasium ids are data: importing gsd_bench registers them without importing any simulator."""

import subprocess
import sys

import gymnasium as gym
import pytest

from gsd_bench.domains import GYM_IDS, domain_ids, get_domain


def test_importing_the_package_registers_every_id_and_imports_no_simulator():
    code = ("import sys, gymnasium, gsd_bench; gymnasium.register_envs(gsd_bench); "
            "ids = sorted(k for k in gymnasium.registry if k.startswith('gsd_bench/')); "
            "heavy = [m for m in ('mujoco', 'highway_env', 'gymnasium_robotics', 'torch') if m in sys.modules]; "
            "print(ids, heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    ids, heavy = out.strip().rsplit("] [", 1)
    assert sorted(g for g, _ in GYM_IDS.values()) == eval(ids + "]")
    assert heavy == "]", f"importing gsd_bench imported {heavy}"


def test_the_registry_data_matches_every_domain():
    assert set(GYM_IDS) == set(domain_ids())
    for d in domain_ids():
        spec = get_domain(d)
        assert GYM_IDS[d] == (spec.gym_id, spec.horizon), d


@pytest.mark.parametrize("form", ["gsd_bench/PointMaze-v0", "gsd_bench.envs:gsd_bench/PointMaze-v0"])
def test_both_documented_forms_make_the_env(form):
    env = gym.make(form)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    assert env.spec.max_episode_steps == get_domain("pointmaze").horizon


def test_gymnasium_constructors_and_steps_refuse_bad_input():
    import gymnasium as gym
    import numpy as np
    import pytest

    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec("gsd_bench/PointMaze-v0", num_envs=bad, vectorization_mode="vector_entry_point")
    venv = gym.make_vec("gsd_bench/PointMaze-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.full((3, 2), np.nan))
    env = gym.make("gsd_bench/PointMaze-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
