"""The two-car overtaking scenario, ``num_envs`` copies stepped together (no per-env Python).

Scenario (our choices; the paper gives only "another car in front, same lane, 25 m/s")
    ego at (0, 4), heading 0, 25 m/s (highway-env's ego spawn speed); the other car at (55, 4),
    heading 0, 25 m/s, no action (constant speed unless crashed): a bumper-to-bumper gap of
    50 m. 50 policy steps (10 s). Deterministic: the seed is accepted and ignored. The cars move
    as ``kinematics`` says.

Observation (16 floats): highway-env's ``Kinematics`` observation of the two cars, flattened
    — features (x, y, vx, vy, heading, long_off, lat_off, ang_off), vehicles_count 2,
    absolute False (the other car's x, y, vx, vy relative to the ego), normalize False,
    see_behind True (and no 200 m perception cut-off) — i.e. the paper's "positions (absolute for
    the ego-car, relative for the other), velocities, heading angles, and longitudinal,
    lateral and angular offsets to the closest lane for both cars":

    ======  =====================================================================
    0, 1    ego x, y [m]
    2, 3    ego vx, vy = v (cos ψ, sin ψ) [m/s] (highway-env's velocity, without β)
    4       ego heading ψ [rad] (not wrapped)
    5, 6, 7 ego offsets to its closest lane: longitudinal (= x: the lanes start at x = 0 and
            run along +x), lateral (y − 4 i), angular (wrap_to_pi(ψ))
    8, 9    other x − ego x, other y − ego y
    10, 11  other vx − ego vx, other vy − ego vy
    12      other heading
    13-15   other lane offsets (longitudinal = the other car's absolute x)
    ======  =====================================================================

Reward (paper Eq. 6), on the state after the step
    r = 1[on road] + 1[not crashed so far] + 1[in the left lane (closest lane 0)]
        + (1 − clip(|v − 30| / 5, 0, 1)),
    v the ego speed. The printed formula adds clip(|v − 30| / 5, 0, 1), which would reward
    driving *away* from the 30 m/s target the text asks for; we read it as closeness to 30 m/s.
    At most 4 per step; returns are normalised over the paper's [0, 175].

``info`` (float64 unless said): ``gap`` (bumper-to-bumper, x_other − x_ego − 5 m), ``ego_y``,
``ego_speed``, ``lane`` (int64, the ego's closest lane), ``on_road`` and ``crashed`` (bool).
"""

from __future__ import annotations

import numpy as np

from gsd_bench.domains.drivelaneshift.kinematics import (
    DIAGONAL,
    DT,
    FRAMES,
    LANE_LENGTH,
    LANE_VEHICLE_LENGTH,
    LANE_WIDTH,
    LEFT_LANE,
    LENGTH,
    MAX_SPEED,
    MIN_SPEED,
    RIGHT_LANE,
    bicycle_euler,
    clip_actions,
    closest_lane,
    map_action,
    polygons,
    polygons_intersecting,
    wrap_to_pi,
)

HORIZON = 50
EGO_START = (0.0, RIGHT_LANE * LANE_WIDTH, 0.0, 25.0)  # x, y, heading, speed
OTHER_START = (55.0, RIGHT_LANE * LANE_WIDTH, 0.0, 25.0)
TARGET_SPEED = 30.0
SPEED_TOLERANCE = 5.0
OBS_DIM = 16

# observation columns (see the table above)
OBS_X, OBS_Y, OBS_VX, OBS_VY, OBS_HEADING = range(5)
OBS_DX, OBS_DVX, OBS_DVY, OBS_OTHER_HEADING = 8, 10, 11, 12


