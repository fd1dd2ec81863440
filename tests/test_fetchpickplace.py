"""FetchPickPlace: the widened model, parity with gymnasium-robotics, determinism, the expert.

Parity, given / when / then: given gymnasium-robotics' own ``MujocoFetchEnv`` (1.4.2) built on the
same widened model (a subclass swaps in our compiled spec and the authors' block placement; every
step is its ``_set_action`` on the × 2 action, ``_mujoco_step``, ``_step_callback``), when both
get the same 100 actions from the same start, then joint positions and velocities agree bit for
bit and the gripper / block trajectories to ≤ 1e-6 (in fact 0). Starts: the reset state, and
the reset state with the block moved in xy; actions: uniform random, and the expert's (grasp,
carry, place — the contact-rich part).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gsd_bench import demos
from gsd_bench.domains.fetchpickplace import SPEC, FACTOR_RANGE, measure_factor, placed
from gsd_bench.domains.fetchpickplace import model as fmodel
from gsd_bench.domains.fetchpickplace.env import (
    HORIZON, INITIAL_QPOS, OBJECT_OFFSET, FetchPickPlaceEnv, initial_state, target_x,
)
from gsd_bench.domains.fetchpickplace.expert import FetchPickPlaceExpert
from gsd_bench.domains.fetchpickplace.stats import OBS_CLIP, OBS_MEAN, OBS_SCALE, compute_obs_stats
from gsd_bench.rollout import collect

fetch_env = pytest.importorskip("gymnasium_robotics.envs.fetch.fetch_env")


class ReferenceFetch(fetch_env.MujocoFetchEnv):
    """gymnasium-robotics' Fetch env with the authors' settings, on our widened model."""

    def __init__(self) -> None:
        super().__init__(
            model_path=fmodel.asset_path(), has_object=True, block_gripper=False, n_substeps=20,
            gripper_extra_height=0.22, target_in_the_air=False, target_offset=0.0, obj_range=0.0,
            target_range=0.15, distance_threshold=0.05, reward_type="sparse",
            initial_qpos={k: v[0] if len(v) == 1 else v for k, v in INITIAL_QPOS.items()},
        )

    def _initialize_simulation(self):  # gymnasium-robotics' own, with the model from our spec
        self.model = fmodel.build_spec().compile()
        self.data = mujoco.MjData(self.model)
        self._model_names = self._utils.MujocoModelNames(self.model)
        self._env_setup(initial_qpos=self.initial_qpos)
        self.initial_time = self.data.time
        self.initial_qpos = np.copy(self.data.qpos)
        self.initial_qvel = np.copy(self.data.qvel)

    def _reset_sim(self):  # MujocoFetchEnv._reset_sim with the authors' block placement
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = self.initial_time
        self.data.qpos[:] = self.initial_qpos
        self.data.qvel[:] = self.initial_qvel
        q = self._utils.get_joint_qpos(self.model, self.data, "object0:joint").copy()
        q[:2] = self.initial_gripper_xpos[:2] + OBJECT_OFFSET
        self._utils.set_joint_qpos(self.model, self.data, "object0:joint", q)
        mujoco.mj_forward(self.model, self.data)
        return True

    def authors_step(self, action: np.ndarray) -> None:
        self._set_action(np.clip(action, -1.0, 1.0) * 2.0)
        self._mujoco_step(None)
        self._step_callback()

    def raw_obs(self) -> np.ndarray:
        """Our 34-d layout from gymnasium-robotics' observation (its block velocity is relative)."""
        o = self._get_obs()["observation"]
        robot_q, _ = self._utils.robot_get_obs(self.model, self.data, self._model_names.joint_names)
        grip, block, rel, fingers = o[0:3], o[3:6], o[6:9], o[9:11]
        block_vel, grip_vel, finger_vel = o[14:17], o[20:23], o[23:25]
        return np.concatenate([grip, block, grip_vel, block_vel + grip_vel, fingers, finger_vel, rel, robot_q])


def _expert_rollout(omega, seed=0, nthread=None):
    env = FetchPickPlaceEnv(len(omega), seed, nthread=nthread)
    ro = collect(env, FetchPickPlaceExpert(omega, seed), horizon=HORIZON, act_dim=4,
                 action_low=SPEC.action_low, action_high=SPEC.action_high, seed=seed)
    env.close()
    return ro


