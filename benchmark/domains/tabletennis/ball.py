"""Ball-flight constants and a NumPy model of the flight (the expert's predictor, the tests' reference).

The simulator applies the aerodynamic drag F = −½ ρ C_d A ‖v‖ v as an external force at every
physics substep; no Magnus lift (the launcher gives the ball no spin, and the strokes are aimed
with the frictionless mirror law, so spin stays small — docs/tabletennis.md). ``flight`` integrates
the same force with the simulator's scheme (semi-implicit Euler at the physics step) and bounces
the ball off the table top as Bullet does with the env's contact settings (``env.CONTACT_ERP``,
``env.CONTACT_PROCESSING_THRESHOLD``): at the first step that *starts* with the ball overlapping
the table, its vertical velocity is reversed and scaled by the table's restitution and its slide
slowed by Coulomb friction, with no position correction. It reproduces PyBullet's ball to ≈ 1e-12 m
through the bounce (a test checks it); the expert predicts with it and the tests check PyBullet's
flight against it and against closed forms.

Such a discrete bounce depends on where within its 2 ms step the ball reaches the table: the ball
that overlaps by d when the step starts rebounds from d below the surface, so its later track lies
d (1 + e) (0 … 1 cm) below the continuous bounce's, discontinuously in the launch state (a
bounce one step later also leaves g·dt·(1 + e) slower; the two tracks cross ≈ 0.28 s later).
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81
BALL_RADIUS = 0.020
BALL_MASS = 0.0027
AIR_DENSITY = 1.29
DRAG_COEFFICIENT = 0.4
DRAG_K = 0.5 * AIR_DENSITY * DRAG_COEFFICIENT * np.pi * BALL_RADIUS**2
"""Drag force = −DRAG_K ‖v‖ v (N), ≈ 3.24e-4 kg/m: a 5 m/s ball decelerates by ≈ 3 m/s²."""

TABLE_LENGTH = 2.74
TABLE_WIDTH = 1.525
TABLE_Z = 0.76
"""Height of the table's top surface (m)."""
NET_HEIGHT = 0.1525
TABLE_RESTITUTION = 0.9
PADDLE_RESTITUTION = 0.78
BALL_RESTITUTION = 1.0
"""Bullet multiplies the two bodies' restitutions: ball-table 0.9, ball-paddle 0.78."""

BOUNCE_FRICTION = 0.1
"""Ball-table Coulomb friction (Bullet multiplies the table's 0.1 by the ball's 1.0): a bounce
takes μ (1 + e) |v_z| off the sliding speed (at most 2/7 of it, when the ball starts rolling) —
≈ 0.46 m/s off the launcher's ball, which the frictionless bounce missed (the hit came ≈ 30 ms
late)."""

PHYSICS_DT = 0.002
SUBSTEPS = 5
CONTROL_DT = PHYSICS_DT * SUBSTEPS
"""100 Hz control, 5 physics substeps of 2 ms each."""


def drag_accel(v: np.ndarray) -> np.ndarray:
    """Drag acceleration (…, 3) for velocities (…, 3)."""
    return -(DRAG_K / BALL_MASS) * np.linalg.norm(v, axis=-1, keepdims=True) * v


def flight(
    pos: np.ndarray, vel: np.ndarray, steps: int, *, drag: bool = True, bounce: bool = True,
    dt: float = PHYSICS_DT,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (n, steps + 1, 3) of balls from (n, 3) starts, ``steps`` × ``dt``.

    Semi-implicit Euler (velocity first), as Bullet integrates. A ball whose centre is below
    ``TABLE_Z + BALL_RADIUS`` over the table's footprint at the start of a step and whose updated
    velocity points down bounces in that step (Bullet's contact, resolved before the position
    update): the vertical velocity is reversed and scaled by the table's restitution, the slide
    slowed by μ (1 + e) |v_z| (at most 2/7 of it, when the ball starts rolling); the position is
    not corrected. Exact for Bullet's ball only at ``dt = PHYSICS_DT``.
    """
    p = np.array(pos, dtype=np.float64).reshape(-1, 3)
    v = np.array(vel, dtype=np.float64).reshape(-1, 3)
    ps, vs = [p.copy()], [v.copy()]
    g = np.array([0.0, 0.0, -GRAVITY])
    for _ in range(steps):
        a = g + (drag_accel(v) if drag else 0.0)
        v = v + a * dt
        if bounce:
            hit = ((p[:, 2] < TABLE_Z + BALL_RADIUS) & (v[:, 2] < 0)
                   & (np.abs(p[:, 0]) <= TABLE_LENGTH / 2) & (np.abs(p[:, 1]) <= TABLE_WIDTH / 2))
            if hit.any():
                slide = np.linalg.norm(v[hit, :2], axis=1, keepdims=True)
                dv = np.minimum(BOUNCE_FRICTION * (1 + TABLE_RESTITUTION) * np.abs(v[hit, 2:]), 2 / 7 * slide)
                v[hit, :2] -= dv * v[hit, :2] / np.maximum(slide, 1e-9)
                v[hit, 2] *= -TABLE_RESTITUTION
        p = p + v * dt
        ps.append(p.copy())
        vs.append(v.copy())
    return np.stack(ps, axis=1), np.stack(vs, axis=1)
