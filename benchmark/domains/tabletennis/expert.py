"""The scripted TableTennis expert: a stroke family from flat pushes to high lobs, one knob ω.

The paper's demonstrations were kinesthetic push and lob strokes by a person on a real WAM; they
are not public, so the strokes here are scripted. Per episode and copy:

1. **Watch** (steps 0–14): the arm holds its ready pose while the ball flies.
2. **Predict** (step 15): fit the launch state to the 16 noisy observed ball positions (least
   squares, gravity and drag taken from the flight model ``ball.py`` and refined twice) and roll
   the model on through the bounce to the striking plane x = ``X_HIT``: the hit time, the ball's
   position and incoming velocity v_in there.
3. **Aim**: the outgoing velocity v_out that gives the return an apex at height ω (the style:
   low ω a flat push, high ω a lob) and lands it at ``LAND_X`` on the centre line — two Newton
   steps on the drag model from the drag-free solution. The paddle's normal and speed follow from
   the frictionless mirror law with the paddle's restitution e: n ∥ v_out − v_in and paddle speed
   along n (v_out·n + e v_in·n) / (1 + e).
4. **Swing**: the paddle centre moves along n at that speed through the contact point (``PRE``
   steps before, ``POST`` after), face normal n; joint targets from PyBullet's IK on a private
   client, chained waypoint to waypoint, planned once; the approach from the ready pose is a
   cosine blend in joint space. The action is the planned next joint position − the observed one.

Commanded ω and measured return height differ (drag, spin from friction, tracking lag);
``SPEC.demo_omegas`` maps a wanted height to the command through a measured calibration.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from gsd_bench.domains.tabletennis.ball import (
    BALL_RADIUS, CONTROL_DT, GRAVITY, PADDLE_RESTITUTION, TABLE_Z, flight,
)
from gsd_bench.domains.tabletennis.env import (
    BASE_ORN, BASE_POS, HOME_Q, LAUNCH_VEL, MAX_DISPLACEMENT, PADDLE_LINK, PADDLE_OFFSET,
    PADDLE_THICKNESS, arm_urdf,
)

WATCH = 15
X_HIT = -1.55
LAND_X = 0.75
PRE = 12
POST = 6
MODEL_DT = 0.002
READY_CENTRE = np.array([-1.85, 0.35, 1.25])
MIN_RISE = 0.05
"""A commanded apex is at least this far above the contact point (the aim needs a rising ball)."""


def paddle_quaternion(normal: np.ndarray) -> np.ndarray:
    """A quaternion (x, y, z, w) whose z axis is ``normal`` (x axis horizontal)."""
    n = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
    x = np.cross([0.0, 0.0, 1.0], n)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-6 else np.array([0.0, 1.0, 0.0])
    return Rotation.from_matrix(np.stack([x, np.cross(n, x), n], axis=1)).as_quat()


class _IK:
    """A private PyBullet client with one arm, for inverse kinematics."""

    def __init__(self) -> None:
        self.c = BulletClient(connection_mode=pb.DIRECT)
        self.arm = self.c.loadURDF(arm_urdf(), BASE_POS.tolist(), BASE_ORN, useFixedBase=True)

    def solve(self, q_start: np.ndarray, centre: np.ndarray, normal: np.ndarray, iters: int = 3) -> np.ndarray:
        """Joint positions putting the paddle centre at ``centre`` with face normal ``normal``."""
        c, arm = self.c, self.arm
        n = np.asarray(normal) / np.linalg.norm(normal)
        frame = (np.asarray(centre) - PADDLE_OFFSET * n).tolist()
        quat = paddle_quaternion(n).tolist()
        for j in range(7):
            c.resetJointState(arm, j, float(q_start[j]))
        q = np.asarray(q_start, dtype=np.float64)
        for _ in range(iters):
            q = np.array(c.calculateInverseKinematics(arm, PADDLE_LINK, frame, quat, maxNumIterations=50,
                                                      residualThreshold=1e-5))
            for j in range(7):
                c.resetJointState(arm, j, float(q[j]))
        return q


@cache
def _ik() -> _IK:
    return _IK()


def fit_launch(obs_ball: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares launch (position, velocity) (n, 3) from noisy ball positions (n, k, 3) at
    steps 0 … k−1, before the bounce: the model's gravity and drag displacement are subtracted
    and the rest fitted as a straight line, twice over."""
    k = obs_ball.shape[1]
    t = np.arange(k) * CONTROL_DT
    design = np.stack([np.ones(k), t], axis=1)
    pinv = np.linalg.pinv(design)  # (2, k)
    vel = np.broadcast_to(LAUNCH_VEL, (len(obs_ball), 3)).astype(np.float64)
    pos = obs_ball[:, 0].astype(np.float64)
    sub = int(round(CONTROL_DT / MODEL_DT))
    for _ in range(3):
        model, _ = flight(pos, vel, (k - 1) * sub, bounce=False, dt=MODEL_DT)
        curved = model[:, ::sub] - (pos[:, None] + vel[:, None] * t[None, :, None])
        coef = np.einsum("ak,nkd->nad", pinv, obs_ball - curved)
        pos, vel = coef[:, 0], coef[:, 1]
    return pos, vel


