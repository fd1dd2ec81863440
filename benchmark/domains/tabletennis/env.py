"""The batched TableTennis environment: PyBullet (DIRECT) scenes of a table, a net, a launched ball
and an upside-down KUKA iiwa with a paddle, stepped together.

Scene (one per copy; copies share a PyBullet client, ``COPIES_PER_CLIENT`` to a client, placed
``SPACING`` m apart along y so that they never touch — Bullet solves the separate islands
independently, and a client holds at most 1024 of them anyway):

- table: a box, top at z = 0.76 m, 2.74 × 1.525 m, centred at the origin, long axis x; net a
  thin box at x = 0, 0.1525 m above the top. Restitution 0.9 (× the ball's 1.0).
- ball: 40 mm, 2.7 g sphere, no damping, drag −½ρC_dA‖v‖v applied at every 2 ms substep
  (``ball.py``); launched at t = 0 from (1.6, 0, 1.0) with velocity (−5.5, 0, 2.0) m/s plus
  N(0, 0.01²) on each position and N(0, 0.05²) on each velocity component: it clears the net,
  bounces on the robot's half at x ≈ −0.7 and reaches the striking plane x ≈ −1.55 near its
  apex (z ≈ 1.05) at t ≈ 0.7 s.
- arm: pybullet_data's KUKA iiwa (7 DoF; no Barrett WAM ships with pybullet_data) mounted upside
  down at (−2.0, 0, 1.9) with a paddle generated here — a disc of radius 0.075 m and thickness
  0.012 m on the flange, face normal along the flange axis, restitution 0.78, low friction.
  Position control (Bullet's motor: ``MOTOR_GAIN``, force 300 N·m).

Step (100 Hz): action a ∈ [−0.1, 0.1]⁷ rad is a joint displacement; over the 5 substeps of 2 ms
the motor's velocity target is a / 10 ms and its position target q + a·k/5 at substep k = 0 … 4
(q the measured joints): where the joint should be when the substep starts, so that the position
term only corrects a lag (``MOTOR_GAIN``). Contacts: ``CONTACT_PROCESSING_THRESHOLD``,
``CONTACT_ERP``. Observation (10, float32): the 7 joint
positions and the ball position + N(0, 0.005²) per axis. ``info``: the true ``ball_pos`` (n, 3).
Reward 1 at the step the return is confirmed successful (``success.py``), else 0: the return is
the number of successful returns (0 or 1).

Randomness: ``reset(seed)`` draws the launch and every observation-noise draw of the episode from
``np.random.default_rng(seed)``; ``reset()`` without a seed continues the generator made from the
constructor's seed. Each reset restores a saved Bullet state, so an episode depends only on its
seed and the actions.
"""

from __future__ import annotations

import os
import sys
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data
from pybullet_utils.bullet_client import BulletClient

from gsd_bench.domains.tabletennis.ball import (
    BALL_MASS, BALL_RADIUS, BALL_RESTITUTION, CONTROL_DT, DRAG_K, NET_HEIGHT, PADDLE_RESTITUTION, PHYSICS_DT,
    SUBSTEPS, TABLE_LENGTH, TABLE_RESTITUTION, TABLE_WIDTH, TABLE_Z,
)
from gsd_bench.domains.tabletennis.success import ReturnTracker

HORIZON = 200
OBS_DIM = 10
ACT_DIM = 7
MAX_DISPLACEMENT = 0.1
"""Largest joint displacement per 10 ms step (rad): 10 rad/s, the iiwa URDF's velocity limit."""
OBS_NOISE = 0.005
LAUNCH_POS = np.array([1.6, 0.0, 1.0])
LAUNCH_VEL = np.array([-5.5, 0.0, 2.0])
LAUNCH_POS_NOISE = 0.01
LAUNCH_VEL_NOISE = 0.05
BASE_POS = np.array([-2.0, 0.0, 1.9])
"""1.9 m, not 2.0: from 2.0 m the backswing of a lob (paddle tilted up, 0.25 m below the contact) is
out of the arm's reach within its joint limits."""
BASE_ORN = (1.0, 0.0, 0.0, 0.0)
"""Upside down: 180° about x (quaternion x, y, z, w)."""
HOME_Q = np.array([1.172, 0.074, 0.401, 1.967, 1.599, -1.578, -0.01])
"""Joint positions at reset: the ready pose, paddle centre at (−1.85, 0.35, 1.25) facing +x, clear
of the incoming ball (``expert.ready_q``): of the poses that place the paddle so, the one farthest
from the joint limits (Σ (q / limit)⁴ least; the first pose had joint 6 within 0.18 rad of its
limit, and lobs drove it into the limit)."""
MOTOR_GAIN = 0.3
MOTOR_FORCE = 300.0
PADDLE_RADIUS = 0.075
PADDLE_THICKNESS = 0.012
PADDLE_OFFSET = 0.06
"""Paddle centre along the flange axis from the flange (link 7 frame)."""
TABLE_FRICTION = 0.1
PADDLE_FRICTION = 0.1
CONTACT_PROCESSING_THRESHOLD = 0.0
CONTACT_ERP = 0.0
"""Contacts are processed only once the bodies overlap, and no position correction pushes them
apart: a contact's impulse is then the restitution (and Coulomb friction) of the relative velocity
alone. With Bullet's defaults (speculative contacts within a margin, penetration corrected at
ERP 0.2) the ball's effective restitution depended on where within the 2 ms step the contact fell:
table 0.93 ± 0.04 over launches, paddle 0.76–0.87 — the largest part of the return height's
scatter (docs/tabletennis.md). With these two settings the table's is 0.897 for every launch."""
COPIES_PER_CLIENT = 16
SPACING = 10.0
ARM_JOINTS = tuple(range(7))
PADDLE_LINK = 7


