"""The scripted FetchPickPlace expert: a P-controller that picks the block and places it at y*.

The authors' scripted policy (``build_fetch_demos.py``), batched over n copies and seeded:
per phase, a P command of gain 10 on the gripper's position error, clipped to ±0.5, then
N(0, 0.02²) noise on xyz from ``np.random.default_rng(seed)`` (theirs used NumPy's unseeded
global generator). After the env's × 2 and × 0.05 a clipped command moves the mocap 0.05 m; an
unclipped one moves it by exactly the error, so a goto phase ends a step or two after it is in
range. Phases, in the issue's order:

    open      gripper +1 (→ 0.5) until the first finger reads ≥ 0.05; xyz 0
    over      xy to the block's xy, fingers held (gripper 0) — ends when ‖Δxy‖ < 0.01
    descend   z to the block's z — ends when |Δz| < 0.01
    close     gripper −1 (→ −0.5) until the first finger reads ≤ 0.04; xyz 0
    lift      z to 0.6, squeezing (gripper −1) — ends when |Δz| < 0.01
    carry     xy to (x_target, y*), squeezing — ends when ‖Δxy‖ < 0.01
    lower     z to the block's start z, squeezing — ends when |Δz| < 0.01
    hold      xyz 0, squeezing: it never releases.

As in the authors' script, a phase that ends still emits its own (small) command that step.
Two differences from their script, both documented in docs/fetchpickplace.md: their opening
"rise to z = 0.6" is left out (the gripper starts 0.13 m above the block's centre already), and so
is the un-held "rise to 0.6" at the start of their place sequence (the lift has got there; it
only relaxed the grip for one step). Their script also returned zero actions after the last
phase, which relaxes the fingers; ours keeps squeezing.

The expert reads the raw quantities it needs from the normalised observation (``stats.py``).
"""

from __future__ import annotations

import numpy as np

from gsd_bench.domains.fetchpickplace.env import TARGET_DX
from gsd_bench.domains.fetchpickplace.stats import OBS_MEAN, OBS_SCALE

GAIN = 10.0
ACTION_CLIP = 0.5
NOISE_STD = 0.02
LIFT_Z = 0.6
REACHED = 0.01
OPEN_WIDTH = 0.05
CLOSED_WIDTH = 0.04
OPEN, OVER, DESCEND, CLOSE, LIFT, CARRY, LOWER, HOLD = range(8)
PHASES = ("open", "over", "descend", "close", "lift", "carry", "lower", "hold")


class FetchPickPlaceExpert:
    """The expert for n commanded placement values y* at once (one behaviour per y*)."""

    def __init__(self, y_target: np.ndarray, seed: int) -> None:
        self.y_target = np.asarray(y_target, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(self.y_target)):
            raise ValueError("y_target contains NaN or inf")
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        n = len(self.y_target)
        self.phase = np.zeros(n, dtype=np.int64)
        self._place: np.ndarray | None = None

    def reset(self) -> None:
        self.phase[:] = OPEN
        self._place = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        raw = np.asarray(obs, dtype=np.float64) * OBS_SCALE + OBS_MEAN  # its features are never clipped
        grip, block, finger = raw[:, 0:3], raw[:, 3:6], raw[:, 12]
        n = len(raw)
        if self._place is None:  # (x_target, y*, start z), fixed at the episode's first step
            self._place = np.stack([block[:, 0] + TARGET_DX, self.y_target, block[:, 2]], axis=1)
        ph = self.phase
        goal = np.where(np.isin(ph, (OVER, DESCEND))[:, None], block, self._place)
        goal = np.where((ph == LIFT)[:, None], np.array([0.0, 0.0, LIFT_Z]), goal)
        err = goal - grip
        moves_xy = (ph == OVER) | (ph == CARRY)
        moves_z = (ph == DESCEND) | (ph == LIFT) | (ph == LOWER)
        a = np.zeros((n, 4))
        a[:, :2] = np.where(moves_xy[:, None], GAIN * err[:, :2], 0.0)
        a[:, 2] = np.where(moves_z, GAIN * err[:, 2], 0.0)
        a[:, 3] = np.select([ph == OPEN, ph == CLOSE, ph >= LIFT], [1.0, -1.0, -1.0], 0.0)
        done = np.select(
            [ph == OPEN, ph == CLOSE, moves_xy, moves_z],
            [finger >= OPEN_WIDTH, finger <= CLOSED_WIDTH,
             np.linalg.norm(err[:, :2], axis=1) < REACHED, np.abs(err[:, 2]) < REACHED],
            False,
        )
        # open/close emit no gripper command on the step they end (the authors' order of checks)
        a[:, 3] = np.where(done & ((ph == OPEN) | (ph == CLOSE)), 0.0, a[:, 3])
        self.phase = np.minimum(ph + done, HOLD)
        a = np.clip(a, -ACTION_CLIP, ACTION_CLIP)
        a[:, :3] += self._rng.normal(0.0, NOISE_STD, size=(n, 3))
        return a.astype(np.float32)
