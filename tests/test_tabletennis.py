"""TableTennis: ball flight against closed forms, the success detector on hand-made tracks, the
App. E.2 metrics on hand-made values, determinism, and the scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from scipy.integrate import solve_ivp  # noqa: E402

from gsd_bench.domains.tabletennis import SPEC, command_for, measure_factor, pool_metrics  # noqa: E402
from gsd_bench.domains.tabletennis.ball import (  # noqa: E402
    BALL_MASS, DRAG_K, GRAVITY, TABLE_RESTITUTION, TABLE_Z, BALL_RADIUS,
)
from gsd_bench.domains.tabletennis.env import TableTennisEnv  # noqa: E402
from gsd_bench.evaluator import rollout_pool  # noqa: E402
from gsd_bench.domains.tabletennis.metrics import entropy_of, latent_metrics  # noqa: E402
from gsd_bench.domains.tabletennis.success import (  # noqa: E402
    NO_RETURN_HEIGHT, ReturnTracker, return_height, return_index, successful,
)
from gsd_bench.metrics import KNN_FLOOR  # noqa: E402
from gsd_bench.rollout import collect  # noqa: E402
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
    assert entropy_of(v, m=101) == pytest.approx(np.mean(np.log(d)))
    assert entropy_of(np.full(80, 1.5)) == pytest.approx(np.log(KNN_FLOOR))  # ties floored
    assert entropy_of(np.array([1.5])) == pytest.approx(np.log(KNN_FLOOR))  # nothing to spread
    assert entropy_of(np.linspace(1, 2, 80)) > entropy_of(np.linspace(1, 1.1, 80))


def test_latent_metrics_follow_app_e2():
    success = np.array([[1, 1, 1, 0, 0], [1, 1, 0, 0, 0], [1, 1, 1, 1, 1], [0, 0, 0, 0, 0]], dtype=bool)
    height = np.array([[1.2, 1.4, 1.6, 9.0, 9.0], [1.0] * 5, [1.8] * 5, [1.0] * 5])
    m = latent_metrics(success, height)
    assert m["success_rate"] == 0.5  # ≥ 3 of 5: latents 0 and 2
    assert m["knn_entropy"] == pytest.approx(np.log(abs(1.4 - 1.8)))  # means 1.4 and 1.8, K lowered to 1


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


def test_expert_returns_every_style_and_height_grows_with_the_command():
    # given commands from push to lob, when the expert strokes, then the returns succeed and rise
    cmd = command_for(np.linspace(1.25, 1.85, 4))
    ro = collect(TableTennisEnv(len(cmd), 0), SPEC.make_expert(cmd, 0), horizon=SPEC.horizon, act_dim=7,
                 action_low=SPEC.action_low, action_high=SPEC.action_high, seed=0)
    assert successful(ro.info["ball_pos"]).all()
    np.testing.assert_array_equal(ro.returns, 1.0)  # the env's online reward agrees
    h = measure_factor(ro)
    assert np.all(np.diff(h) > 0), h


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
    assert m["knn_entropy"] == pytest.approx(np.log(KNN_FLOOR))  # one successful latent


def test_the_evaluator_hands_the_pool_metrics_all_episodes():
    _, _, extra = rollout_pool(SPEC, Still(), 2, seed=0, who="still arm")
    assert extra == {"success_rate": 0.0, "knn_entropy": pytest.approx(np.log(KNN_FLOOR))}
