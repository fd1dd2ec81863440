"""DriveLaneshift: overtake a slower car by shifting to the left lane at a chosen headway.

Paper App. B.2, built on highway-env (Leurent, 2018). This module re-implements, batched over
many copies in NumPy (float64 inside, float32 observations), exactly the parts of highway-env
1.12.1 the task uses; ``tests/test_drivelaneshift.py`` checks it against highway-env itself.

Road (highway-env ``RoadNetwork.straight_road_network(2)``)
    Two straight lanes from x = 0 to x = 10 000 m, 4 m wide, lane i centred at y = 4 i. As in
    highway-env, y grows to the driver's right, so lane 0 (y = 0) is the **left** lane and lane 1
    (y = 4) the **right** lane; a left shift steers towards smaller y (negative steering).
    The closest lane is highway-env's ``get_closest_lane_index`` (position distance plus heading
    distance, ties to lane 0), i.e. lane 0 exactly when y ≤ 2. ``on_road`` is
    ``lane.on_lane(position)`` of the closest lane: |y − 4 i| ≤ 2 and −5 ≤ x < 10 005.

Vehicles (highway-env ``Vehicle``: 5 m × 2 m, kinematic bicycle, explicit Euler)
    Per simulation sub-step of dt = 1/15 s (``simulation_frequency`` 15 Hz, ``policy_frequency``
    5 Hz, as in highway-env's ContinuousAction envs: 3 sub-steps per action, action held):
    ``clip_actions`` (crashed: steering 0, acceleration −v; v > 40: a ← min(a, 40 − v);
    v < −40: a ← max(a, −40 − v); it overwrites the stored action, so a limited acceleration
    carries over to the remaining sub-steps of that action — the speed overshoots ±40 m/s by up
    to one sub-step and is then pulled back, exactly as highway-env does), β = arctan(½ tan δ),
    p += v (cos(ψ+β), sin(ψ+β)) dt, p += pending impact (and crashed ← True),
    ψ += v sin β / 2.5 · dt, v += a dt. Vehicles step in the order (ego, other), then collisions
    are checked (highway-env ``Road.step``).
    Action a = [throttle, steering] ∈ [−1, 1]² (clipped), mapped with highway-env's ``lmap`` to
    acceleration ∈ [−5, 5] m/s² and steering δ ∈ [−π/4, π/4] rad.

Collisions (highway-env ``RoadObject.handle_collisions`` with ``_is_colliding``)
    A centre-distance pre-check, then the separating-axis test of the two rectangles, static and
    swept over one sub-step of constant velocity. If the rectangles *will* intersect, each car
    gets half the minimum translation vector as an impact applied at its next sub-step (which
    also marks it crashed); if they intersect now, both are crashed at once. A crashed car
    steers 0 and brakes with a = −v (it never recovers). highway-env ends the episode when the
    ego crashes; here episodes have a fixed length, so both cars keep braking to a stop.

Scenario (our choices; the paper gives only "another car in front, same lane, 25 m/s")
    ego at (0, 4), heading 0, 25 m/s (highway-env's ego spawn speed); the other car at (55, 4),
    heading 0, 25 m/s, no action (constant speed unless crashed): a bumper-to-bumper gap of
    50 m. 50 policy steps (10 s). Deterministic: the seed is accepted and ignored.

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

Factor ω (min headway at the lane shift)
    The headway is the bumper-to-bumper gap g = (x_other − x_ego) − 5 m. ω is g at the moment
    the ego leaves its lane for the left lane: the first policy step t whose closest lane is 0,
    with g linearly interpolated between steps t − 1 and t at the crossing of the lane boundary
    y = 2. If the ego never reaches the left lane, ω is the minimum of g over the episode.
    Ω = [7.25, 43.95] m; its interval midpoints 10.92, 18.26, 25.60, 32.94, 40.28 m are the
    paper's 10.92, 18.28, 25.62, 32.91, 40.27 m to within 0.03 m.

Expert (scripted, batched; ``DriveLaneshiftExpert``)
    Lateral: a cascaded P controller (lateral position → heading command, capped at 0.08 rad →
    heading rate → steering; the scheme of highway-env's ``ControlledVehicle.steering_control``,
    gains retuned for 5 Hz actions) — the paper's "PD"; a lane change crosses the boundary
    about 1 s after it starts. Longitudinal: a P speed controller, 32 m/s while closing in in
    the right lane. At every policy step before the crossing the expert predicts, with an
    internal copy of the dynamics above, the headway at which a lane change started now would
    cross y = 2 for each constant acceleration on a grid over [−5, 5] m/s², and interpolates
    the acceleration a* that makes it ω. It starts the lane change once a* ≤ 1.5 m/s², then
    applies a* (re-solved every step) until it crosses, and finally settles at 30 m/s in the
    left lane. Measured over Ω: |ω_measured − ω| ≤ 4e-6 m (float32 observations are the limit),
    no crashes, normalised return 0.87–1.08 (mean 0.98; the best return, 200, exceeds the
    paper's 175 bound). No calibration (``demo_omegas``) is needed.

Actions arrive as float32 and are mapped in float64 (highway-env's ``ContinuousAction`` would
map a float32 action in float32: a difference of ~1e-7 m/s²).
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec, ExtraMetric
from gsd_bench.types import Rollout

# --- highway-env 1.12.1 constants -------------------------------------------------------------
LENGTH = 5.0  # Vehicle.LENGTH [m]
WIDTH = 2.0  # Vehicle.WIDTH [m]
HALF_LENGTH = LENGTH / 2  # rear axle to centre of gravity [m]
DIAGONAL = float(np.sqrt(LENGTH**2 + WIDTH**2))  # RoadObject.diagonal
MAX_SPEED = 40.0  # Vehicle.MAX_SPEED [m/s]
MIN_SPEED = -40.0  # Vehicle.MIN_SPEED [m/s]
ACCELERATION_RANGE = (-5, 5.0)  # ContinuousAction.ACCELERATION_RANGE [m/s²]
STEERING_RANGE = (-np.pi / 4, np.pi / 4)  # ContinuousAction.STEERING_RANGE [rad]
LANE_WIDTH = 4.0  # AbstractLane.DEFAULT_WIDTH [m]
LANE_LENGTH = 10000.0  # straight_road_network default length [m]
LANE_VEHICLE_LENGTH = 5.0  # AbstractLane.VEHICLE_LENGTH (on_lane margin along the lane) [m]
NUM_LANES = 2
SIM_FREQ = 15  # simulation_frequency [Hz]
POLICY_FREQ = 5  # policy_frequency [Hz]
FRAMES = SIM_FREQ // POLICY_FREQ  # sub-steps per action
DT = 1 / SIM_FREQ  # sub-step [s]

# --- the task ---------------------------------------------------------------------------------
HORIZON = 50
LEFT_LANE, RIGHT_LANE = 0, 1
EGO_START = (0.0, RIGHT_LANE * LANE_WIDTH, 0.0, 25.0)  # x, y, heading, speed
OTHER_START = (55.0, RIGHT_LANE * LANE_WIDTH, 0.0, 25.0)
TARGET_SPEED = 30.0
SPEED_TOLERANCE = 5.0
LANE_BOUNDARY_Y = LANE_WIDTH * (LEFT_LANE + RIGHT_LANE) / 2  # y = 2
FACTOR_RANGE = (7.25, 43.95)
OBS_DIM = 16

# polygon corners in the body frame, in highway-env's order
_CORNERS = np.array(
    [[-LENGTH / 2, -WIDTH / 2], [-LENGTH / 2, +WIDTH / 2], [+LENGTH / 2, +WIDTH / 2], [+LENGTH / 2, -WIDTH / 2]]
)


def lmap(v: np.ndarray, x: tuple[float, float], y: tuple[float, float]) -> np.ndarray:
    """highway-env ``utils.lmap`` (same operation order)."""
    return y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0])


def wrap_to_pi(x: np.ndarray) -> np.ndarray:
    return ((x + np.pi) % (2 * np.pi)) - np.pi


def map_action(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised actions (n, 2) -> (acceleration [m/s²], steering [rad]) as ContinuousAction."""
    a = np.clip(np.asarray(actions, dtype=np.float64), -1, 1)
    return lmap(a[:, 0], (-1, 1), ACCELERATION_RANGE), lmap(a[:, 1], (-1, 1), STEERING_RANGE)


