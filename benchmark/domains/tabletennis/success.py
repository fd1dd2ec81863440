"""Return detection, success (App. E.2) and the factor, on ball tracks.

A track is the true ball position at every policy step, (n, T + 1, 3) (``info["ball_pos"]``).
With dx_t = x_{t+1} − x_t (x along the table's long axis, the robot at −x):

- **return**: the first index r ≥ 1 with dx_{r−1} < 0 and dx_r > 0 — the velocity along the long
  axis has reversed (only a stroke can do that: the table bounces keep its sign).
- **success**: a return with the 0.5 s (``WINDOW`` = 50 steps) after it inside the episode
  (r + 50 ≤ T), during which at every step the ball centre stays at or above the table plane
  (z ≥ 0.76), within 10 cm beyond the long sides (|y| ≤ 0.7625 + 0.1) and the far end
  (x ≤ 1.37 + 0.1), and keeps moving away (dx > 0: a ball the net throws back fails). The near
  end is not checked: the stroke is made behind it.
- **factor**: the return's maximum ball height, max z over indices r … T (the apex of the
  return's flight; later bounces are lower); an episode without a return scores the table
  height 0.76 (below every value of Ω, so a miss never helps a recovery error).

``ReturnTracker`` computes the same success online (the env's reward); a test checks the two agree.
"""

from __future__ import annotations

import numpy as np

from gsd_bench.domains.tabletennis.ball import TABLE_LENGTH, TABLE_WIDTH, TABLE_Z

WINDOW = 50
SIDE_MARGIN = 0.10
Y_LIMIT = TABLE_WIDTH / 2 + SIDE_MARGIN
X_LIMIT = TABLE_LENGTH / 2 + SIDE_MARGIN
NO_RETURN_HEIGHT = TABLE_Z


def _inside(pos: np.ndarray) -> np.ndarray:
    return (pos[..., 2] >= TABLE_Z) & (np.abs(pos[..., 1]) <= Y_LIMIT) & (pos[..., 0] <= X_LIMIT)


def return_index(track: np.ndarray) -> np.ndarray:
    """(n,) index r of the return in each (n, T + 1, 3) track, −1 where the ball never returns."""
    dx = np.diff(np.asarray(track, dtype=np.float64)[..., 0], axis=1)  # (n, T)
    flip = (dx[:, :-1] < 0) & (dx[:, 1:] > 0)  # flip[:, r - 1] ⇔ return at r
    return np.where(flip.any(axis=1), flip.argmax(axis=1) + 1, -1)


def successful(track: np.ndarray) -> np.ndarray:
    """(n,) bool: the return succeeds (module docstring)."""
    track = np.asarray(track, dtype=np.float64)
    n, t1 = track.shape[:2]
    r = return_index(track)
    dx = np.diff(track[..., 0], axis=1)
    ok = np.zeros(n, dtype=bool)
    for i in np.flatnonzero((r >= 1) & (r + WINDOW <= t1 - 1)):
        w = slice(r[i], r[i] + WINDOW + 1)
        ok[i] = bool(_inside(track[i, w]).all() and (dx[i, r[i] : r[i] + WINDOW] > 0).all())
    return ok


def return_height(track: np.ndarray) -> np.ndarray:
    """(n,) the return's maximum ball height (``NO_RETURN_HEIGHT`` without a return)."""
    track = np.asarray(track, dtype=np.float64)
    r = return_index(track)
    t = np.arange(track.shape[1])
    z = np.where(t[None, :] >= r[:, None], track[..., 2], -np.inf)
    return np.where(r >= 1, z.max(axis=1), NO_RETURN_HEIGHT)


class ReturnTracker:
    """``successful`` computed step by step: ``update`` returns 1 at the step a return is confirmed."""

    def __init__(self, n: int) -> None:
        self.n = n

    def reset(self, pos: np.ndarray) -> None:
        self.t = 0
        self.prev = np.asarray(pos, dtype=np.float64).copy()
        self.prev_dx = np.zeros(self.n)
        self.returned_at = np.full(self.n, -1)
        self.ok = np.ones(self.n, dtype=bool)

    def update(self, pos: np.ndarray) -> np.ndarray:
        pos = np.asarray(pos, dtype=np.float64)
        dx = pos[:, 0] - self.prev[:, 0]
        # the index of ``self.prev`` is t; a flip between dx_{t-1} and dx_t is a return at t
        new = (self.returned_at < 0) & (self.t >= 1) & (self.prev_dx < 0) & (dx > 0)
        self.returned_at = np.where(new, self.t, self.returned_at)
        self.ok &= ~new | _inside(self.prev)
        active = (self.returned_at >= 0) & (self.t + 1 <= self.returned_at + WINDOW)
        self.ok &= ~active | ((dx > 0) & _inside(pos))
        self.t += 1
        done = (self.returned_at >= 0) & (self.t == self.returned_at + WINDOW)
        self.prev, self.prev_dx = pos.copy(), dx
        return done & self.ok
