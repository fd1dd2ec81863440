"""DriveLaneshift: overtake a slower car by shifting to the left lane at a chosen headway.

Paper App. B.2, built on highway-env (Leurent, 2018): exactly the parts of highway-env 1.12.1
the task uses, re-implemented batched over many copies in NumPy (float64 inside, float32
observations) in ``kinematics.py``; the two-car scenario, its observation and its reward in
``env.py``; the scripted expert in ``expert.py``; highway-env itself, configured as this task,
in ``reference.py`` (``tests/test_drivelaneshift.py`` checks the batched simulator against it).

Protocol:

- horizon 50 policy steps (10 s), never terminates; deterministic (one episode per behaviour).
- task reward per step (paper Eq. 6, ``env.py``): on road + not crashed + in the left lane +
  (1 − clip(|v − 30| / 5, 0, 1)); returns normalised over the paper's [0, 175].
- factor ω (min headway at the lane shift): the headway is the bumper-to-bumper gap
  g = (x_other − x_ego) − 5 m. ω is g at the moment the ego leaves its lane for the left lane:
  the first policy step t whose closest lane is 0, with g linearly interpolated between steps
  t − 1 and t at the crossing of the lane boundary y = 2. If the ego never reaches the left
  lane, ω is the minimum of g over the episode. Ω = [7.25, 43.95] m; its interval midpoints
  10.92, 18.26, 25.60, 32.94, 40.28 m are the paper's 10.92, 18.28, 25.62, 32.91, 40.27 m to
  within 0.03 m.
- extra metrics: ``crash_rate`` and ``offroad_rate`` (lower is better), ``left_lane_at_end_rate``
  and ``shift_rate``.
- expert: commanded with ω; no calibration (``demo_omegas``) is needed.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.api import Budget
from gsd_bench.domains.base import DomainSpec, ExtraMetric
from gsd_bench.domains.drivelaneshift.env import (
    EGO_START,
    HORIZON,
    OBS_DIM,
    OBS_DX,
    OBS_HEADING,
    OBS_X,
    OBS_Y,
    OTHER_START,
    SPEED_TOLERANCE,
    TARGET_SPEED,
    DriveLaneshiftEnv,
)
from gsd_bench.domains.drivelaneshift.expert import (
    ACCEL_GRID,
    APPROACH_SPEED,
    K_HEADING,
    K_LATERAL,
    K_SPEED,
    LOOKAHEAD,
    MAX_HEADING,
    TRIGGER_ACCEL,
    DriveLaneshiftExpert,
    crossing_gap,
    lateral_steering,
    speed_throttle,
)
from gsd_bench.domains.drivelaneshift.kinematics import (
    ACCELERATION_RANGE,
    DIAGONAL,
    DT,
    FRAMES,
    HALF_LENGTH,
    LANE_BOUNDARY_Y,
    LANE_LENGTH,
    LANE_VEHICLE_LENGTH,
    LANE_WIDTH,
    LEFT_LANE,
    LENGTH,
    MAX_SPEED,
    MIN_SPEED,
    NUM_LANES,
    POLICY_FREQ,
    RIGHT_LANE,
    SIM_FREQ,
    STEERING_RANGE,
    WIDTH,
    bicycle_euler,
    clip_actions,
    closest_lane,
    lmap,
    map_action,
    polygons_intersecting,
    wrap_to_pi,
)
from gsd_bench.domains.drivelaneshift.reference import (
    HIGHWAY_CONFIG,
    KINEMATICS_FEATURES,
    install_scenario,
    make_highway_env,
)
from gsd_bench.types import Rollout

FACTOR_RANGE = (7.25, 43.95)
RETURN_RANGE = (0.0, 175.0)


def measure_factor(rollout: Rollout) -> np.ndarray:
    """Headway when the ego shifts to the left lane (see the package docstring).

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
        gap, y = obs[:, :, OBS_DX] - LENGTH, obs[:, :, OBS_Y]
        left = closest_lane(obs[:, :, OBS_X], y, obs[:, :, OBS_HEADING])[0] == LEFT_LANE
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
    return_range=RETURN_RANGE,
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

__all__ = [
    "SPEC", "FACTOR_RANGE", "RETURN_RANGE", "measure_factor", "extra_metrics",
    # env
    "DriveLaneshiftEnv", "HORIZON", "EGO_START", "OTHER_START", "TARGET_SPEED", "SPEED_TOLERANCE", "OBS_DIM",
    # kinematics
    "LENGTH", "WIDTH", "HALF_LENGTH", "DIAGONAL", "MAX_SPEED", "MIN_SPEED", "ACCELERATION_RANGE",
    "STEERING_RANGE", "LANE_WIDTH", "LANE_LENGTH", "LANE_VEHICLE_LENGTH", "NUM_LANES", "SIM_FREQ",
    "POLICY_FREQ", "FRAMES", "DT", "LEFT_LANE", "RIGHT_LANE", "LANE_BOUNDARY_Y",
    "lmap", "wrap_to_pi", "map_action", "clip_actions", "bicycle_euler", "closest_lane", "polygons_intersecting",
    # expert
    "DriveLaneshiftExpert", "K_LATERAL", "K_HEADING", "MAX_HEADING", "K_SPEED", "APPROACH_SPEED",
    "TRIGGER_ACCEL", "LOOKAHEAD", "ACCEL_GRID", "lateral_steering", "speed_throttle", "crossing_gap",
    # reference
    "KINEMATICS_FEATURES", "HIGHWAY_CONFIG", "make_highway_env", "install_scenario",
]