def clip_actions(acc, steer, speed, crashed):
    """highway-env ``Vehicle.clip_actions``: the new stored (acceleration, steering)."""
    steer = np.where(crashed, 0.0, steer)
    acc = np.where(crashed, -1.0 * speed, acc)
    acc = np.where(
        speed > MAX_SPEED,
        np.minimum(acc, 1.0 * (MAX_SPEED - speed)),
        np.where(speed < MIN_SPEED, np.maximum(acc, 1.0 * (MIN_SPEED - speed)), acc),
    )
    return acc, steer


def bicycle_euler(x, y, h, v, acc, steer, dt=DT):
    """One explicit-Euler step of highway-env's ``Vehicle.step`` (without the impact)."""
    beta = np.arctan(1 / 2 * np.tan(steer))
    x = x + v * np.cos(h + beta) * dt
    y = y + v * np.sin(h + beta) * dt
    h_new = h + v * np.sin(beta) / HALF_LENGTH * dt
    v_new = v + acc * dt
    return x, y, h_new, v_new


def closest_lane(x, y, h):
    """highway-env ``get_closest_lane_index`` over the two lanes: (lane index, lateral offset)."""
    ang = 1.0 * np.abs(wrap_to_pi(h))
    lat0 = y - LEFT_LANE * LANE_WIDTH
    lat1 = y - RIGHT_LANE * LANE_WIDTH
    # abs(r) + max(s - length, 0) + max(0 - s, 0) + heading_weight * angle, in that order
    d0 = np.abs(lat0) + np.maximum(x - LANE_LENGTH, 0) + np.maximum(0 - x, 0) + ang
    d1 = np.abs(lat1) + np.maximum(x - LANE_LENGTH, 0) + np.maximum(0 - x, 0) + ang
    lane = np.where(d1 < d0, RIGHT_LANE, LEFT_LANE)  # argmin: ties go to lane 0
    lat = np.where(lane == RIGHT_LANE, lat1, lat0)
    return lane, lat