@cache
def arm_urdf() -> str:
    """Path of the iiwa-with-paddle URDF: pybullet_data's ``kuka_iiwa/model.urdf`` with absolute
    mesh paths and a paddle link appended, written once per process into a temporary folder."""
    src = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
    text = src.read_text().replace('filename="meshes/', f'filename="{src.parent}/meshes/')
    r, h, off = PADDLE_RADIUS, PADDLE_THICKNESS, PADDLE_OFFSET
    paddle = f"""
  <link name="paddle">
    <inertial><origin xyz="0 0 {off}"/><mass value="0.15"/>
      <inertia ixx="2e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="4e-4"/></inertial>
    <visual><origin xyz="0 0 {off}"/><geometry><cylinder radius="{r}" length="{h}"/></geometry></visual>
    <collision><origin xyz="0 0 {off}"/><geometry><cylinder radius="{r}" length="{h}"/></geometry></collision>
  </link>
  <joint name="paddle_joint" type="fixed">
    <parent link="lbr_iiwa_link_7"/><child link="paddle"/><origin xyz="0 0 0"/>
  </joint>
</robot>"""
    text = text.replace("</robot>", paddle)
    folder = Path(tempfile.mkdtemp(prefix="gsd_bench_tt_"))
    path = folder / "iiwa_paddle.urdf"
    path.write_text(text)
    return str(path)


def direct_client() -> BulletClient:
    """A DIRECT-mode PyBullet client. Connecting makes the C library print ``argv[0]=`` to the
    process's stdout; it is sent to /dev/null (at the file-descriptor level, where it is written)
    so that it does not land in a user's tables."""
    sys.stdout.flush()
    saved, sink = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(sink, 1)
        return BulletClient(connection_mode=pb.DIRECT)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(sink)


class _Client:
    """One PyBullet client holding ``k`` copies of the scene."""

    def __init__(self, k: int) -> None:
        self.c = c = direct_client()
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=PHYSICS_DT, numSubSteps=1, deterministicOverlappingPairs=1,
                                    contactERP=CONTACT_ERP)
        half = [TABLE_LENGTH / 2, TABLE_WIDTH / 2, 0.015]
        table_shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        net_shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.005, 0.915, NET_HEIGHT / 2])
        ball_shape = c.createCollisionShape(pb.GEOM_SPHERE, radius=BALL_RADIUS)
        self.arms, self.balls, self.offsets = [], [], []
        for i in range(k):
            off = np.array([0.0, i * SPACING, 0.0])
            table = c.createMultiBody(0, table_shape, basePosition=off + [0, 0, TABLE_Z - 0.015])
            net = c.createMultiBody(0, net_shape, basePosition=off + [0, 0, TABLE_Z + NET_HEIGHT / 2])
            for body in (table, net):
                c.changeDynamics(body, -1, restitution=TABLE_RESTITUTION, lateralFriction=TABLE_FRICTION)
            arm = c.loadURDF(arm_urdf(), (BASE_POS + off).tolist(), BASE_ORN, useFixedBase=True)
            c.changeDynamics(arm, PADDLE_LINK, restitution=PADDLE_RESTITUTION, lateralFriction=PADDLE_FRICTION)
            for j in ARM_JOINTS:
                c.resetJointState(arm, j, HOME_Q[j])
            ball = c.createMultiBody(BALL_MASS, ball_shape, basePosition=(LAUNCH_POS + off).tolist())
            c.changeDynamics(ball, -1, restitution=BALL_RESTITUTION, linearDamping=0.0, angularDamping=0.0,
                             lateralFriction=1.0, rollingFriction=0.0, spinningFriction=0.0,
                             ccdSweptSphereRadius=BALL_RADIUS * 0.9)
            self.arms.append(arm)
            self.balls.append(ball)
            self.offsets.append(off)
        self.offsets = np.array(self.offsets)
        for body in range(c.getNumBodies()):
            for link in range(-1, c.getNumJoints(body)):
                c.changeDynamics(body, link, contactProcessingThreshold=CONTACT_PROCESSING_THRESHOLD)
        self.state = c.saveState()


