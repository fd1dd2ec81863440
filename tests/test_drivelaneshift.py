"""DriveLaneshift: parity with highway-env, determinism, the expert, the shipped demos."""

import numpy as np
import pytest

from gsd_bench import demos
from gsd_bench.domains import get_domain
from gsd_bench.domains import drivelaneshift as D
from gsd_bench.rollout import collect
from gsd_bench.types import Rollout

highway_env = pytest.importorskip("highway_env")
from highway_env import utils  # noqa: E402
from highway_env.road.road import Road, RoadNetwork  # noqa: E402
from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

SPEC = get_domain("drivelaneshift")
T_PARITY = 120  # policy steps per parity sequence


def _sequences() -> dict[str, np.ndarray]:
    """Action sequences (T, 2) exercising every branch of the dynamics."""
    rng = np.random.default_rng(7)
    T = T_PARITY
    seqs = {}
    for i in range(3):  # uniform random: leaves the road within a few seconds
        seqs[f"random{i}"] = rng.uniform(-1, 1, (T, 2))
    walk = np.cumsum(rng.normal(0, 0.05, (T, 2)), axis=0)  # smooth random drive
    seqs["random_walk"] = np.clip(walk + [0.3, 0.0], -1, 1)
    s = np.zeros((T, 2))
    s[:, 0] = 1.0  # full throttle straight ahead: rear-end crash, then both cars brake
    seqs["rear_end_crash"] = s
    s = np.zeros((T, 2))
    s[:, 0] = 0.5  # lane change left, then full throttle up to (and over) 40 m/s
    s[3:6, 1], s[6:9, 1] = -0.15, 0.15
    seqs["lane_change_speed_limit"] = s
    # change lanes (steering recorded from the expert's lane controller in our env), draw
    # alongside, then swerve right into the other car; replayed open-loop in both simulators
    env = D.DriveLaneshiftEnv(1)
    env.reset()
    s = np.zeros((T, 2))
    s[:, 0] = 0.6
    for t in range(T):
        s[t, 1] = 0.3 if 30 <= t < 33 else D.lateral_steering(env.y[:, 0], env.h[:, 0], env.v[:, 0], 0.0)[0]
        env.step(s[t:t + 1])
    seqs["side_crash"] = s
    s = np.zeros((T, 2))
    s[:, 0] = 0.2  # drift off the left edge of the road
    s[:5, 1] = -0.3
    seqs["off_road_left"] = s
    s = np.zeros((T, 2))
    s[:, 0] = -1.0  # brake into reverse, past −40 m/s and off the start of the road
    s[40:43, 1] = 0.05
    seqs["reverse"] = s
    return seqs


SEQS = _sequences()


def _highway_env_run(actions: np.ndarray) -> dict[str, np.ndarray]:
    """highway-env's own Road and Vehicle kinematics, driven like AbstractEnv._simulate."""
    road = Road(network=RoadNetwork.straight_road_network(2, speed_limit=30), np_random=np.random.RandomState(0))
    ego = Vehicle(road, list(D.EGO_START[:2]), D.EGO_START[2], D.EGO_START[3])
    other = Vehicle(road, list(D.OTHER_START[:2]), D.OTHER_START[2], D.OTHER_START[3])
    road.vehicles = [ego, other]
    rows, flags = [], []
    for a in np.clip(actions, -1, 1):
        ego.act({
            "acceleration": utils.lmap(a[0], [-1, 1], D.ACCELERATION_RANGE),
            "steering": utils.lmap(a[1], [-1, 1], D.STEERING_RANGE),
        })
        for _ in range(D.FRAMES):
            road.act()
            road.step(1 / D.SIM_FREQ)
        rows.append([*ego.position, ego.heading, ego.speed, *other.position, other.heading, other.speed])
        flags.append([ego.crashed, other.crashed, ego.on_road, ego.lane_index[2]])
    return {"state": np.array(rows), "flags": np.array(flags, dtype=np.int64)}