@pytest.fixture(scope="module")
def demo_commands_rollout():
    omega, interval = demos.sample_demo_factors(FACTOR_RANGE, demos.DEMO_SEED)
    return omega, interval, _expert_rollout(omega, demos.DEMO_SEED)


# -- the model ------------------------------------------------------------------------------------


def test_table_is_widened_and_its_collision_bounds_are_recompiled():
    wide = fmodel.load_model()
    narrow = mujoco.MjModel.from_xml_path(fmodel.asset_path())
    g = wide.body_geomadr[mujoco.mj_name2id(wide, mujoco.mjtObj.mjOBJ_BODY, "table0")]
    np.testing.assert_array_equal(wide.geom_size[g], [0.25, 0.5, 0.2])
    np.testing.assert_array_equal(narrow.geom_size[g], [0.25, 0.35, 0.2])
    np.testing.assert_array_equal(wide.body_pos[wide.geom_bodyid[g]], [1.3, 0.75, 0.2])
    assert wide.geom_aabb[g, 4] == 0.5 and wide.geom_rbound[g] == pytest.approx(np.linalg.norm([0.25, 0.5, 0.2]))
    # why not edit geom_size in place: the broad-phase bounds stay those of the narrow table
    narrow.geom_size[g] = fmodel.TABLE_HALF_SIZE
    assert narrow.geom_aabb[g, 4] == 0.35 and narrow.geom_rbound[g] < wide.geom_rbound[g]
    # nothing else changed: same sizes, and the goal marker is only made invisible
    assert (wide.nq, wide.nv, wide.nu, wide.ngeom, wide.nmocap) == (narrow.nq, narrow.nv, narrow.nu, narrow.ngeom, 1)
    site = mujoco.mj_name2id(wide, mujoco.mjtObj.mjOBJ_SITE, "target0")
    assert wide.site_rgba[site, 3] == 0.0


def test_block_rests_on_the_widened_part_of_the_table():
    # given the block placed at y = 0.75 + 0.45 (off the narrow table, on the wide one)
    env = FetchPickPlaceEnv(1, nthread=1)
    env.reset()
    _, qpos, qvel = initial_state()
    q = qpos.copy()
    q[env.model.jnt_qposadr[env._ids.object_joint] + 1] = 1.2
    env.set_state(q, qvel)
    z0 = env.obs_raw()[0, 5]
    for _ in range(20):
        env.step(np.zeros((1, 4)))
    # then it stays on the table top
    assert abs(env.obs_raw()[0, 5] - z0) < 1e-3 and z0 == pytest.approx(0.425, abs=2e-3)


# -- parity with gymnasium-robotics ---------------------------------------------------------------


def _expert_actions(y_star, steps=HORIZON, seed=3):
    env = FetchPickPlaceEnv(1, nthread=1)
    ex = FetchPickPlaceExpert([y_star], seed)
    obs, _ = env.reset()
    ex.reset()
    acts = []
    for _ in range(steps):
        a = np.clip(ex.act(obs), -1, 1).astype(np.float64)
        obs, _, _ = env.step(a)
        acts.append(a[0])
    return np.array(acts)


STARTS = [
    ("reset", None, "random"),
    ("reset", None, "expert-0.43"),
    ("reset", None, "expert-1.07"),
    ("block moved", (0.03, -0.04), "random"),
]


@pytest.mark.parametrize("start,offset,actions", STARTS)
def test_same_actions_give_gymnasium_robotics_trajectories(start, offset, actions):
    ref = ReferenceFetch()
    ref.reset(seed=0)
    env = FetchPickPlaceEnv(2, nthread=1)
    env.reset()
    if offset is not None:  # the same moved start in both
        adr = ref.model.jnt_qposadr[mujoco.mj_name2id(ref.model, mujoco.mjtObj.mjOBJ_JOINT, "object0:joint")]
        ref.data.qpos[adr : adr + 2] += offset
        mujoco.mj_forward(ref.model, ref.data)
        env.set_state(ref.data.qpos, ref.data.qvel)
    if actions == "random":
        acts = np.random.default_rng(len(start)).uniform(-1, 1, size=(HORIZON, 4))
    else:
        acts = _expert_actions(float(actions.split("-")[1]))
    np.testing.assert_array_equal(env.qpos[0], ref.data.qpos)
    np.testing.assert_allclose(env.obs_raw()[0], ref.raw_obs(), rtol=0, atol=1e-12)
    worst = 0.0
    for a in acts:
        ref.authors_step(a)
        env.step(np.stack([a, a]))
        np.testing.assert_array_equal(env.qpos[0], ref.data.qpos)
        np.testing.assert_array_equal(env.qvel[0], ref.data.qvel)
        worst = max(worst, np.abs(env.obs_raw()[0] - ref.raw_obs()).max())
    assert worst <= 1e-6  # velocities: J·v summed in another order, ~1e-17
    if actions.startswith("expert"):  # the block really was carried
        assert abs(env.obs_raw()[0, 4] - float(actions.split("-")[1])) < 0.03


