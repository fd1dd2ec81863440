"""TableTennis: ball flight against closed forms and against the expert's model, the arm's motor,
the success detector on hand-made tracks, the App. E.2 metrics on hand-made values, determinism,
and the scripted expert's precision."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from scipy.integrate import solve_ivp  # noqa: E402

from gsd_bench.domains.tabletennis import (  # noqa: E402
    CALIBRATION, FACTOR_RANGE, SPEC, command_for, measure_factor, pool_metrics,
)
from gsd_bench.domains.tabletennis import calibration  # noqa: E402
from gsd_bench.domains.tabletennis import expert as tt_expert  # noqa: E402
from gsd_bench.domains.tabletennis.ball import (  # noqa: E402
    BALL_MASS, CONTROL_DT, DRAG_K, GRAVITY, TABLE_RESTITUTION, TABLE_Z, BALL_RADIUS, flight,
)
from gsd_bench.domains.tabletennis.env import ARM_JOINTS, TableTennisEnv  # noqa: E402
from gsd_bench.evaluator import rollout_pool  # noqa: E402
from gsd_bench.domains.tabletennis.metrics import entropy_of, latent_metrics, sample_size_correction  # noqa: E402
from gsd_bench.domains.tabletennis.success import (  # noqa: E402
    NO_RETURN_HEIGHT, ReturnTracker, return_height, return_index, successful,
)
from gsd_bench.metrics import KNN_FLOOR, knn_entropy  # noqa: E402
from gsd_bench.rollout import collect  # noqa: E402
from gsd_bench.splits import intervals  # noqa: E402
from gsd_bench.types import Rollout  # noqa: E402


class Still:
    def reset(self):
        pass

    def act(self, obs):
        return np.zeros((len(obs), 7))


def _free_flight(drag: bool, steps: int = 30):
    # given a ball launched away from the table (over the far end, +x), clear of everything
    env = TableTennisEnv(1, 0, drag=drag)
    p0, v0 = np.array([1.6, 0.0, 1.5]), np.array([3.0, 0.5, 2.0])
    env.reset_to(p0, v0)
    track = [env._ball[0].copy()]
    for _ in range(steps):
        _, _, info = env.step(np.zeros((1, 7)))
        track.append(info["ball_pos"][0])
    return p0, v0, np.arange(steps + 1) * 0.01, np.array(track)


def test_flight_without_drag_is_the_parabola():
    p0, v0, t, track = _free_flight(drag=False)
    closed = p0 + v0 * t[:, None] + 0.5 * np.array([0, 0, -GRAVITY]) * t[:, None] ** 2
    # semi-implicit Euler at 2 ms lags the parabola by g·dt·t/2 ≤ 3 mm over 0.3 s
    np.testing.assert_allclose(track, closed, atol=4e-3)


def test_flight_with_drag_follows_the_drag_ode():
    p0, v0, t, track = _free_flight(drag=True)

    def rhs(_, y):
        v = y[3:]
        return np.concatenate([v, [0, 0, -GRAVITY] - DRAG_K / BALL_MASS * np.linalg.norm(v) * v])

    sol = solve_ivp(rhs, (0, t[-1]), np.concatenate([p0, v0]), t_eval=t, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(track, sol.y[:3].T, atol=4e-3)
    drag_free = p0 + v0 * t[:, None] + 0.5 * np.array([0, 0, -GRAVITY]) * t[:, None] ** 2
    assert np.abs(track - drag_free).max() > 0.02  # the drag is really there (≈ 3 cm over 0.3 s)


def test_table_bounce_has_the_table_restitution():
    env = TableTennisEnv(1, 0, drag=False)
    env.reset_to([0.5, 0.3, TABLE_Z + 0.3], [0.0, 0.0, 0.0])
    z = [env._ball[0, 2]]
    for _ in range(60):
        _, _, info = env.step(np.zeros((1, 7)))
        z.append(info["ball_pos"][0, 2])
    z = np.array(z)
    rebound = z[np.argmin(z):].max() - (TABLE_Z + BALL_RADIUS)
    # rebound height / drop height = e²
    assert rebound / 0.3 == pytest.approx(TABLE_RESTITUTION**2, abs=0.05)


def _track(points, steps=120):
    """A hand-made (1, steps + 1, 3) track through the given (step, x, y, z) key points."""
    k = np.array([p[0] for p in points])
    return np.stack([np.interp(np.arange(steps + 1), k, [p[d] for p in points]) for d in (1, 2, 3)], axis=1)[None]


RETURN = _track([(0, 1.6, 0, 1.0), (40, -1.5, 0, 1.05), (70, 0.0, 0, 1.30), (100, 1.0, 0, 0.8), (120, 1.4, 0, 0.9)])
NET = _track([(0, 1.6, 0, 1.0), (40, -1.5, 0, 1.05), (70, -0.01, 0, 0.85), (80, -0.3, 0, 0.78), (120, -0.8, 0, 0.8)])
LONG = _track([(0, 1.6, 0, 1.0), (40, -1.5, 0, 1.05), (60, 0.5, 0, 1.4), (80, 2.0, 0, 1.0), (120, 3.0, 0, 0.0)])
WIDE = _track([(0, 1.6, 0, 1.0), (40, -1.5, 0, 1.05), (70, 0.0, 0.9, 1.2), (120, 1.0, 1.5, 0.8)])
NONE = _track([(0, 1.6, 0, 1.0), (40, -1.5, 0, 1.05), (120, -4.0, 0, -1.0)])
LATE = _track([(0, 1.6, 0, 1.0), (100, -1.5, 0, 1.05), (120, -1.0, 0, 1.2)])


@pytest.mark.parametrize("track,ok", [(RETURN, True), (NET, False), (LONG, False), (WIDE, False), (NONE, False),
                                      (LATE, False)], ids=["return", "net", "long", "wide", "none", "late"])
def test_success_detector_on_hand_made_tracks(track, ok):
    assert successful(track)[0] == ok
    tracker = ReturnTracker(1)
    tracker.reset(track[:, 0])
    assert sum(tracker.update(track[:, t]).sum() for t in range(1, track.shape[1])) == int(ok)


def test_factor_is_the_return_apex():
    assert return_index(RETURN)[0] == 40
    assert return_height(RETURN)[0] == pytest.approx(1.30)
    assert return_height(NONE)[0] == NO_RETURN_HEIGHT


def test_entropy_on_hand_made_values():
    v = np.arange(101, dtype=float) * 0.01  # evenly spaced: the 50th neighbour is 0.25–0.50 away
    from scipy.spatial import cKDTree
    d = cKDTree(v[:, None]).query(v[:, None], k=51)[0][:, 50]
    assert entropy_of(v, m=101) == np.mean(np.log(d))  # M = m, K = 50: Eq. 8 itself, no correction
    many = np.random.default_rng(3).uniform(1, 2, 150)
    assert entropy_of(many) == knn_entropy(many[np.sort(np.random.default_rng(0).choice(150, 100, replace=False))], 50)
    # ties are floored; the correction for M = 80 (K = 40) is added to the floor
    assert entropy_of(np.full(80, 1.5)) == pytest.approx(np.log(KNN_FLOOR) + sample_size_correction(80, 40))
    assert entropy_of(np.array([1.5])) is None  # nothing to spread: undefined
    assert entropy_of(np.array([])) is None
    assert entropy_of(np.linspace(1, 2, 80)) > entropy_of(np.linspace(1, 1.1, 80))


@pytest.mark.parametrize("draw", [
    lambda rng, m: rng.uniform(1.0, 2.0, m),
    lambda rng, m: rng.normal(1.5, 0.2, m),
    lambda rng, m: np.where(rng.random(m) < 0.5, rng.normal(1.2, 0.05, m), rng.normal(1.9, 0.05, m)),
], ids=["uniform", "normal", "two-cluster"])
def test_fewer_successful_latents_score_like_the_papers_hundred(draw):
    # given heights from one distribution, when only M < 100 latents succeed, then Eq. 8 with
    # K = 50 reads too high, and the corrected estimate agrees with Eq. 8 over the paper's 100
    rng = np.random.default_rng(0)
    reps = 300
    paper = np.mean([knn_entropy(draw(rng, 100), 50) for _ in range(reps)])
    for m in (20, 56, 80):
        kept_k = np.mean([knn_entropy(draw(rng, m), min(50, m - 1)) for _ in range(reps)])
        fixed = np.mean([entropy_of(draw(rng, m)) for _ in range(reps)])
        assert abs(fixed - paper) < 0.1, (m, fixed, paper)
        if m < 80:
            assert kept_k - paper > 0.1, (m, kept_k, paper)  # the bias the correction removes
    assert sample_size_correction(100, 50) == 0.0


def test_latent_metrics_follow_app_e2():
    success = np.array([[1, 1, 1, 0, 0], [1, 1, 0, 0, 0], [1, 1, 1, 1, 1], [0, 0, 0, 0, 0]], dtype=bool)
    height = np.array([[1.2, 1.4, 1.6, 9.0, 9.0], [1.0] * 5, [1.8] * 5, [1.0] * 5])
    m = latent_metrics(success, height)
    assert m["success_rate"] == 0.5  # ≥ 3 of 5: latents 0 and 2
    # means 1.4 and 1.8: M = 2, K = 1, corrected to M = 100, K = 50
    assert m["knn_entropy"] == pytest.approx(np.log(abs(1.4 - 1.8)) + sample_size_correction(2, 1))


def test_same_seed_same_episode_and_seeds_differ():
    def obs(seed):
        return collect(TableTennisEnv(2, 0), Still(), horizon=60, act_dim=7, action_low=SPEC.action_low,
                       action_high=SPEC.action_high, seed=seed)

    a, b, c = obs(3), obs(3), obs(4)
    np.testing.assert_array_equal(a.obs, b.obs)
    assert not np.array_equal(a.obs, c.obs)


def test_a_still_arm_returns_nothing():
    ro = collect(TableTennisEnv(3, 0), Still(), horizon=SPEC.horizon, act_dim=7, action_low=SPEC.action_low,
                 action_high=SPEC.action_high, seed=0)
    assert ro.returns.sum() == 0 and np.all(measure_factor(ro) == NO_RETURN_HEIGHT)


def _still_tracks(n: int, seed: int, steps: int):
    """(env, noisy observed ball (n, steps + 1, 3), true ball (n, steps + 1, 3)) of a still arm."""
    env = TableTennisEnv(n, 0)
    obs, info = env.reset(seed=seed)
    seen, true = [obs[:, 7:]], [info["ball_pos"]]
    for _ in range(steps):
        obs, _, info = env.step(np.zeros((n, 7)))
        seen.append(obs[:, 7:])
        true.append(info["ball_pos"])
    return env, np.stack(seen, axis=1).astype(np.float64), np.stack(true, axis=1)


def test_the_flight_model_is_bullets_ball_through_the_bounce():
    # given launches whose bounces fall at different phases of the 2 ms physics step, when the
    # env flies them and the model integrates the same launches, then the tracks agree to round-off
    # (with Bullet's default contact settings the bounce's restitution scattered by ±0.04)
    env, _, true = _still_tracks(8, 11, 70)
    pos, vel = env.launch_state()
    model, _ = flight(pos, vel, 70 * 5)
    assert true[:, :, 2].min() < TABLE_Z + BALL_RADIUS + 0.01  # the tracks do include the bounce
    np.testing.assert_allclose(true, model[:, ::5], atol=1e-9)


def test_a_constant_action_moves_the_joints_at_its_rate():
    # given a constant joint displacement per step, after a two-step transient each step moves the
    # joints by exactly that, and the joints end each step still moving at its rate (the motor
    # target moves with the feed-forward: no saw-tooth within the step)
    env = TableTennisEnv(1, 0)
    obs, _ = env.reset(seed=0)
    a = np.array([[0.03, 0.03, 0.03, -0.03, 0.03, 0.03, 0.03]])
    q = [obs[0, :7].astype(np.float64)]
    for _ in range(6):
        obs, _, _ = env.step(a)
        q.append(obs[0, :7].astype(np.float64))
    np.testing.assert_allclose(np.diff(q, axis=0)[3:], np.repeat(a, 3, axis=0), atol=1e-4)
    cl = env._clients[0]
    velocity = np.array([s[1] for s in cl.c.getJointStates(cl.arms[0], ARM_JOINTS)])
    np.testing.assert_allclose(velocity, a[0] / CONTROL_DT, rtol=5e-3)


def test_the_closed_loop_refit_predicts_the_hit_better():
    # given a still arm's noisy ball observations, when the expert re-estimates the launch just
    # before its swing from every observation before the bounce, then it predicts where and when
    # the ball crosses the striking plane far better than its first estimate from 16 observations
    _, seen, true = _still_tracks(16, 5, 80)
    k = np.argmax(true[:, :, 0] <= tt_expert.X_HIT, axis=1)
    rows = np.arange(len(k))
    f = (true[rows, k - 1, 0] - tt_expert.X_HIT) / (true[rows, k - 1, 0] - true[rows, k, 0])
    z_true, k_true = true[rows, k - 1, 2] + f * (true[rows, k, 2] - true[rows, k - 1, 2]), k - 1 + f
    pos, vel = tt_expert.fit_launch(seen[:, :tt_expert.WATCH + 1])
    k0, p0, _ = tt_expert.predict_hit(pos, vel, 150)
    k1, p1, _ = tt_expert.predict_hit(*tt_expert.refit(seen[:, :59], pos, vel), 150)
    assert np.abs(p1[:, 2] - z_true).max() < 0.004
    assert np.abs(k1 - k_true).max() < 0.25  # 2.5 ms
    assert np.abs(k1 - k_true).max() < 0.5 * np.abs(k0 - k_true).max()


def test_the_calibration_covers_omega_and_is_monotone():
    cmd, measured = map(np.asarray, CALIBRATION)
    assert cmd.shape == measured.shape and np.all(np.diff(cmd) > 0) and np.all(np.diff(measured) > 0)
    assert measured[0] < FACTOR_RANGE[0] and measured[-1] > FACTOR_RANGE[1]  # no clamped command in Ω
    np.testing.assert_allclose(np.interp(command_for(measured), cmd, measured), measured)


@pytest.mark.slow
def test_the_stored_calibration_is_what_the_sweep_measures():
    assert calibration.table() == CALIBRATION


def test_expert_lands_in_each_interval_with_every_style():
    # given the expert commanded at each interval's midpoint (push at I1 to lob at I5) over two
    # launches, when it strokes, then every return succeeds and lands within 3 cm of the wanted
    # height, inside its interval, higher for every higher command
    iv = intervals(FACTOR_RANGE)
    wanted = np.tile(iv.mean(axis=1), 2)
    ro = collect(TableTennisEnv(len(wanted), 0), SPEC.make_expert(command_for(wanted), 0), horizon=SPEC.horizon,
                 act_dim=7, action_low=SPEC.action_low, action_high=SPEC.action_high, seed=3)
    assert successful(ro.info["ball_pos"]).all()
    np.testing.assert_array_equal(ro.returns, 1.0)  # the env's online reward agrees
    h = measure_factor(ro)
    assert np.abs(h - wanted).max() < 0.03, h - wanted
    lo, hi = np.tile(iv[:, 0], 2), np.tile(iv[:, 1], 2)
    assert np.all((h >= lo) & (h <= hi)), h
    assert np.all(np.diff(h.reshape(2, 5), axis=1) > 0), h


def test_the_expert_is_deterministic_given_the_seed():
    def acts(seed):
        cmd = command_for(np.array([1.3, 1.8]))
        return collect(TableTennisEnv(2, 0), SPEC.make_expert(cmd, 0), horizon=SPEC.horizon, act_dim=7,
                       action_low=SPEC.action_low, action_high=SPEC.action_high, seed=seed)

    a, b, c = acts(4), acts(4), acts(5)
    np.testing.assert_array_equal(a.acts, b.acts)
    np.testing.assert_array_equal(a.obs, b.obs)
    assert not np.array_equal(a.acts, c.acts)  # another launch, another stroke


def test_shipped_demos_regenerate_as_shipped():
    # Bullet and NumPy round differently on some CPU kinds (here: ≈ 2e-8 m of apex height on an
    # AVX-512 AMD EPYC); anywhere, no more than that kind of difference.
    from gsd_bench import demos

    [r] = demos.regenerate(["tabletennis"])
    assert r.verdict in ("identical", "round-off"), r.detail


def test_bad_actions_are_refused():
    env = TableTennisEnv(2, 0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 7)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full((2, 7), np.nan))


def _episode(*tracks):
    """A rollout whose copies follow the given hand-made (1, T + 1, 3) tracks."""
    track = np.concatenate(tracks, axis=0)
    n, t1 = track.shape[:2]
    return Rollout(obs=np.zeros((n, t1, 10)), acts=np.zeros((n, t1 - 1, 7)), rewards=np.zeros((n, t1 - 1)),
                   info={"ball_pos": track})


def test_pool_metrics_score_latents_over_their_five_episodes():
    # given latent 0 returning in 3 of 5 episodes and latent 1 in 2 of 5, when the pool is scored,
    # then only latent 0 succeeds (a per-episode average would give both 0.5)
    episodes = [_episode(RETURN, RETURN), _episode(RETURN, NET), _episode(RETURN, RETURN),
                _episode(NET, NET), _episode(WIDE, NET)]
    m = pool_metrics(episodes)
    assert m["success_rate"] == 0.5
    assert "knn_entropy" not in m  # one successful latent: entropy undefined, left out


def test_the_evaluator_hands_the_pool_metrics_all_episodes():
    _, _, extra = rollout_pool(SPEC, Still(), 2, seed=0, who="still arm")
    assert extra == {"success_rate": 0.0}  # no successful latent: no entropy


@pytest.mark.parametrize("split", ["interpolation", "extrapolation"])
def test_the_preset_builds_every_online_method(split):
    import dataclasses

    from gsd_bench.methods import configs
    from gsd_bench.plugins import load_method_class

    fields = set()
    for name in ("ig", "ig-lipz", "ig-con", "ig-condist", "ig-condist-lipz", "gsd"):
        cls = load_method_class(name)
        preset, values = configs.preset_values(cls.Config, cls.method_id, "tabletennis", split)
        cfg = cls.Config(**values)
        assert preset == f"tabletennis/{split}"
        assert cfg.hidden == (100, 100) and cfg.obs_norm and cfg.init_log_std == -5.0 and cfg.policy_lr == 1e-4
        assert cfg.update_interval // SPEC.horizon == 50
        fields |= {f.name for f in dataclasses.fields(cls.Config)}
    assert configs.domain_level_keys("tabletennis") <= fields