def predict_hit(pos: np.ndarray, vel: np.ndarray, steps_after: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hit step (n,) counted from the launch, ball position (n, 3), velocity (n, 3)) where the
    model's ball first crosses x = ``X_HIT``; ``steps_after`` bounds the search (policy steps)."""
    sub = int(round(CONTROL_DT / MODEL_DT))
    p, v = flight(pos, vel, steps_after * sub, dt=MODEL_DT)
    crossed = p[:, :, 0] <= X_HIT
    k = np.where(crossed.any(axis=1), crossed.argmax(axis=1), p.shape[1] - 1)
    rows = np.arange(len(pos))
    return k / sub, p[rows, k], v[rows, k]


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
    return _ik().solve(HOME_Q, READY_CENTRE, np.array([1.0, 0.0, 0.0]), iters=8)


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
        self._plan: np.ndarray | None = None  # (n, HORIZON + 1, 7) joint targets

    def _make_plan(self, q_now: np.ndarray) -> np.ndarray:
        n = len(self.apex)
        pos, vel = fit_launch(np.stack(self._seen, axis=1))
        k_hit, p_hit, v_in = predict_hit(pos, vel, 150)
        v_out = aim(p_hit, self.apex)
        normal, speed = mirror(v_in, v_out)
        horizon = 200
        plan = np.repeat(q_now[:, None], horizon + 2, axis=1)
        ik = _ik()
        for i in range(n):
            hit = int(round(k_hit[i]))
            start = max(hit - PRE, self.t + 3)
            contact = p_hit[i] - (BALL_RADIUS + PADDLE_THICKNESS / 2) * normal[i]
            q = ready_q()
            way = []
            for s in range(start, min(hit + POST, horizon + 1) + 1):
                centre = contact + normal[i] * speed[i] * (s - k_hit[i]) * CONTROL_DT
                q = ik.solve(q, centre, normal[i], iters=2)
                way.append(q)
            way = np.array(way)
            blend = np.arange(self.t, start + 1)
            w = 0.5 - 0.5 * np.cos(np.pi * (blend - self.t) / max(start - self.t, 1))
            plan[i, blend] = q_now[i] + w[:, None] * (way[0] - q_now[i])
            stop = start + len(way)
            plan[i, start:stop] = way
            plan[i, stop:] = way[-1]
        return plan

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        q = obs[:, :7]
        self._seen.append(obs[:, 7:10])
        if self._plan is None and len(self._seen) == WATCH + 1:
            self._plan = self._make_plan(q)
        if self._plan is None:
            target = np.broadcast_to(ready_q(), q.shape)
        else:
            target = self._plan[:, min(self.t + 1, self._plan.shape[1] - 1)]
        self.t += 1
        return np.clip(target - q, -MAX_DISPLACEMENT, MAX_DISPLACEMENT).astype(np.float32)
