"""HalfCheetah's simulator: gymnasium's ``HalfCheetah-v5``, batched.

- the same MJCF (loaded from gymnasium's own assets), frame skip 5 (dt = 0.05 s), the same 17-d
  observation (qpos[1:], qvel), the same reset noise (qpos0 + U(−0.1, 0.1), 0.1 · N(0, 1) on
  qvel, drawn uniform-then-normal from ``np.random.default_rng(seed)`` exactly as gymnasium draws
  them, so ``HalfCheetahEnv(1).reset(seed=s)`` equals ``gymnasium.make("HalfCheetah-v5")
  .reset(seed=s)`` bit for bit) and the same control semantics (the action is the actuator
  ``ctrl``, clipped to [−1, 1]; MuJoCo's ctrl clamping would do the same).
- All copies are stepped in one ``mujoco.rollout`` call per policy step (a persistent thread
  pool, one ``MjData`` per thread): no per-environment Python on the hot path.
- One documented numerical difference: ``mujoco.rollout`` cannot return the constraint solver's
  warm start (``qacc_warmstart``), so every policy step starts the solver cold (within the 5
  substeps it is carried as usual). Gymnasium carries it across policy steps. Both converge to the
  solver tolerance; the difference is ~1e-14 per step, which the cheetah's chaotic contact
  dynamics amplify (~10× per 10 steps under random actions) — trajectories agree to ≤ 1e-8 for
  tens of steps and then drift apart like any two runs perturbed at round-off. Injecting
  gymnasium's warm start (``set_state(..., qacc_warmstart=...)``) makes each step bit-identical
  to gymnasium's; see tests/test_halfcheetah.py. A side benefit: the transition is a pure
  function of (qpos, qvel, action) — no hidden solver state.
"""

from __future__ import annotations

from importlib import resources

import mujoco
import mujoco.rollout
import numpy as np

from gsd_bench.domains.batching import default_threads

FRAME_SKIP = 5
DT = 0.05  # MJCF timestep 0.01 × FRAME_SKIP
HORIZON = 1000
RESET_NOISE_SCALE = 0.1
OBS_DIM = 17
ACT_DIM = 6
NQ = NV = 9
_FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value  # [time, qpos (9), qvel (9)] here
_CTRL = mujoco.mjtState.mjSTATE_CTRL.value


def model_path() -> str:
    """gymnasium's ``half_cheetah.xml`` (the model HalfCheetah-v5 loads by default)."""
    return str(resources.files("gymnasium.envs.mujoco") / "assets" / "half_cheetah.xml")


def load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(model_path())


MIN_COPIES_PER_THREAD = 8
"""Fewer copies than this per thread step on one thread (the pool's hand-off costs more than it saves)."""


class HalfCheetahEnv:
    """``num_envs`` copies of HalfCheetah-v5 stepped together through ``mujoco.rollout``.

    ``reset(seed)`` reseeds the reset noise; ``reset(None)`` continues the generator created from
    the constructor's seed. ``info["x_position"]`` is the torso x (float64, (n,)).
    """

    def __init__(self, num_envs: int, seed: int | None = None, *, nthread: int | None = None) -> None:
        self.num_envs = n = int(num_envs)
        if n < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        self.horizon = HORIZON
        self.model = load_model()
        if self.model.nq != NQ or self.model.nv != NV or self.model.nu != ACT_DIM:
            raise RuntimeError(f"unexpected HalfCheetah model sizes in {model_path()}")
        self.nthread = default_threads() if nthread is None else int(nthread)
        # Threads only pay off with enough copies per thread (measured: 10 copies step in 0.33 ms
        # on 2 threads vs 0.31 ms on one, 20 copies in 0.49 vs 0.60 ms); one thread means no pool.
        threads = self.nthread if (self.nthread > 1 and n >= MIN_COPIES_PER_THREAD * self.nthread) else 0
        self._pool = mujoco.rollout.Rollout(nthread=threads)
        self._datas = [mujoco.MjData(self.model) for _ in range(max(1, threads))]
        self._models = [self.model] * n
        self._chunk = max(1, n // (10 * threads)) if threads else n
        self._rng = np.random.default_rng(seed)
        self._state = np.zeros((n, mujoco.mj_stateSize(self.model, _FULLPHYSICS)))
        self._out = np.empty((n, FRAME_SKIP, self._state.shape[1]))
        self._ctrl = np.empty((n, FRAME_SKIP, ACT_DIM))
        self._warm: np.ndarray | None = None

    # -- state ----------------------------------------------------------------------------------

    @property
    def qpos(self) -> np.ndarray:
        """(n, 9) float64 generalised positions (a copy)."""
        return self._state[:, 1 : 1 + NQ].copy()

    @property
    def qvel(self) -> np.ndarray:
        """(n, 9) float64 generalised velocities (a copy)."""
        return self._state[:, 1 + NQ :].copy()

    def obs64(self) -> np.ndarray:
        """The float64 observation (qpos[1:], qvel) — exactly gymnasium's."""
        return np.concatenate([self._state[:, 2 : 1 + NQ], self._state[:, 1 + NQ :]], axis=1)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, qacc_warmstart: np.ndarray | None = None) -> None:
        """Set every copy's state; an optional solver warm start applies to the next step only."""
        self._state[:, 1 : 1 + NQ] = np.broadcast_to(qpos, (self.num_envs, NQ))
        self._state[:, 1 + NQ :] = np.broadcast_to(qvel, (self.num_envs, NV))
        self._warm = (
            None if qacc_warmstart is None
            else np.ascontiguousarray(np.broadcast_to(qacc_warmstart, (self.num_envs, NV)), dtype=np.float64)
        )

    def _observe(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return self.obs64().astype(np.float32), {"x_position": self._state[:, 1].copy()}

    # -- BatchedEnv ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        n, s = self.num_envs, RESET_NOISE_SCALE
        # Same draws, in the same order, as gymnasium's HalfCheetahEnv.reset_model (for n = 1).
        qpos = self.model.qpos0 + self._rng.uniform(low=-s, high=s, size=(n, NQ))
        qvel = s * self._rng.standard_normal((n, NV))
        self._state[:, 0] = 0.0
        self.set_state(qpos, qvel)
        return self._observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, ACT_DIM), -1.0, 1.0)
        self._ctrl[:] = a[:, None, :]
        x_before = self._state[:, 1].copy()
        self._pool.rollout(
            self._models, self._datas, self._state, self._ctrl,
            control_spec=_CTRL, skip_checks=True, nstep=FRAME_SKIP,
            initial_warmstart=self._warm, state=self._out, sensordata=None, chunk_size=self._chunk,
        )
        self._warm = None
        self._state[:] = self._out[:, -1]
        reward = (self._state[:, 1] - x_before > 0.0).astype(np.float64)
        obs, info = self._observe()
        return obs, reward, info

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