def test_reset_matches_gymnasium_robotics_setup():
    ref = ReferenceFetch()
    ref.reset(seed=0)
    t, qpos, qvel = initial_state()
    np.testing.assert_array_equal(qpos, ref.data.qpos)
    np.testing.assert_array_equal(qvel, ref.data.qvel)
    assert t == ref.data.time
    # the authors' numbers: block at ≈ (1.19, 0.75, 0.425), gripper ≈ (1.34, 0.75, 0.555), line ≈ 1.392
    raw = FetchPickPlaceEnv(1, nthread=1).reset()[0][0].astype(np.float64) * OBS_SCALE + OBS_MEAN
    np.testing.assert_allclose(raw[3:6], [1.19, 0.75, 0.425], atol=5e-3)
    np.testing.assert_allclose(raw[0:3], [1.34, 0.75, 0.555], atol=5e-3)
    assert target_x() == pytest.approx(1.392, abs=1e-3)


# -- the env --------------------------------------------------------------------------------------


def test_observation_is_the_raw_one_normalised_with_the_fixed_statistics():
    env = FetchPickPlaceEnv(3, nthread=1)
    obs, info = env.reset()
    obs, reward, info = env.step(np.random.default_rng(0).uniform(-1, 1, (3, 4)))
    assert obs.dtype == np.float32 and obs.shape == (3, 34)
    expected = np.clip((env.obs_raw() - OBS_MEAN) / OBS_SCALE, -OBS_CLIP, OBS_CLIP)
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(info["object_pos"], env.obs_raw()[:, 3:6])
    np.testing.assert_array_equal(reward, -np.abs(info["object_pos"][:, 0] - target_x()))


def test_threaded_stepping_equals_single_threaded():
    acts = np.random.default_rng(5).uniform(-1, 1, size=(30, 9, 4))
    out = []
    for nthread in (1, 2):
        env = FetchPickPlaceEnv(9, nthread=nthread)
        env.reset()
        obs = [env.step(a)[0] for a in acts]
        env.close()
        out.append(np.array(obs))
    np.testing.assert_array_equal(out[0], out[1])


def test_reset_restores_the_start_exactly():
    env = FetchPickPlaceEnv(2, nthread=1)
    first, _ = env.reset()
    for a in np.random.default_rng(1).uniform(-1, 1, size=(15, 2, 4)):
        env.step(a)
    again, _ = env.reset(seed=123)  # deterministic domain: the seed is ignored
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize(
    "actions,match",
    [(np.zeros((3, 4)), r"shape \(2, 4\)"), (np.zeros((2, 3)), r"shape \(2, 4\)"),
     (np.array([[np.nan, 0, 0, 0], [0, 0, 0, 0]]), "NaN or inf")],
)
def test_bad_actions_are_refused(actions, match):
    env = FetchPickPlaceEnv(2, nthread=1)
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match="num_envs must be ≥ 1"):
        FetchPickPlaceEnv(0)
    with pytest.raises(ValueError, match="NaN or inf"):
        FetchPickPlaceExpert([0.5, np.nan], 0)


def test_actions_are_clipped_then_doubled():
    # given actions beyond the box, when stepped, then they act as the clipped ones
    envs = [FetchPickPlaceEnv(1, nthread=1) for _ in range(2)]
    for e in envs:
        e.reset()
    for a in np.random.default_rng(2).uniform(-3, 3, size=(10, 1, 4)):
        o1, _, _ = envs[0].step(a)
        o2, _, _ = envs[1].step(np.clip(a, -1, 1))
        np.testing.assert_array_equal(o1, o2)
    # one full-scale step moves the mocap 0.10 m (0.05 after gymnasium-robotics' scaling, × 2)
    env = FetchPickPlaceEnv(1, nthread=1)
    env.reset()
    before = env._body_pos.copy()
    env.step(np.array([[1.0, 0.0, 0.0, 0.0]]))
    assert env._datas[0].mocap_pos[0, 0] - before[0, 0] == pytest.approx(0.10)