class DriveLaneshiftEnv:
    """``num_envs`` copies of the two-car scenario stepped together (no per-env Python)."""

    def __init__(self, num_envs: int, seed: int | None = None) -> None:
        self.num_envs = int(num_envs)
        self.horizon = HORIZON
        self.reset(seed)

    # state: arrays (n, 2) with column 0 = ego, column 1 = other car
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        # Deterministic domain: the seed is accepted for interface uniformity and ignored.
        n = self.num_envs
        start = np.array([EGO_START, OTHER_START])  # (2, 4)
        self.x = np.tile(start[:, 0], (n, 1))
        self.y = np.tile(start[:, 1], (n, 1))
        self.h = np.tile(start[:, 2], (n, 1))
        self.v = np.tile(start[:, 3], (n, 1))
        self.crashed = np.zeros((n, 2), dtype=bool)
        self.impact = np.zeros((n, 2, 2))
        self.has_impact = np.zeros((n, 2), dtype=bool)
        self.acc = np.zeros((n, 2))  # the stored action of each car (Vehicle.action)
        self.steer = np.zeros((n, 2))
        self._t = 0
        self._update_lanes()
        return self._observe(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        n = self.num_envs
        acc_cmd, steer_cmd = map_action(np.asarray(actions).reshape(n, 2))
        # Vehicle.act stores a fresh action dict for the ego only; the other car keeps its own.
        self.acc[:, 0] = acc_cmd
        self.steer[:, 0] = steer_cmd
        for _ in range(FRAMES):
            self._substep()
        self._t += 1
        self._update_lanes()
        return self._observe(), self._reward(), self._info()

    def _substep(self) -> None:
        # clip_actions overwrites the stored action, so a speed-limited acceleration carries over
        # to the next sub-steps of the same action (as in highway-env).
        v = self.v
        if self.crashed.any() or (v > MAX_SPEED).any() or (v < MIN_SPEED).any():
            self.acc, self.steer = clip_actions(self.acc, self.steer, v, self.crashed)
        self.x, self.y, self.h, self.v = bicycle_euler(self.x, self.y, self.h, v, self.acc, self.steer)
        hit = self.has_impact
        if hit.any():
            self.x = np.where(hit, self.x + self.impact[..., 0], self.x)
            self.y = np.where(hit, self.y + self.impact[..., 1], self.y)
            self.crashed = self.crashed | hit
            self.has_impact = np.zeros_like(hit)
        self._collide()

    def _collide(self) -> None:
        """``Road.step``'s ``ego.handle_collisions(other, dt)``."""
        dx = self.x[:, 1] - self.x[:, 0]
        dy = self.y[:, 1] - self.y[:, 0]
        near = np.sqrt(dx * dx + dy * dy) <= (DIAGONAL + DIAGONAL) / 2 + self.v[:, 0] * DT
        idx = np.flatnonzero(near)
        if len(idx) == 0:
            return
        x, y, h, v = self.x[idx], self.y[idx], self.h[idx], self.v[idx]
        a = polygons(x[:, 0], y[:, 0], h[:, 0])
        b = polygons(x[:, 1], y[:, 1], h[:, 1])
        disp = np.stack([v * np.cos(h) * DT, v * np.sin(h) * DT], axis=-1)  # velocity * dt
        intersecting, will, translation = polygons_intersecting(a, b, disp[:, 0], disp[:, 1])
        w = idx[will]
        self.impact[w, 0] = translation[will] / 2
        self.impact[w, 1] = -translation[will] / 2
        self.has_impact[w] = True
        self.crashed[idx[intersecting]] = True

    def _update_lanes(self) -> None:
        """``Vehicle.on_state_update``: closest lane and lateral offset of both cars."""
        self.lane, self.lat = closest_lane(self.x, self.y, self.h)

    def _observe(self) -> np.ndarray:
        x, y, h, v, lat = self.x, self.y, self.h, self.v, self.lat
        vx, vy = v * np.cos(h), v * np.sin(h)
        ang = wrap_to_pi(h)
        obs = np.empty((self.num_envs, 2, 8))
        for k in (0, 1):
            obs[:, k] = np.stack([x[:, k], y[:, k], vx[:, k], vy[:, k], h[:, k], x[:, k], lat[:, k], ang[:, k]], 1)
        obs[:, 1, :4] -= obs[:, 0, :4]  # Vehicle.to_dict(origin_vehicle=ego)
        obs = obs.reshape(self.num_envs, OBS_DIM)
        return obs.astype(np.float32)

    def _flags(self):
        x = self.x[:, 0]
        on_road = (np.abs(self.lat[:, 0]) <= LANE_WIDTH / 2) & (-LANE_VEHICLE_LENGTH <= x) & (
            x < LANE_LENGTH + LANE_VEHICLE_LENGTH
        )
        return self.lane[:, 0], on_road

    def _reward(self) -> np.ndarray:
        lane, on_road = self._flags()
        speed_term = 1.0 - np.clip(np.abs(self.v[:, 0] - TARGET_SPEED) / SPEED_TOLERANCE, 0.0, 1.0)
        return (
            on_road.astype(np.float64)
            + (~self.crashed[:, 0]).astype(np.float64)
            + (lane == LEFT_LANE).astype(np.float64)
            + speed_term
        )

    def _info(self) -> dict[str, np.ndarray]:
        lane, on_road = self._flags()
        return {
            "gap": self.x[:, 1] - self.x[:, 0] - LENGTH,
            "ego_y": self.y[:, 0].copy(),
            "ego_speed": self.v[:, 0].copy(),
            "lane": lane.astype(np.int64),
            "on_road": on_road,
            "crashed": self.crashed[:, 0].copy(),
        }
