"""The batched FetchPickPlace environment (gymnasium-robotics' Fetch, the authors' wide-table task).

Each copy is one ``MjData`` of the widened model (``model.py``) stepped exactly as
gymnasium-robotics 1.4.2's ``MujocoFetchEnv`` steps its own: per policy step the action is
clipped to [−1, 1] and scaled × 2 (the authors' change), then gymnasium-robotics' ``_set_action``
is applied — mocap position = the gripper link's ``xpos`` + 0.05 · a[:3], mocap quaternion = its
``xquat`` + (1, 0, 1, 0), each finger's position target = its qpos + a[3] — and ``mj_step`` runs
20 substeps. The solver's warm start stays in each ``MjData``, so a copy's trajectory is
bit-identical to gymnasium-robotics' for the same actions (tests/test_fetchpickplace.py).

Why ``mj_step`` on persistent ``MjData`` and not ``mujoco.rollout``: gymnasium-robotics reads the
mocap base pose and the observation from the ``MjData`` after ``mj_step`` — kinematics of the last
substep's *start*, velocities ``J(q_{k−1}) · v_k`` — which ``rollout``'s returned state cannot
reproduce, and ``rollout`` cannot hand back the warm start either. MuJoCo releases the GIL inside
``mj_step``, so a small persistent thread pool (one contiguous slice of copies per thread) uses
both cores; everything around the physics (actions, observations, rewards) is NumPy over the whole
batch. Measured figures: scripts/bench_fetchpickplace.py and docs/fetchpickplace.md.

Reset (deterministic; the seed is accepted and ignored): gymnasium-robotics' set-up once — initial
joints (slides 0.405, 0.48, 0; block at (1.25, 0.53, 0.4)), gripper moved by its mocap to
(−0.498, 0.005, −0.431 + 0.22) from its start for 10 × 20 substeps — then, per episode, its
``_reset_sim`` (``mj_resetData``, the set-up's time, qpos, qvel) with the block moved to the
gripper's initial xy − (0.15, 0) (the authors' ``FetchPickPlaceWide``), and ``mj_forward``.

Observation (34, the authors' order), before normalisation:

    0-2   gripper site position                 3-5   block site position
    6-8   gripper site velocity × dt            9-11  block site velocity × dt (absolute)
    12-13 finger positions (r, l)               14-15 finger velocities × dt
    16-18 block − gripper position              19-33 the 15 robot joint positions

with dt = 0.04 s. The env returns it normalised, clip((x − OBS_MEAN) / OBS_SCALE, ±10), with fixed
statistics of the shipped demos in the authors' form (``stats.py``): Table 2's observation
normalisation, made part of the task so that every method sees the same inputs. ``obs_raw()``
and ``info["object_pos"]`` give raw values.

Reward per step −|x_block − x_target| after the step, x_target = the block's start x + 0.20.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import cache

import mujoco
import numpy as np

from gsd_bench.domains.batching import checked_actions, default_threads
from gsd_bench.domains.fetchpickplace.model import load_model
from gsd_bench.domains.fetchpickplace.stats import OBS_CLIP, OBS_MEAN, OBS_SCALE

N_SUBSTEPS = 20
DT = 0.002 * N_SUBSTEPS
HORIZON = 100
OBS_DIM = 34
ACT_DIM = 4
ACTION_SCALE = 2.0
"""The authors scale the clipped action × 2 before gymnasium-robotics' ``_set_action``."""
POS_CTRL_SCALE = 0.05
"""gymnasium-robotics' ``pos_ctrl *= 0.05``: the mocap moves ≤ 0.10 m per step after the × 2."""
ROT_CTRL = np.array([1.0, 0.0, 1.0, 0.0])
GRIPPER_EXTRA_HEIGHT = 0.22
OBJECT_OFFSET = np.array([-0.15, 0.0])
"""Block start xy relative to the gripper's initial xy."""
TARGET_DX = 0.20
"""Target line x = block start x + 0.20."""
INITIAL_QPOS = {
    "robot0:slide0": [0.405],
    "robot0:slide1": [0.48],
    "robot0:slide2": [0.0],
    "object0:joint": [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0],
}
MIN_COPIES_PER_THREAD = 4
"""Fewer copies than this per thread are stepped on the calling thread (hand-off costs more)."""


