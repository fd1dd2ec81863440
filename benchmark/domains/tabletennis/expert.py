"""The scripted TableTennis expert: a stroke family from flat pushes to high lobs, one knob ω.

The paper's demonstrations were kinesthetic push and lob strokes by a person on a real WAM; they
are not public, so the strokes here are scripted. Per episode and copy:

1. **Watch** (steps 0–14): the arm holds its ready pose while the ball flies.
2. **Predict** (step 15): fit the launch state to the 16 noisy observed ball positions (least
   squares, gravity and drag taken from the flight model ``ball.py``, three passes) and roll the
   model on through the bounce to the striking plane x = ``X_HIT``: the hit time, the ball's
   position and incoming velocity v_in there. ``ball.flight`` is Bullet's own ball (to ≈ 1e-12 m),
   so the prediction's error is the fit's.
3. **Aim**: the outgoing velocity v_out that gives the return an apex at height ω (the style:
   low ω a flat push, high ω a lob) and lands it at ``LAND_X`` on the centre line — Newton steps
   on the drag model from the drag-free solution. The paddle's normal and speed follow from the
   frictionless mirror law with the paddle's restitution e: n ∥ v_out − v_in and paddle speed
   along n (v_out·n + e v_in·n) / (1 + e).
4. **Swing**: from a rest point behind the contact the paddle centre accelerates along n
   (smoothstep, ``ACC`` steps), moves at that speed through the contact point (``PRE`` steps
   before, ``POST`` after), face normal n; joint targets from damped-least-squares IK (5-D task:
   centre and normal; null space away from the joint limits) on a private client, waypoint to
   waypoint; the approach from the ready pose is a cubic blend in joint space. The action is the
   planned next joint position − the observed one.
5. **Re-plan** (closed loop, ``REPLAN_LEAD`` steps before the swing starts, ≈ step 57): refit the
   launch on every observation before the bounce (``refit``: ≈ 43 instead of 16, the hit time's
   error falls from ≈ 3 ms to ≈ 1 ms), re-predict, re-aim and re-plan the swing, IK warm-started
   from the first plan so that the arm stays on its branch.

Commanded ω and measured return height differ by a smooth amount (the bounce's spin and the
paddle's friction, which the mirror law leaves out); ``SPEC.demo_omegas`` maps a wanted height to
the command through a measured calibration (``calibration.py``).
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.spatial.transform import Rotation

from gsd_bench.domains.tabletennis.ball import (
    BALL_RADIUS, CONTROL_DT, GRAVITY, PADDLE_RESTITUTION, TABLE_Z, flight,
)
from gsd_bench.domains.tabletennis.env import (
    BASE_ORN, BASE_POS, HOME_Q, LAUNCH_VEL, MAX_DISPLACEMENT, PADDLE_LINK, PADDLE_OFFSET,
    PADDLE_THICKNESS, arm_urdf, direct_client,
)

WATCH = 15
X_HIT = -1.55
LAND_X = 0.75
PRE = 6
"""Steps at full paddle speed before the contact."""
ACC = 8
"""Steps over which the paddle accelerates from rest to its speed (smoothstep)."""
POST = 6
REPLAN_LEAD = 2
"""The closed-loop re-plan (``refit``) is made this many steps before the swing starts."""
MODEL_DT = 0.002
READY_CENTRE = np.array([-1.85, 0.35, 1.25])
MIN_RISE = 0.05
"""A commanded apex is at least this far above the contact point (the aim needs a rising ball)."""


JOINT_LIMITS = np.array([2.967, 2.094, 2.967, 2.094, 2.967, 2.094, 3.054])
"""|q| limits of the iiwa's joints (rad, from its URDF; Bullet enforces them)."""
IK_DAMPING = 1e-3
IK_LIMIT_GAIN = 0.02
IK_TOLERANCE = 1e-5
IK_MAX_STEP = 0.1
"""Largest joint change of one IK iteration (rad): full Gauss-Newton steps from far away can jump
to another branch."""