def _polygons(x, y, h):
    """(m, 5, 2) closed rectangles as ``RoadObject.polygon``."""
    c, s = np.cos(h)[:, None], np.sin(h)[:, None]
    px, py = _CORNERS[:, 0][None], _CORNERS[:, 1][None]
    pts = np.stack([c * px + (-s) * py + x[:, None], s * px + c * py + y[:, None]], axis=-1)
    return np.concatenate([pts, pts[:, :1]], axis=1)


def _interval_distance(min_a, max_a, min_b, max_b):
    return np.where(min_a < min_b, min_b - max_a, min_a - max_b)


def polygons_intersecting(a, b, disp_a, disp_b):
    """Batched highway-env ``utils.are_polygons_intersecting``.

    a, b: (m, 5, 2) closed polygons; disp_*: (m, 2). Returns (intersecting (m,), will_intersect
    (m,), translation (m, 2), zero where not will_intersect).
    """
    m = len(a)
    edges = []
    for poly in (a, b):
        p1, p2 = poly[:, :-1], poly[:, 1:]
        edges.append(np.stack([-p2[..., 1] + p1[..., 1], p2[..., 0] - p1[..., 0]], axis=-1))
    normal = np.concatenate(edges, axis=1)  # (m, 8, 2)
    normal = normal / np.sqrt(normal[..., 0] ** 2 + normal[..., 1] ** 2)[..., None]
    proj_a = a[:, None, :, 0] * normal[:, :, None, 0] + a[:, None, :, 1] * normal[:, :, None, 1]
    proj_b = b[:, None, :, 0] * normal[:, :, None, 0] + b[:, None, :, 1] * normal[:, :, None, 1]
    min_a, max_a = proj_a.min(axis=2), proj_a.max(axis=2)
    min_b, max_b = proj_b.min(axis=2), proj_b.max(axis=2)
    intersecting = ~(_interval_distance(min_a, max_a, min_b, max_b) > 0).any(axis=1)
    rel = disp_a - disp_b
    vp = normal[..., 0] * rel[:, None, 0] + normal[..., 1] * rel[:, None, 1]
    min_a = np.where(vp < 0, min_a + vp, min_a)
    max_a = np.where(vp < 0, max_a, max_a + vp)
    distance = _interval_distance(min_a, max_a, min_b, max_b)
    will = ~(distance > 0).any(axis=1)
    k = np.abs(distance).argmin(axis=1)  # first minimum, as the strict '<' in highway-env
    rows = np.arange(m)
    min_distance = np.abs(distance[rows, k])
    axis = normal[rows, k]
    d = a[:, :-1].sum(axis=1) / 4 - b[:, :-1].sum(axis=1) / 4  # centre difference
    sign = np.where((d * axis).sum(axis=1) > 0, 1.0, -1.0)
    translation = np.where(will[:, None], min_distance[:, None] * sign[:, None] * axis, 0.0)
    return intersecting, will, translation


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
        a = _polygons(x[:, 0], y[:, 0], h[:, 0])
        b = _polygons(x[:, 1], y[:, 1], h[:, 1])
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