def _our_run(actions: np.ndarray) -> dict[str, np.ndarray]:
    """Our batched env, all sequences at once; actions (n, T, 2)."""
    env = D.DriveLaneshiftEnv(len(actions))
    env.reset()
    rows, flags = [], []
    for t in range(actions.shape[1]):
        _, _, info = env.step(actions[:, t])
        rows.append(np.concatenate([env.x[:, :1], env.y[:, :1], env.h[:, :1], env.v[:, :1],
                                    env.x[:, 1:], env.y[:, 1:], env.h[:, 1:], env.v[:, 1:]], axis=1))
        flags.append(np.stack([env.crashed[:, 0], env.crashed[:, 1], info["on_road"], info["lane"]], axis=1))
    return {"state": np.stack(rows, axis=1), "flags": np.stack(flags, axis=1).astype(np.int64)}


def test_parity_with_highway_env_kinematics():
    names = list(SEQS)
    ours = _our_run(np.stack([SEQS[k] for k in names]))
    covered = {"crash": False, "off_road": False, "left_lane": False, "over_max_speed": False, "reverse": False}
    for i, name in enumerate(names):
        ref = _highway_env_run(SEQS[name])
        err = np.abs(ref["state"] - ours["state"][i]).max()
        assert err < 1e-6, f"{name}: max state error {err}"
        np.testing.assert_array_equal(ref["flags"], ours["flags"][i], err_msg=name)
        covered["crash"] |= bool(ref["flags"][:, 0].any())
        covered["off_road"] |= bool((ref["flags"][:, 2] == 0).any())
        covered["left_lane"] |= bool((ref["flags"][:, 3] == 0).any())
        covered["over_max_speed"] |= bool((ref["state"][:, 3] > D.MAX_SPEED).any())
        covered["reverse"] |= bool((ref["state"][:, 3] < D.MIN_SPEED).any())
    assert all(covered.values()), covered
    assert ours["flags"][names.index("side_crash"), -1, 0] == 1
    assert ours["flags"][names.index("rear_end_crash"), -1, 0] == 1
    assert ours["flags"][names.index("lane_change_speed_limit"), :, 0].sum() == 0


def test_parity_with_highway_env_gym_env():
    """Through highway-v0 itself (its _simulate loop, ContinuousAction, Kinematics observation)."""
    hw = D.make_highway_env()
    hw.reset(seed=0)
    hw_obs = D.install_scenario(hw).ravel()
    env = D.DriveLaneshiftEnv(1)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[0], hw_obs)
    for name in ("random_walk", "side_crash"):
        hw.reset(seed=0)
        D.install_scenario(hw)
        env.reset()
        u = hw.unwrapped
        for a in SEQS[name]:
            hw_obs, hw_r, *_ = u.step(a.astype(np.float64))
            obs, r, info = env.step(a[None])
            ours = obs[0].astype(np.float64)
            if np.linalg.norm(u.road.vehicles[1].position - u.vehicle.position) >= u.PERCEPTION_DISTANCE:
                ours[8:] = 0.0  # highway-env stops seeing the other car beyond 200 m
            np.testing.assert_allclose(ours, hw_obs.ravel(), rtol=1e-6, atol=1e-6, err_msg=name)
            assert bool(info["crashed"][0]) == u.vehicle.crashed
            assert bool(info["on_road"][0]) == u.vehicle.on_road


def test_reward_terms():
    env = D.DriveLaneshiftEnv(3)
    env.reset()
    env.y[1, 0] = 0.0  # in the left lane
    env.v[1, 0] = 30.0  # at the target speed (zero throttle keeps it)
    env.y[2, 0] = 7.0  # off the road
    _, r, info = env.step(np.zeros((3, 2)))
    assert np.array_equal(info["on_road"], [True, True, False])
    assert np.array_equal(info["lane"], [1, 0, 1])
    speed_term = 1 - np.clip(np.abs(info["ego_speed"] - 30) / 5, 0, 1)
    np.testing.assert_allclose(r, info["on_road"] + 1 + (info["lane"] == 0) + speed_term)
    np.testing.assert_allclose(r, [2.0, 4.0, 1.0])


def _random_rollout(seed: int, n: int = 8) -> Rollout:
    rng = np.random.default_rng(5)

    class Random:
        def reset(self):
            pass

        def act(self, obs):
            return rng.uniform(-1, 1, (len(obs), 2)).astype(np.float32)

    env = SPEC.make_env(n, seed)
    return collect(env, Random(), horizon=SPEC.horizon, act_dim=2, action_low=SPEC.action_low,
                   action_high=SPEC.action_high, seed=seed)


