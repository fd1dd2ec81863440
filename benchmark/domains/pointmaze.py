"""PointMaze: a 2-D point that must reach (2, 0) from (−2, 0) through a waypoint (0, ω).

Paper §4 and App. A; the authors' maze is an open plane (walls disabled).

- state (x, y); action a ∈ [−1, 1]² is a velocity command; x_{t+1} = x_t + 0.2 · a_t; 25 steps.
- expert: a saturated proportional controller that heads for (−1, 0), (0, ω), (1, 0), (2, 0) in
  turn. The command keeps the error's direction and is scaled so that max |a_i| ≤ 1; when a
  waypoint is within one step the step lands on it exactly, so the expert passes through (0, ω).
- factor: the y coordinate where the trajectory first crosses x = 0 (linear interpolation
  between the two states around the crossing); a trajectory that never crosses gets the y of its
  state closest to x = 0. Ω = [−1, 1].
- task return (our definition; the paper gives none): the reward is 0 at every step but the
  last, where it is −‖p_T − (2, 0)‖, so the return is minus the final distance to the goal.
  Normalised over [−4, 0]: 0 for standing still at the start, 1 for ending on the goal. The
  expert scores 1.0 for every ω ∈ Ω. ``success_rate`` (final distance < 0.2) is reported too.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec
from gsd_bench.types import Rollout

STEP_SIZE = 0.2
HORIZON = 25
START = np.array([-2.0, 0.0])
GOAL = np.array([2.0, 0.0])
SUCCESS_RADIUS = 0.2


class PointMazeEnv:
    """``num_envs`` point masses stepped together (pure NumPy, no per-env Python)."""

    def __init__(self, num_envs: int, seed: int | None = None) -> None:
        self.num_envs = int(num_envs)
        self.horizon = HORIZON
        self._pos = np.tile(START, (self.num_envs, 1))
        self._t = 0

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        # Deterministic domain: the seed is accepted for interface uniformity and ignored.
        self._pos = np.tile(START, (self.num_envs, 1))
        self._t = 0
        return self._pos.astype(np.float32), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2), -1.0, 1.0)
        self._pos = self._pos + STEP_SIZE * a
        self._t += 1
        reward = np.zeros(self.num_envs)
        if self._t == HORIZON:
            reward = -np.linalg.norm(self._pos - GOAL, axis=1)
        return self._pos.astype(np.float32), reward, {}


class PointMazeExpert:
    """The waypoint expert for n values of ω at once."""

    def __init__(self, omega: np.ndarray) -> None:
        omega = np.asarray(omega, dtype=np.float64).reshape(-1)
        n = len(omega)
        self.waypoints = np.zeros((n, 4, 2))
        self.waypoints[:, 0] = (-1.0, 0.0)
        self.waypoints[:, 1, 1] = omega
        self.waypoints[:, 2] = (1.0, 0.0)
        self.waypoints[:, 3] = GOAL
        self._index = np.zeros(n, dtype=np.int64)

    def reset(self) -> None:
        self._index[:] = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        pos = np.asarray(obs, dtype=np.float64)
        rows = np.arange(len(pos))
        target = self.waypoints[rows, self._index]
        command = (target - pos) / STEP_SIZE
        scale = np.maximum(1.0, np.abs(command).max(axis=1))
        # Observations are float32: a waypoint exactly one step away can look 1e-7 too far.
        reached = scale <= 1.0 + 1e-5
        scale = np.where(reached, 1.0, scale)
        self._index = np.minimum(self._index + reached, 3)
        return np.clip(command / scale[:, None], -1.0, 1.0).astype(np.float32)


def measure_factor(rollout: Rollout) -> np.ndarray:
    """y where each trajectory first crosses x = 0 (see module docstring)."""
    x = rollout.obs[:, :, 0].astype(np.float64)
    y = rollout.obs[:, :, 1].astype(np.float64)
    crosses = (x[:, :-1] < 0.0) & (x[:, 1:] >= 0.0)
    has = crosses.any(axis=1)
    first = crosses.argmax(axis=1)
    rows = np.arange(len(x))
    x0, x1 = x[rows, first], x[rows, first + 1]
    y0, y1 = y[rows, first], y[rows, first + 1]
    w = np.where(x1 > x0, -x0 / np.where(x1 > x0, x1 - x0, 1.0), 0.0)
    crossing_y = y0 + w * (y1 - y0)
    nearest_y = y[rows, np.abs(x).argmin(axis=1)]
    return np.where(has, crossing_y, nearest_y)


def extra_metrics(rollout: Rollout) -> dict[str, float]:
    final = rollout.obs[:, -1, :2].astype(np.float64)
    return {"success_rate": float(np.mean(np.linalg.norm(final - GOAL, axis=1) < SUCCESS_RADIUS))}


SPEC = DomainSpec(
    id="pointmaze",
    gym_id="gsd_bench/PointMaze-v0",
    factor_name="waypoint y at x = 0",
    factor_range=(-1.0, 1.0),
    horizon=HORIZON,
    return_range=(-4.0, 0.0),
    episodes_per_behavior=1,
    obs_dim=2,
    act_dim=2,
    action_low=np.full(2, -1.0, dtype=np.float32),
    action_high=np.full(2, 1.0, dtype=np.float32),
    budgets={
        "smoke": Budget(tier="smoke", env_steps=4_000, pool_size=100),
        "quick": Budget(tier="quick", env_steps=300_000, pool_size=1500),
        "paper": Budget(tier="paper", env_steps=2_000_000, pool_size=1500),
    },
    make_env=PointMazeEnv,
    make_expert=lambda omega, seed: PointMazeExpert(omega),
    measure_factor=measure_factor,
    extra_metrics=extra_metrics,
    notes="return = −final distance to (2, 0), normalised over [−4, 0]; ω = y at the x = 0 crossing",
)