# --- highway-env itself, as the reference (tests and scripts/bench_drivelaneshift.py) ---------
KINEMATICS_FEATURES = ["x", "y", "vx", "vy", "heading", "long_off", "lat_off", "ang_off"]
HIGHWAY_CONFIG = {
    "observation": {
        "type": "Kinematics", "vehicles_count": 2, "features": KINEMATICS_FEATURES,
        "absolute": False, "normalize": False, "clip": False, "see_behind": True, "order": "sorted",
    },
    "action": {"type": "ContinuousAction"},
    "lanes_count": NUM_LANES,
    "vehicles_count": 1,
    "controlled_vehicles": 1,
    "initial_lane_id": RIGHT_LANE,
    "simulation_frequency": SIM_FREQ,
    "policy_frequency": POLICY_FREQ,
    "duration": HORIZON / POLICY_FREQ,
    "offroad_terminal": False,
}
"""``highway-v0`` configured as this task: 2 lanes, one other car, ContinuousAction, Kinematics."""


def make_highway_env():
    """highway-env's own ``highway-v0`` configured like this domain (needs ``highway-env``).

    Call ``install_scenario(env)`` after every ``env.reset()`` to replace its random traffic by
    this domain's two cars.
    """
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-v0)

    return gym.make("highway-v0", config=HIGHWAY_CONFIG)


def install_scenario(env) -> np.ndarray:
    """Put this domain's two cars on a reset highway-env env's road; returns the first obs."""
    from highway_env.vehicle.kinematics import Vehicle

    u = env.unwrapped
    ego = Vehicle(u.road, list(EGO_START[:2]), EGO_START[2], EGO_START[3])
    other = Vehicle(u.road, list(OTHER_START[:2]), OTHER_START[2], OTHER_START[3])
    u.road.vehicles = [ego, other]
    u.controlled_vehicles = [ego]
    return u.observation_type.observe()