def test_determinism_and_protocol():
    a, b = _random_rollout(0), _random_rollout(0)
    c = _random_rollout(123)  # deterministic domain: the seed changes nothing
    for ro in (b, c):
        np.testing.assert_array_equal(a.obs, ro.obs)
        np.testing.assert_array_equal(a.rewards, ro.rewards)
        for k in a.info:
            np.testing.assert_array_equal(a.info[k], ro.info[k])
    assert a.obs.dtype == np.float32 and a.obs.shape == (8, SPEC.horizon + 1, SPEC.obs_dim)
    assert set(a.info) == {"gap", "ego_y", "ego_speed", "lane", "on_road", "crashed"}
    assert all(v.shape[:2] == (8, SPEC.horizon + 1) for v in a.info.values())
    env = SPEC.make_env(4, None)
    obs, info = env.reset(seed=1)
    assert obs.shape == (4, SPEC.obs_dim) and obs.dtype == np.float32
    obs2, rew, info2 = env.step(np.full((4, 2), 5.0))  # out-of-box actions are clipped
    env.reset()
    obs3, rew3, _ = env.step(np.ones((4, 2)))
    np.testing.assert_array_equal(obs2, obs3)
    assert rew.shape == (4,) and set(info2) == set(info)


def test_measure_factor_fallback_and_metrics():
    class Keep:  # stay in the right lane at 25 m/s: never shifts
        def reset(self):
            pass

        def act(self, obs):
            return np.zeros((len(obs), 2), np.float32)

    ro = collect(SPEC.make_env(2, 0), Keep(), horizon=SPEC.horizon, act_dim=2,
                 action_low=SPEC.action_low, action_high=SPEC.action_high, seed=0)
    np.testing.assert_allclose(SPEC.measure_factor(ro), 50.0)  # the (constant) minimum gap
    m = SPEC.extra_metrics(ro)
    assert m == {"crash_rate": 0.0, "left_lane_at_end_rate": 0.0, "offroad_rate": 0.0, "shift_rate": 0.0}


def _expert_rollout(omega: np.ndarray) -> Rollout:
    return collect(SPEC.make_env(len(omega), 0), SPEC.make_expert(omega, 0), horizon=SPEC.horizon, act_dim=2,
                   action_low=SPEC.action_low, action_high=SPEC.action_high, seed=0, who="expert")


OMEGA_GRID = np.linspace(*D.FACTOR_RANGE, 73)


def test_expert_tracks_factor_and_scores():
    ro = _expert_rollout(OMEGA_GRID)
    err = np.abs(SPEC.measure_factor(ro) - OMEGA_GRID)
    assert err.max() < 1e-3, err.max()  # measured: max 3e-6 m, mean 1e-6 m
    from_obs = SPEC.measure_factor(Rollout(obs=ro.obs, acts=ro.acts, rewards=ro.rewards))
    assert np.abs(from_obs - OMEGA_GRID).max() < 1e-3  # without the info arrays
    ret = SPEC.normalize_return(ro.returns)
    assert ret.min() > 0.85 and ret.mean() > 0.95, (ret.min(), ret.mean())  # measured 0.873 / 0.976
    m = SPEC.extra_metrics(ro)
    assert m["crash_rate"] == 0.0 and m["offroad_rate"] == 0.0 and m["left_lane_at_end_rate"] == 1.0
    final_speed = ro.info["ego_speed"][:, -1]
    np.testing.assert_allclose(final_speed, D.TARGET_SPEED, atol=0.05)


def test_factor_range_midpoints_match_paper():
    from gsd_bench.splits import intervals

    mid = intervals(SPEC.factor_range).mean(axis=1)
    np.testing.assert_allclose(mid, [10.92, 18.28, 25.62, 32.91, 40.27], atol=0.035)


def test_shipped_demos_regenerate_as_shipped():
    [r] = demos.regenerate(["drivelaneshift"])  # bit for bit on the CPUs tried so far
    assert r.verdict in ("identical", "round-off"), r.detail
    ds = demos.load("drivelaneshift")
    assert ds.obs.shape == (25, SPEC.horizon + 1, SPEC.obs_dim)
    np.testing.assert_allclose(ds.omega_measured, ds.omega_target, atol=1e-3)