class _Ids:
    """Model indices the env reads every step."""

    def __init__(self, m: mujoco.MjModel) -> None:
        def ident(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise RuntimeError(f"the Fetch model has no {name!r}")
            return i

        self.grip_site = ident(mujoco.mjtObj.mjOBJ_SITE, "robot0:grip")
        self.object_site = ident(mujoco.mjtObj.mjOBJ_SITE, "object0")
        self.object_joint = ident(mujoco.mjtObj.mjOBJ_JOINT, "object0:joint")
        # The weld's mocap side and welded side, as gymnasium-robotics' reset_mocap2body_xpos finds them.
        (weld,) = [i for i in range(m.neq) if m.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
        b1, b2 = int(m.eq_obj1id[weld]), int(m.eq_obj2id[weld])
        self.welded_body = b2 if m.body_mocapid[b1] != -1 else b1
        robot = [j for j in range(m.njnt) if m.joint(j).name.startswith("robot")]
        self.robot_qpos = np.array([m.jnt_qposadr[j] for j in robot])
        self.robot_dof = np.array([m.jnt_dofadr[j] for j in robot])
        # Position actuators (biastype ≠ 0): ctrl = qpos[joint] + a (gymnasium-robotics ctrl_set_action).
        self.actuator_qpos = np.array([m.jnt_qposadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
        if len(self.robot_qpos) != 15 or m.nu != 2 or m.nmocap != 1:
            raise RuntimeError("unexpected Fetch model sizes")


@cache
def initial_state() -> tuple[float, np.ndarray, np.ndarray]:
    """(time, qpos, qvel) at the start of every episode (gymnasium-robotics' set-up + the authors'
    block placement; computed once per process, deterministic)."""
    m = load_model()
    ids = _Ids(m)
    d = mujoco.MjData(m)
    for name, value in INITIAL_QPOS.items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        adr = m.jnt_qposadr[j]
        d.qpos[adr : adr + len(value)] = value
    mujoco.mj_forward(m, d)
    d.mocap_pos[0] = np.array([-0.498, 0.005, -0.431 + GRIPPER_EXTRA_HEIGHT]) + d.site_xpos[ids.grip_site]
    d.mocap_quat[0] = ROT_CTRL
    for _ in range(10):
        mujoco.mj_step(m, d, nstep=N_SUBSTEPS)
    gripper_xy = d.site_xpos[ids.grip_site, :2].copy()
    qpos = d.qpos.copy()
    adr = m.jnt_qposadr[ids.object_joint]
    qpos[adr : adr + 2] = gripper_xy + OBJECT_OFFSET
    qvel = d.qvel.copy()
    qpos.setflags(write=False)
    qvel.setflags(write=False)
    return float(d.time), qpos, qvel


@cache
def target_x() -> float:
    """The target line's x (≈ 1.392)."""
    m = load_model()
    _, qpos, _ = initial_state()
    return float(qpos[m.jnt_qposadr[_Ids(m).object_joint]] + TARGET_DX)


class FetchPickPlaceEnv:
    """``num_envs`` copies of the wide-table Fetch pick-and-place, stepped together.

    Deterministic: ``reset(seed)`` accepts a seed for interface uniformity and ignores it.
    ``info["object_pos"]`` is the raw block position (float64, (n, 3)).
    """

    def __init__(self, num_envs: int, seed: int | None = None, *, nthread: int | None = None) -> None:
        self.num_envs = n = int(num_envs)
        if n < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        self.horizon = HORIZON
        self.model = load_model()
        self._ids = ids = _Ids(self.model)
        self._datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.nthread = default_threads() if nthread is None else max(1, int(nthread))
        threads = min(self.nthread, n // MIN_COPIES_PER_THREAD)
        bounds = np.linspace(0, n, max(1, threads) + 1).astype(int)
        self._slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self._pool = ThreadPoolExecutor(threads, "fetch-sim") if threads > 1 else None
        self.target_x = target_x()
        self._init = initial_state()
        # Per-copy readouts, refreshed after every reset / step (gathered on the worker threads).
        nv = self.model.nv
        self.qpos = np.zeros((n, self.model.nq))
        self.qvel = np.zeros((n, nv))
        self._site_pos = np.zeros((n, 2, 3))
        self._jac = np.zeros((n, 2, 3, nv))
        self._body_pos = np.zeros((n, 3))
        self._body_quat = np.zeros((n, 4))
        self._ctrl = np.zeros((n, self.model.nu))
        self._mocap_pos = np.zeros((n, 3))
        self._mocap_quat = np.zeros((n, 4))
        self._sites = (ids.grip_site, ids.object_site)

    # -- physics on the worker threads -----------------------------------------------------------

    def _read(self, i: int, d: mujoco.MjData) -> None:
        self.qpos[i] = d.qpos
        self.qvel[i] = d.qvel
        self._body_pos[i] = d.xpos[self._ids.welded_body]
        self._body_quat[i] = d.xquat[self._ids.welded_body]
        for k, site in enumerate(self._sites):
            self._site_pos[i, k] = d.site_xpos[site]
            mujoco.mj_jacSite(self.model, d, self._jac[i, k], None, site)

    def _reset_slice(self, sl: slice) -> None:
        t, qpos, qvel = self._init
        for i in range(sl.start, sl.stop):
            d = self._datas[i]
            mujoco.mj_resetData(self.model, d)
            d.time, d.qpos[:], d.qvel[:] = t, qpos, qvel
            mujoco.mj_forward(self.model, d)
            self._read(i, d)

    def _step_slice(self, sl: slice) -> None:
        for i in range(sl.start, sl.stop):
            d = self._datas[i]
            d.ctrl[:] = self._ctrl[i]
            d.mocap_pos[0] = self._mocap_pos[i]
            d.mocap_quat[0] = self._mocap_quat[i]
            mujoco.mj_step(self.model, d, nstep=N_SUBSTEPS)
            self._read(i, d)

    def _run(self, fn) -> None:
        if self._pool is None:
            fn(slice(0, self.num_envs))
        else:
            list(self._pool.map(fn, self._slices))

    # -- observation -----------------------------------------------------------------------------

    def obs_raw(self) -> np.ndarray:
        """The raw float64 observation (n, 34), as gymnasium-robotics computes its parts."""
        ids = self._ids
        vel = np.einsum("nkij,nj->nki", self._jac, self.qvel) * DT
        grip, block = self._site_pos[:, 0], self._site_pos[:, 1]
        robot_q = self.qpos[:, ids.robot_qpos]
        return np.concatenate(
            [grip, block, vel[:, 0], vel[:, 1], robot_q[:, -2:], self.qvel[:, ids.robot_dof[-2:]] * DT,
             block - grip, robot_q],
            axis=1,
        )

    def _observe(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        obs = np.clip((self.obs_raw() - OBS_MEAN) / OBS_SCALE, -OBS_CLIP, OBS_CLIP).astype(np.float32)
        return obs, {"object_pos": self._site_pos[:, 1].copy()}

    # -- BatchedEnv ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self._run(self._reset_slice)
        return self._observe()

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Put every copy in the given joint state ((nq,) or (n, nq); (nv,) or (n, nv)) and run
        ``mj_forward``; time, controls, mocap and the solver's warm start are kept. For tests and
        analyses that start elsewhere than the reset state; returns the observation."""
        n, m = self.num_envs, self.model
        qpos = np.broadcast_to(np.asarray(qpos, dtype=np.float64), (n, m.nq))
        qvel = np.broadcast_to(np.asarray(qvel, dtype=np.float64), (n, m.nv))
        if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
            raise ValueError("set_state: qpos and qvel must be finite")
        for i, d in enumerate(self._datas):
            d.qpos[:], d.qvel[:] = qpos[i], qvel[i]
            mujoco.mj_forward(m, d)
            self._read(i, d)
        return self._observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        a = np.clip(checked_actions(actions, self.num_envs, ACT_DIM), -1.0, 1.0)
        a = a * ACTION_SCALE
        # gymnasium-robotics' _set_action, ctrl_set_action and mocap_set_action, batched (same ops).
        self._ctrl[:] = self.qpos[:, self._ids.actuator_qpos] + a[:, 3:4]
        self._mocap_pos[:] = self._body_pos + a[:, :3] * POS_CTRL_SCALE
        self._mocap_quat[:] = self._body_quat + ROT_CTRL
        self._run(self._step_slice)
        obs, info = self._observe()
        reward = -np.abs(info["object_pos"][:, 0] - self.target_x)
        return obs, reward, info

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