# -- the expert -----------------------------------------------------------------------------------


def test_expert_places_the_block_at_the_commanded_y(demo_commands_rollout):
    omega, _, ro = demo_commands_rollout
    err = measure_factor(ro) - omega
    # measured on the 25 demo commands: mean |err| 0.006 m, max 0.015 m (noise while carrying)
    assert np.mean(np.abs(err)) < 0.01 and np.max(np.abs(err)) < 0.025, err
    assert placed(ro).all()
    assert SPEC.extra_metrics(ro)["success_rate"] == 1.0
    ret = SPEC.normalize_return(ro.returns)
    assert np.all((ret > 0.7) & (ret <= 1.0)), ret


def test_expert_at_the_ends_of_omega_stays_on_the_table():
    ro = _expert_rollout(np.array(FACTOR_RANGE))
    np.testing.assert_allclose(measure_factor(ro), FACTOR_RANGE, atol=0.025)
    assert placed(ro).all()


def test_expert_is_seeded():
    a, b = _expert_rollout(np.array([0.5, 0.9]), seed=4), _expert_rollout(np.array([0.5, 0.9]), seed=4)
    np.testing.assert_array_equal(a.obs, b.obs)
    c = _expert_rollout(np.array([0.5, 0.9]), seed=5)
    assert not np.array_equal(a.acts, c.acts)


def test_a_still_policy_scores_zero():
    env = FetchPickPlaceEnv(2, nthread=1)
    env.reset()
    ret = sum(env.step(np.zeros((2, 4)))[1] for _ in range(HORIZON))
    np.testing.assert_allclose(SPEC.normalize_return(ret), 0.0, atol=0.01)


def test_fixed_statistics_are_those_of_the_demo_states():
    mean, scale = compute_obs_stats()
    assert np.max(np.abs(mean - OBS_MEAN) / OBS_SCALE) < 1e-4  # 6 significant digits
    np.testing.assert_allclose(scale, OBS_SCALE, rtol=1e-5)


def test_a_random_policy_sees_bounded_inputs():
    # the reason for √(var + 0.1): features the expert keeps still stay O(1) for other policies
    env = FetchPickPlaceEnv(8, nthread=1)
    obs, _ = env.reset()
    worst = np.abs(obs).max()
    for a in np.random.default_rng(0).uniform(-1, 1, size=(HORIZON, 8, 4)):
        worst = max(worst, np.abs(env.step(a)[0]).max())
    assert worst <= OBS_CLIP


# -- shipped demos --------------------------------------------------------------------------------


def _shipped() -> bool:
    return demos.demo_file("fetchpickplace") in demos.read_manifest(demos.default_demos_dir())["files"]


@pytest.mark.skipif(not _shipped(), reason="demos not generated yet")
def test_shipped_demos_regenerate_as_shipped():
    # bit for bit on the CPUs tried so far; anywhere, at most another CPU's round-off
    [r] = demos.regenerate(["fetchpickplace"])
    assert r.verdict in ("identical", "round-off"), r.detail


@pytest.mark.skipif(not _shipped(), reason="demos not generated yet")
def test_shipped_demos_match_the_expert(demo_commands_rollout):
    omega, interval, ro = demo_commands_rollout
    d = demos.load("fetchpickplace")
    np.testing.assert_array_equal(d.omega_target, omega)
    np.testing.assert_array_equal(d.interval, interval)
    np.testing.assert_array_equal(d.omega_measured, measure_factor(ro))
    assert d.obs.shape == (25, HORIZON + 1, 34) and d.acts.shape == (25, HORIZON, 4)


# -- a smoke run ----------------------------------------------------------------------------------


def test_gsd_smoke_run_is_scored_under_the_protocol(tmp_path):
    import gsd_bench

    # given GSD with this domain's preset (a short BC warm start, to keep the test quick)
    rec = gsd_bench.evaluate("gsd", domain="fetchpickplace", budget="smoke", out=tmp_path,
                             overrides={"bc_warmstart_steps": "200"})
    # then it trains on its budget and is scored with the domain's metrics
    assert rec["config"]["hidden"] in ([32, 32], (32, 32)) and rec["config"]["obs_norm_mode"] == "authors"
    assert set(rec["recovery_error"]) == {"average", "worst"}
    assert 0.0 <= rec["extra_metrics"]["success_rate"] <= 1.0
    assert np.isfinite(rec["normalized_return"]) and np.isfinite(rec["diagnostics"]["log_q_gain"])
