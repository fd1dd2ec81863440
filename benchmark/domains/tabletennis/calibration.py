"""The expert's calibration sweep: which command gives which return height.

The expert is commanded with the apex its model aims at (``expert.aim``); the measured return
height differs from it by a smooth, launch-independent amount (the ball's spin from the bounce and
the paddle's friction, which the mirror law leaves out, and the paddle's step-phase offset). The
sweep rolls the expert out once on every command of ``COMMANDS`` for ``LAUNCHES`` seeded launches
each (one batch, command-major, launch seed ``SEED``) and takes the median measured height per
command; ``SPEC.demo_omegas`` inverts that table piecewise-linearly (``command_for``). The result
is stored as data, ``CALIBRATION`` in ``__init__.py``; re-run the sweep after any change to the env
or the expert (``python scripts/bench_tabletennis.py --calibrate`` prints the new table).
"""

from __future__ import annotations

import numpy as np

COMMANDS = tuple(round(1.10 + 0.05 * i, 2) for i in range(23))
"""Commanded apex heights 1.10, 1.15, …, 2.20 m."""
LAUNCHES = 16
SEED = 12345


def sweep(commands: tuple[float, ...] = COMMANDS, launches: int = LAUNCHES,
          seed: int = SEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(commands (m,), measured heights (m, launches), successful (m, launches)) of one seeded batch."""
    from gsd_bench.domains.tabletennis import SPEC
    from gsd_bench.domains.tabletennis.success import return_height, successful

    cmd = np.repeat(np.asarray(commands, dtype=np.float64), launches)
    env = SPEC.make_env(len(cmd), seed)
    expert = SPEC.make_expert(cmd, seed)
    obs, info = env.reset(seed=seed)  # the loop of gsd_bench.rollout.collect, which a domain may not import
    expert.reset()
    balls = [info["ball_pos"]]
    for _ in range(SPEC.horizon):
        obs, _, info = env.step(np.clip(expert.act(obs), SPEC.action_low, SPEC.action_high))
        balls.append(info["ball_pos"])
    env.close()
    track = np.stack(balls, axis=1)
    shape = (len(commands), launches)
    return (np.asarray(commands, dtype=np.float64), return_height(track).reshape(shape),
            successful(track).reshape(shape))


def table(commands: tuple[float, ...] = COMMANDS, launches: int = LAUNCHES,
          seed: int = SEED) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(commands, median measured heights rounded to 0.1 mm): the ``CALIBRATION`` data."""
    cmd, height, _ = sweep(commands, launches, seed)
    return tuple(float(c) for c in cmd), tuple(round(float(h), 4) for h in np.median(height, axis=1))
