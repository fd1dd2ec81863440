"""The scripted, batched overtaking expert (``DriveLaneshiftExpert``).

Lateral: a cascaded P controller (lateral position → heading command, capped at 0.08 rad →
heading rate → steering; the scheme of highway-env's ``ControlledVehicle.steering_control``, gains
retuned for 5 Hz actions) — the paper's "PD"; a lane change crosses the boundary about 1 s after
it starts. Longitudinal: a P speed controller, 32 m/s while closing in in the right lane. At every
policy step before the crossing the expert predicts, with an internal copy of the dynamics
(``kinematics``), the headway at which a lane change started now would cross y = 2 for each
constant acceleration on a grid over [−5, 5] m/s², and interpolates the acceleration a* that
makes it ω. It starts the lane change once a* ≤ 1.5 m/s², then applies a* (re-solved every step)
until it crosses, and finally settles at 30 m/s in the left lane. Measured over Ω:
|ω_measured − ω| ≤ 4e-6 m (float32 observations are the limit), no crashes, normalised return
0.87–1.08 (mean 0.98; the best return, 200, exceeds the paper's 175 bound). No calibration
(``demo_omegas``) is needed.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.domains.drivelaneshift.env import (
    OBS_DVX,
    OBS_DVY,
    OBS_DX,
    OBS_HEADING,
    OBS_OTHER_HEADING,
    OBS_VX,
    OBS_VY,
    OBS_X,
    OBS_Y,
    TARGET_SPEED,
)
from gsd_bench.domains.drivelaneshift.kinematics import (
    ACCELERATION_RANGE,
    FRAMES,
    HALF_LENGTH,
    LANE_BOUNDARY_Y,
    LANE_WIDTH,
    LEFT_LANE,
    LENGTH,
    RIGHT_LANE,
    STEERING_RANGE,
    bicycle_euler,
    clip_actions,
    lmap,
    wrap_to_pi,
)

K_LATERAL = 1.2  # [1/s] lateral position -> lateral speed command
K_HEADING = 3.5  # [1/s] heading error -> heading rate command
MAX_HEADING = 0.08  # [rad] heading command limit during a lane change
K_SPEED = 2.5  # [1/s] speed error -> acceleration command
APPROACH_SPEED = 32.0  # [m/s] speed while closing in, in the right lane
TRIGGER_ACCEL = 1.5  # [m/s²] start the lane change once the solved acceleration is below this
LOOKAHEAD = 12  # policy steps simulated ahead when solving for the acceleration
ACCEL_GRID = np.linspace(ACCELERATION_RANGE[0], ACCELERATION_RANGE[1], 21)


def lateral_steering(y, h, v, y_target):
    """Normalised steering of the cascaded lane-keeping controller (highway-env's scheme)."""
    speed = np.maximum(np.abs(v), 1.0)
    lateral_speed = -K_LATERAL * (y - y_target)
    heading_cmd = np.clip(np.arcsin(np.clip(lateral_speed / speed, -1, 1)), -MAX_HEADING, MAX_HEADING)
    rate = K_HEADING * wrap_to_pi(heading_cmd - h)
    slip = np.arcsin(np.clip(HALF_LENGTH / speed * rate, -1, 1))
    steer = np.clip(np.arctan(2 * np.tan(slip)), STEERING_RANGE[0], STEERING_RANGE[1])
    return steer / STEERING_RANGE[1]


def speed_throttle(v, target):
    return np.clip(K_SPEED * (target - v) / ACCELERATION_RANGE[1], -1, 1)


def crossing_gap(x, y, h, v, xo, ho, vo, accel, steps=LOOKAHEAD):
    """Headway at which a lane change started now crosses y = 2, for constant accelerations.

    All arguments are (m,) arrays; the ego steers with ``lateral_steering`` towards the left lane
    and throttles ``accel`` [m/s²] (as a float32 action, like the expert's). The crossing gap is
    interpolated between policy steps exactly as ``measure_factor`` does; a run that does not
    cross within ``steps`` returns its final gap. Crashes are not modelled (the expert never
    gets within reach of the other car before it has left the lane).
    """
    throttle = np.clip(accel / ACCELERATION_RANGE[1], -1, 1).astype(np.float32).astype(np.float64)
    acc_cmd = lmap(throttle, (-1, 1), ACCELERATION_RANGE)
    zero = np.zeros_like(x)
    out = np.full(len(x), np.nan)
    gap = xo - x - LENGTH
    for _ in range(steps):
        steer = lateral_steering(y, h, v, LEFT_LANE * LANE_WIDTH).astype(np.float32).astype(np.float64)
        steer = lmap(np.clip(steer, -1, 1), (-1, 1), STEERING_RANGE)
        acc = acc_cmd
        xn, yn, hn, vn, xon = x, y, h, v, xo
        for _ in range(FRAMES):
            acc, steer = clip_actions(acc, steer, vn, False)
            xn, yn, hn, vn = bicycle_euler(xn, yn, hn, vn, acc, steer)
            xon, _, ho, vo = bicycle_euler(xon, zero, ho, vo, zero, zero)
        gap_n = xon - xn - LENGTH
        new = np.isnan(out) & (yn <= LANE_BOUNDARY_Y)
        w = np.where(new, (y - LANE_BOUNDARY_Y) / np.where(new, y - yn, 1.0), 0.0)
        out = np.where(new, gap + w * (gap_n - gap), out)
        x, y, h, v, xo, gap = xn, yn, hn, vn, xon, gap_n
        if not np.isnan(out).any():
            break
    return np.where(np.isnan(out), gap, out)


class DriveLaneshiftExpert:
    """The overtaking expert for n values of ω at once (see the module docstring)."""

    def __init__(self, omega: np.ndarray) -> None:
        self.omega = np.asarray(omega, dtype=np.float64).reshape(-1)
        self.phase = np.zeros(len(self.omega), dtype=np.int64)  # 0 approach, 1 shift, 2 left lane

    def reset(self) -> None:
        self.phase[:] = 0

    def solve_accel(self, o: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Constant acceleration [m/s²] for which a lane change started now crosses at ω."""
        m, g = len(rows), len(ACCEL_GRID)
        o = o[rows]
        x, y, h = o[:, OBS_X], o[:, OBS_Y], o[:, OBS_HEADING]
        v = o[:, OBS_VX] * np.cos(h) + o[:, OBS_VY] * np.sin(h)
        ho = o[:, OBS_OTHER_HEADING]
        vo = (o[:, OBS_VX] + o[:, OBS_DVX]) * np.cos(ho) + (o[:, OBS_VY] + o[:, OBS_DVY]) * np.sin(ho)
        rep = lambda a: np.repeat(a, g)  # noqa: E731
        gaps = crossing_gap(rep(x), rep(y), rep(h), rep(v), rep(x + o[:, OBS_DX]), rep(ho), rep(vo),
                            np.tile(ACCEL_GRID, m)).reshape(m, g)
        # The gap falls as the acceleration grows: interpolate linearly between the two grid
        # points around ω, clamping to the grid's ends.
        omega = self.omega[rows][:, None]
        k = np.clip((gaps > omega).sum(axis=1) - 1, 0, g - 2)
        r = np.arange(m)
        g0, g1 = gaps[r, k], gaps[r, k + 1]
        frac = np.clip((g0 - omega[:, 0]) / np.where(g0 > g1, g0 - g1, 1.0), 0.0, 1.0)
        return ACCEL_GRID[k] + frac * (ACCEL_GRID[k + 1] - ACCEL_GRID[k])

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        y, h = o[:, OBS_Y], o[:, OBS_HEADING]
        v = o[:, OBS_VX] * np.cos(h) + o[:, OBS_VY] * np.sin(h)
        self.phase = np.where(y <= LANE_BOUNDARY_Y, 2, self.phase)
        throttle = np.where(self.phase == 2, speed_throttle(v, TARGET_SPEED), speed_throttle(v, APPROACH_SPEED))
        rows = np.flatnonzero(self.phase < 2)
        if len(rows):
            a_star = self.solve_accel(o, rows)
            self.phase[rows] = np.where((self.phase[rows] == 1) | (a_star <= TRIGGER_ACCEL), 1, 0)
            shifting = self.phase[rows] == 1
            throttle[rows[shifting]] = a_star[shifting] / ACCELERATION_RANGE[1]
        y_target = np.where(self.phase == 0, RIGHT_LANE * LANE_WIDTH, LEFT_LANE * LANE_WIDTH)
        steer = lateral_steering(y, h, v, y_target)
        return np.clip(np.stack([throttle, steer], axis=1), -1, 1).astype(np.float32)