class _IK:
    """A private PyBullet client with one arm, for inverse kinematics of the paddle.

    The task is 5-dimensional: the paddle centre (3) and its face normal (2; the disc is symmetric
    about it), so the 7-joint arm has a 2-dimensional null space. ``solve`` is damped least squares
    from a start configuration, the null space descending Σ (q / limit)⁴ (joint-limit avoidance):
    started from the previous waypoint it moves the joints as little as the task allows, so a swing
    and its re-plan stay on the same branch."""

    def __init__(self) -> None:
        self.c = direct_client()
        self.arm = self.c.loadURDF(arm_urdf(), BASE_POS.tolist(), BASE_ORN, useFixedBase=True)
        self.base = Rotation.from_quat(BASE_ORN).as_matrix()
        """Bullet's ``calculateJacobian`` answers in the base frame (the arm hangs upside down)."""

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(paddle centre, face normal) at joint positions q."""
        c, arm = self.c, self.arm
        for j in range(7):
            c.resetJointState(arm, j, float(q[j]))
        ls = c.getLinkState(arm, PADDLE_LINK, computeForwardKinematics=1)
        normal = Rotation.from_quat(ls[5]).as_matrix()[:, 2]
        return np.asarray(ls[0]), normal  # the paddle link's centre of mass is the disc's centre

    def solve(self, q_start: np.ndarray, centre: np.ndarray, normal: np.ndarray, iters: int = 30,
              min_iters: int = 2) -> np.ndarray:
        """Joint positions putting the paddle centre at ``centre`` with face normal ``normal``."""
        c, arm = self.c, self.arm
        target_n = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
        q = np.asarray(q_start, dtype=np.float64).copy()
        zeros = [0.0] * 7
        for it in range(iters):
            pos, z = self.pose(q)
            err = np.concatenate([np.asarray(centre) - pos, np.cross(z, target_n)])
            lin, ang = c.calculateJacobian(arm, PADDLE_LINK, [0.0, 0.0, PADDLE_OFFSET], q.tolist(), zeros, zeros)
            lin, ang = self.base @ np.asarray(lin), self.base @ np.asarray(ang)  # base frame -> world
            jac = np.vstack([lin, (np.eye(3) - np.outer(z, z)) @ ang])
            inv = jac.T @ np.linalg.inv(jac @ jac.T + IK_DAMPING**2 * np.eye(6))
            grad = 4 * q**3 / JOINT_LIMITS**4
            step = inv @ err - IK_LIMIT_GAIN * (np.eye(7) - inv @ jac) @ grad
            step *= min(1.0, IK_MAX_STEP / np.abs(step).max())
            q = np.clip(q + step, -0.99 * JOINT_LIMITS, 0.99 * JOINT_LIMITS)
            if it + 1 >= min_iters and np.abs(err).max() < IK_TOLERANCE:
                break
        return q


@cache
def _ik() -> _IK:
    return _IK()


def fit_launch(obs_ball: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares launch (position, velocity) (n, 3) from noisy ball positions (n, k, 3) at
    steps 0 … k−1, before the bounce: the model's gravity and drag displacement are subtracted
    and the rest fitted as a straight line, three times over. ``mask`` (n, k) bool picks each
    copy's observations (default: all); every copy needs at least two."""
    obs_ball = np.asarray(obs_ball, dtype=np.float64)
    n, k = obs_ball.shape[:2]
    w = np.ones((n, k)) if mask is None else np.asarray(mask, dtype=np.float64)
    t = np.arange(k) * CONTROL_DT
    # per-copy weighted normal equations of the line a + b t
    s0, s1, s2 = w.sum(axis=1), w @ t, w @ t**2
    det = s0 * s2 - s1**2
    vel = np.broadcast_to(LAUNCH_VEL, (n, 3)).astype(np.float64)
    pos = obs_ball[:, 0].copy()
    sub = int(round(CONTROL_DT / MODEL_DT))
    for _ in range(3):
        model, _ = flight(pos, vel, (k - 1) * sub, bounce=False, dt=MODEL_DT)
        curved = model[:, ::sub] - (pos[:, None] + vel[:, None] * t[None, :, None])
        r = (obs_ball - curved) * w[:, :, None]
        b0, b1 = r.sum(axis=1), np.einsum("nkd,k->nd", r, t)
        pos = (s2[:, None] * b0 - s1[:, None] * b1) / det[:, None]
        vel = (s0[:, None] * b1 - s1[:, None] * b0) / det[:, None]
    return pos, vel


def bounce_step(pos: np.ndarray, vel: np.ndarray, steps: int) -> np.ndarray:
    """(n,) the model's bounce time in policy steps from the launch (the first physics step moving
    the ball up again), ``steps`` + 1 where it does not bounce within ``steps`` policy steps."""
    sub = int(round(CONTROL_DT / MODEL_DT))
    _, v = flight(pos, vel, steps * sub, dt=MODEL_DT)
    up = (v[:, 1:, 2] > 0) & (v[:, :-1, 2] <= 0)
    return np.where(up.any(axis=1), (up.argmax(axis=1) + 1) / sub, steps + 1.0)