# --- the scripted expert ----------------------------------------------------------------------
# observation columns
_X, _Y, _VX, _VY, _H = range(5)
_DX, _DVX, _DVY, _OH = 8, 10, 11, 12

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
        x, y, h = o[:, _X], o[:, _Y], o[:, _H]
        v = o[:, _VX] * np.cos(h) + o[:, _VY] * np.sin(h)
        ho = o[:, _OH]
        vo = (o[:, _VX] + o[:, _DVX]) * np.cos(ho) + (o[:, _VY] + o[:, _DVY]) * np.sin(ho)
        rep = lambda a: np.repeat(a, g)  # noqa: E731
        gaps = crossing_gap(rep(x), rep(y), rep(h), rep(v), rep(x + o[:, _DX]), rep(ho), rep(vo),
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
        n = len(o)
        y, h = o[:, _Y], o[:, _H]
        v = o[:, _VX] * np.cos(h) + o[:, _VY] * np.sin(h)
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


def measure_factor(rollout: Rollout) -> np.ndarray:
    """Headway when the ego shifts to the left lane (see the module docstring).

    Uses the env's float64 info arrays; a rollout without them (e.g. rebuilt from stored
    demos) is measured from the float32 observations instead.
    """
    info = rollout.info
    if all(k in info for k in ("gap", "ego_y", "lane")):
        gap = np.asarray(info["gap"], dtype=np.float64)
        y = np.asarray(info["ego_y"], dtype=np.float64)
        left = np.asarray(info["lane"]) == LEFT_LANE
    else:
        obs = np.asarray(rollout.obs, dtype=np.float64)
        gap, y = obs[:, :, _DX] - LENGTH, obs[:, :, _Y]
        left = closest_lane(obs[:, :, _X], y, obs[:, :, _H])[0] == LEFT_LANE
    left[:, 0] = False  # the ego starts in the right lane
    has = left.any(axis=1)
    t = np.maximum(left.argmax(axis=1), 1)
    rows = np.arange(len(gap))
    y0, y1, g0, g1 = y[rows, t - 1], y[rows, t], gap[rows, t - 1], gap[rows, t]
    dy = y0 - y1
    w = np.clip(np.where(dy > 0, (y0 - LANE_BOUNDARY_Y) / np.where(dy > 0, dy, 1.0), 1.0), 0.0, 1.0)
    return np.where(has, g0 + w * (g1 - g0), gap.min(axis=1))


def extra_metrics(rollout: Rollout) -> dict[str, float]:
    info = rollout.info
    return {
        "crash_rate": float(np.mean(np.asarray(info["crashed"])[:, -1])),
        "left_lane_at_end_rate": float(np.mean(np.asarray(info["lane"])[:, -1] == LEFT_LANE)),
        "offroad_rate": float(np.mean(~np.asarray(info["on_road"]).all(axis=1))),
        "shift_rate": float(np.mean((np.asarray(info["lane"]) == LEFT_LANE).any(axis=1))),
    }


SPEC = DomainSpec(
    id="drivelaneshift",
    gym_id="gsd_bench/DriveLaneshift-v0",
    factor_name="min headway at the lane shift [m]",
    factor_range=FACTOR_RANGE,
    horizon=HORIZON,
    return_range=(0.0, 175.0),
    episodes_per_behavior=1,
    obs_dim=OBS_DIM,
    act_dim=2,
    action_low=np.full(2, -1.0, dtype=np.float32),
    action_high=np.full(2, 1.0, dtype=np.float32),
    budgets={
        "smoke": Budget(tier="smoke", env_steps=5_000, pool_size=100),
        "quick": Budget(tier="quick", env_steps=500_000, pool_size=1500),
        "paper": Budget(tier="paper", env_steps=5_000_000, pool_size=1500),
    },
    make_env=DriveLaneshiftEnv,
    make_expert=lambda omega, seed: DriveLaneshiftExpert(omega),
    measure_factor=measure_factor,
    extra_metrics=extra_metrics,
    extra_metric_info=(ExtraMetric("crash_rate", lower_is_better=True),
                       ExtraMetric("left_lane_at_end_rate"),
                       ExtraMetric("offroad_rate", lower_is_better=True),
                       ExtraMetric("shift_rate")),
    notes=(
        "highway-env 1.12.1 kinematics re-implemented batched; return = Eq. 6 with the speed term "
        "read as 1 − clip(|v − 30|/5, 0, 1), normalised over [0, 175]; ω = bumper gap (Δx − 5 m) "
        "where the ego crosses y = 2 into the left lane (min gap if it never does)"
    ),
)
