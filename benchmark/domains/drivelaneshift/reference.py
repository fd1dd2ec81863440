"""highway-env itself, configured as this domain: the reference the batched simulator is checked
against (``tests/test_drivelaneshift.py``) and timed against (``scripts/bench_drivelaneshift.py``).

``highway_env`` is imported only when these are called, so the domain never needs it.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.domains.drivelaneshift.env import EGO_START, HORIZON, OTHER_START
from gsd_bench.domains.drivelaneshift.kinematics import NUM_LANES, POLICY_FREQ, RIGHT_LANE, SIM_FREQ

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