def refit(obs_ball: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closed-loop estimate: the launch (position, velocity), (n, 3) each, refitted on every
    observation made before the bounce (its time from the first estimate ``pos``, ``vel``, with a
    step's margin) out of ``obs_ball`` (n, k, 3) at steps 0 … k−1.

    With the ≈ 43 observations before the bounce instead of the first 16 the launch velocity's error
    falls from ≈ 0.026 to ≈ 0.007 m/s, and the model then predicts the world's ball at the striking
    plane to ≈ 1 mm and 1 ms (``ball.flight`` is Bullet's own flight). Observations after the bounce
    are not needed: where the fit misplaces the bounce by one physics step (the world's ball bounces
    d (1 + e) lower, ``ball.py``, but also leaves g·dt·(1 + e) faster), the two tracks cross again
    ≈ 0.28 s after the bounce, close to the hit."""
    obs_ball = np.asarray(obs_ball, dtype=np.float64)
    k = obs_ball.shape[1]
    before = np.arange(k)[None, :] <= np.floor(bounce_step(pos, vel, k))[:, None] - 2
    before[:, :2] = True
    return fit_launch(obs_ball, before)


def predict_hit(pos: np.ndarray, vel: np.ndarray, steps_after: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hit step (n,) counted from the launch, ball position (n, 3), velocity (n, 3)) where the
    model's ball first crosses x = ``X_HIT`` (interpolated within the physics step);
    ``steps_after`` bounds the search (policy steps)."""
    sub = int(round(CONTROL_DT / MODEL_DT))
    p, v = flight(pos, vel, steps_after * sub, dt=MODEL_DT)
    crossed = p[:, :, 0] <= X_HIT
    k = np.where(crossed.any(axis=1), crossed.argmax(axis=1), p.shape[1] - 1)
    rows = np.arange(len(pos))
    before = np.maximum(k - 1, 0)
    dx = p[rows, before, 0] - p[rows, k, 0]
    f = np.clip(np.where(dx > 0, (p[rows, before, 0] - X_HIT) / np.where(dx > 0, dx, 1.0), 1.0), 0.0, 1.0)
    hit = p[rows, before] + f[:, None] * (p[rows, k] - p[rows, before])
    return (before + f) / sub, hit, v[rows, k]


def _landing(p0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(apex z, landing x) of model flights from p0 with v0 (no bounce)."""
    p, v = flight(p0, v0, 600, bounce=False, dt=0.004)
    z = p[:, :, 2]
    down = (z <= TABLE_Z + BALL_RADIUS) & (v[:, :, 2] < 0)
    k = np.where(down.any(axis=1), down.argmax(axis=1), z.shape[1] - 1)
    return z.max(axis=1), p[np.arange(len(p0)), k, 0]


def aim(p_hit: np.ndarray, apex: np.ndarray) -> np.ndarray:
    """Outgoing velocities (n, 3) from ``p_hit`` whose model flight peaks at ``apex`` and lands
    at x = ``LAND_X``, y = 0."""
    apex = np.maximum(apex, p_hit[:, 2] + MIN_RISE)
    h = apex - p_hit[:, 2]
    vz = np.sqrt(2 * GRAVITY * h)
    t = vz / GRAVITY + np.sqrt(2 * np.maximum(apex - TABLE_Z - BALL_RADIUS, 0.02) / GRAVITY)
    vx = (LAND_X - p_hit[:, 0]) / t
    vy = -p_hit[:, 1] / t
    x = np.stack([vx, vz], axis=1)
    goal = np.stack([apex, np.full_like(apex, LAND_X)], axis=1)
    for _ in range(3):
        def f(xv):
            a, lx = _landing(p_hit, np.stack([xv[:, 0], vy, xv[:, 1]], axis=1))
            return np.stack([a, lx], axis=1)
        f0, eps = f(x), 1e-3
        jac = np.stack([(f(x + eps * np.eye(2)[j]) - f0) / eps for j in range(2)], axis=2)
        x = x - np.einsum("nij,nj->ni", np.linalg.pinv(jac), f0 - goal)
    return np.stack([x[:, 0], vy, x[:, 1]], axis=1)


def mirror(v_in: np.ndarray, v_out: np.ndarray, e: float = PADDLE_RESTITUTION) -> tuple[np.ndarray, np.ndarray]:
    """(paddle normal (n, 3), paddle speed along it (n,)) that turn v_in into v_out (frictionless)."""
    n = v_out - v_in
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    speed = (np.einsum("nd,nd->n", v_out, n) + e * np.einsum("nd,nd->n", v_in, n)) / (1 + e)
    return n, speed


@cache
def ready_q() -> np.ndarray:
    """The ready pose (paddle centre at ``READY_CENTRE``, face +x), from ``HOME_Q``."""
    return _ik().solve(HOME_Q, READY_CENTRE, np.array([1.0, 0.0, 0.0]), iters=400, min_iters=400)


class TableTennisExpert:
    """The expert for n commanded return heights ω at once (one behaviour per ω)."""

    def __init__(self, apex: np.ndarray, seed: int) -> None:
        self.apex = np.asarray(apex, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(self.apex)):
            raise ValueError("apex contains NaN or inf")
        self.seed = int(seed)  # the expert is deterministic given its observations
        self.reset()

    def reset(self) -> None:
        self.t = 0
        self._seen: list[np.ndarray] = []
        self._plan: np.ndarray | None = None  # (n, HORIZON + 2, 7) joint targets
        self._replan_at = np.full(len(self.apex), -1)
        self._launch: tuple[np.ndarray, np.ndarray] | None = None

    def _fill(self, i: int, t0: int, q0: np.ndarray, v0: np.ndarray, k_hit: float, p_hit: np.ndarray,
              normal: np.ndarray, speed: float, warm: np.ndarray | None = None) -> int:
        """Write copy i's targets from step t0 on: a cubic (Hermite) approach from ``q0`` moving at
        ``v0`` (rad per step) to the backswing's rest point, the swing (the paddle accelerates
        along the normal over ``ACC`` steps, then moves at ``speed`` through the contact), then
        hold. IK starts from ``warm``'s targets where given (a re-plan stays in the null space of
        the plan it corrects), else chains from the ready pose. Returns the swing's first step."""
        horizon = self._plan.shape[1] - 2
        hit = int(round(k_hit))
        cruise = hit - PRE
        start = max(cruise - ACC, t0 + 2)
        acc = max(cruise - start, 0)
        contact = p_hit - (BALL_RADIUS + PADDLE_THICKNESS / 2) * normal
        ik = _ik()
        q = ready_q()
        way = []
        for s in range(start, min(hit + POST, horizon + 1) + 1):
            d = speed * (s - k_hit) * CONTROL_DT  # along the normal, from the contact
            if s < cruise:  # smoothstep speed 3τ² − 2τ³ from rest
                tau = (s - start) / acc
                d = speed * (cruise - k_hit) * CONTROL_DT - speed * acc * CONTROL_DT * (0.5 - tau**3 + tau**4 / 2)
            q = ik.solve(q if warm is None else warm[s], contact + normal * d, normal)
            way.append(q)
        way = np.array(way)
        span = start - t0
        tau = (np.arange(t0, start + 1) - t0)[:, None] / span
        h00, h10, h01 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau, -2 * tau**3 + 3 * tau**2
        self._plan[i, t0:start + 1] = h00 * q0 + h10 * span * v0 + h01 * way[0]
        stop = start + len(way)
        self._plan[i, start:stop] = way
        self._plan[i, stop:] = way[-1]
        return start

    def _strike(self, idx: np.ndarray, k_hit: np.ndarray, p_hit: np.ndarray, v_in: np.ndarray,
                q0: np.ndarray, v0: np.ndarray, warm: np.ndarray | None = None) -> list[int]:
        v_out = aim(p_hit, self.apex[idx])
        normal, speed = mirror(v_in, v_out)
        return [self._fill(i, self.t, q0[j], v0[j], k_hit[j], p_hit[j], normal[j], speed[j],
                           None if warm is None else warm[j]) for j, i in enumerate(idx)]

    def _make_plan(self, q_now: np.ndarray) -> None:
        n = len(self.apex)
        self._plan = np.repeat(q_now[:, None], 200 + 2, axis=1)
        pos, vel = fit_launch(np.stack(self._seen, axis=1))
        self._launch = (pos, vel)
        k_hit, p_hit, v_in = predict_hit(pos, vel, 150)
        starts = self._strike(np.arange(n), k_hit, p_hit, v_in, q_now, np.zeros_like(q_now))
        self._replan_at = np.maximum(np.array(starts) - REPLAN_LEAD, self.t + 1)

    def _replan(self, idx: np.ndarray) -> None:
        """Closed loop: re-estimate the ball from every observation so far (``refit``) and re-aim."""
        seen = np.stack(self._seen, axis=1)[idx]
        pos, vel = refit(seen, self._launch[0][idx], self._launch[1][idx])
        k_hit, p_hit, v_in = predict_hit(pos, vel, 150)
        t = self.t
        old = self._plan[idx].copy()
        self._strike(idx, k_hit, p_hit, v_in, old[:, t], old[:, t] - old[:, t - 1], warm=old)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        q = obs[:, :7]
        self._seen.append(obs[:, 7:10])
        if self._plan is None and len(self._seen) == WATCH + 1:
            self._make_plan(q)
        elif self._plan is not None:
            due = np.flatnonzero(self._replan_at == self.t)
            if len(due):
                self._replan(due)
        if self._plan is None:
            target = np.broadcast_to(ready_q(), q.shape)
        else:
            target = self._plan[:, min(self.t + 1, self._plan.shape[1] - 1)]
        self.t += 1
        return np.clip(target - q, -MAX_DISPLACEMENT, MAX_DISPLACEMENT).astype(np.float32)