class TableTennisEnv:
    """``num_envs`` table-tennis scenes stepped together (see the module docstring)."""

    def __init__(self, num_envs: int, seed: int | None = None, *, drag: bool = True) -> None:
        self.num_envs = n = int(num_envs)
        if n < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        self.horizon = HORIZON
        self.drag = bool(drag)
        sizes = [min(COPIES_PER_CLIENT, n - s) for s in range(0, n, COPIES_PER_CLIENT)]
        self._clients = [_Client(k) for k in sizes]
        self._rng = np.random.default_rng(seed)
        self._q = np.zeros((n, 7))
        self._ball = np.zeros((n, 3))
        self._tracker = ReturnTracker(n)

    # -- simulator access ----------------------------------------------------------------------

    def _copies(self):
        i = 0
        for cl in self._clients:
            for arm, ball, off in zip(cl.arms, cl.balls, cl.offsets):
                yield i, cl.c, arm, ball, off
                i += 1

    def _read(self) -> None:
        for i, c, arm, ball, off in self._copies():
            self._q[i] = [s[0] for s in c.getJointStates(arm, ARM_JOINTS)]
            self._ball[i] = np.asarray(c.getBasePositionAndOrientation(ball)[0]) - off

    def _observe(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        noisy = self._ball + self._rng.normal(0.0, OBS_NOISE, size=self._ball.shape)
        obs = np.concatenate([self._q, noisy], axis=1).astype(np.float32)
        return obs, {"ball_pos": self._ball.copy()}

    def launch_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) of each copy's ball at the last reset, (n, 3) each."""
        return self._launch_pos.copy(), self._launch_vel.copy()

    # -- BatchedEnv ----------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        n = self.num_envs
        self._launch_pos = LAUNCH_POS + self._rng.normal(0.0, LAUNCH_POS_NOISE, size=(n, 3))
        self._launch_vel = LAUNCH_VEL + self._rng.normal(0.0, LAUNCH_VEL_NOISE, size=(n, 3))
        return self.reset_to(self._launch_pos, self._launch_vel)

    def reset_to(self, ball_pos: np.ndarray, ball_vel: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start episodes with the given ball positions and velocities ((3,) or (n, 3)); the arm
        at ``HOME_Q``. For tests and analyses; observation noise continues the generator."""
        n = self.num_envs
        self._launch_pos = np.broadcast_to(np.asarray(ball_pos, dtype=np.float64), (n, 3)).copy()
        self._launch_vel = np.broadcast_to(np.asarray(ball_vel, dtype=np.float64), (n, 3)).copy()
        for cl in self._clients:
            cl.c.restoreState(cl.state)
        for i, c, arm, ball, off in self._copies():
            c.resetBasePositionAndOrientation(ball, (self._launch_pos[i] + off).tolist(), (0, 0, 0, 1))
            c.resetBaseVelocity(ball, self._launch_vel[i].tolist(), (0, 0, 0))
            c.setJointMotorControlArray(arm, ARM_JOINTS, pb.POSITION_CONTROL, targetPositions=HOME_Q.tolist(),
                                        forces=[MOTOR_FORCE] * 7, positionGains=[MOTOR_GAIN] * 7)
        self._read()
        self._tracker.reset(self._ball)
        return self._observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, ACT_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACT_DIM}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions contain NaN or inf")
        a = np.clip(a, -MAX_DISPLACEMENT, MAX_DISPLACEMENT)
        velocity = (a / CONTROL_DT).tolist()  # the displacement's rate as velocity feed-forward
        for k in range(SUBSTEPS):
            # the position target moves along the displacement substep by substep, at where the
            # joint should be when the substep starts: a target fixed for the whole step fought
            # the feed-forward (the paddle's speed saw-toothed by ±30 %), and one a substep ahead,
            # q + a (k + 1) / 5, added 0.3 of the feed-forward at every substep (±7 %)
            target = self._q + a * (k / SUBSTEPS)
            for i, c, arm, ball, off in self._copies():
                c.setJointMotorControlArray(arm, ARM_JOINTS, pb.POSITION_CONTROL, targetPositions=target[i].tolist(),
                                            targetVelocities=velocity[i], forces=[MOTOR_FORCE] * 7,
                                            positionGains=[MOTOR_GAIN] * 7, velocityGains=[1.0] * 7)
            if self.drag:
                for i, c, arm, ball, off in self._copies():
                    v = np.asarray(c.getBaseVelocity(ball)[0])
                    f = -DRAG_K * np.sqrt(v @ v) * v
                    at = c.getBasePositionAndOrientation(ball)[0]  # at the centre: no torque
                    c.applyExternalForce(ball, -1, f.tolist(), at, pb.WORLD_FRAME)
            for cl in self._clients:
                cl.c.stepSimulation()
        self._read()
        reward = self._tracker.update(self._ball).astype(np.float64)
        obs, info = self._observe()
        return obs, reward, info

    def close(self) -> None:
        for cl in self._clients:
            try:
                cl.c.disconnect()
            except Exception:  # already disconnected
                pass
        self._clients = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
