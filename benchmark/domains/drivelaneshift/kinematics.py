"""highway-env 1.12.1's road, vehicle kinematics and collisions, batched in NumPy (float64).

Exactly the parts of highway-env the task uses, with the same operation order;
``tests/test_drivelaneshift.py`` checks them against highway-env itself.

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
    acceleration ∈ [−5, 5] m/s² and steering δ ∈ [−π/4, π/4] rad. Actions arrive as float32 and
    are mapped in float64 (highway-env's ``ContinuousAction`` would map a float32 action in
    float32: a difference of ~1e-7 m/s²).

Collisions (highway-env ``RoadObject.handle_collisions`` with ``_is_colliding``)
    A centre-distance pre-check, then the separating-axis test of the two rectangles, static and
    swept over one sub-step of constant velocity. If the rectangles *will* intersect, each car
    gets half the minimum translation vector as an impact applied at its next sub-step (which
    also marks it crashed); if they intersect now, both are crashed at once. A crashed car
    steers 0 and brakes with a = −v (it never recovers). highway-env ends the episode when the
    ego crashes; here episodes have a fixed length, so both cars keep braking to a stop.
"""

from __future__ import annotations

import numpy as np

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

# --- the road ---------------------------------------------------------------------------------
LEFT_LANE, RIGHT_LANE = 0, 1
LANE_BOUNDARY_Y = LANE_WIDTH * (LEFT_LANE + RIGHT_LANE) / 2  # y = 2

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


def polygons(x, y, h):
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
