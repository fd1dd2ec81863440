"""SB3 SAC training of the velocity-conditioned HalfCheetah expert (needs ``stable-baselines3``).

Cheap on two shared cores: our batched simulator is the SB3 ``VecEnv`` (16 copies, one
``mujoco.rollout`` call per step), 8 gradient steps per vector step (0.5 per env step), and
torch on one thread. ``out_dir`` holds the training checkpoint (``sac.zip`` + replay buffer —
SB3's own pickled formats, internal to training only), SB3's CSV log, ``train_log.jsonl`` (an
evaluation of the greedy actor at every checkpoint) and ``expert_raw.safetensors`` (the exported
greedy actor, uncalibrated). A killed run continues from its last checkpoint with ``resume``.

``reward.json`` records the action-cost weight the replay buffer's rewards were computed with; a
run resumed under a different ``CTRL_COST_WEIGHT`` relabels the buffer exactly (the reward is
linear in that weight: r' = r + (c_old − c_new) Σ a_i²) and carries on.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv

from gsd_bench.domains.halfcheetah.env import ACT_DIM, DT, HORIZON, OBS_DIM, HalfCheetahEnv
from gsd_bench.domains.halfcheetah.expert import (
    CTRL_COST_WEIGHT,
    TRAIN_COMMANDS,
    VelocityExpert,
    measure_velocities,
    policy_input,
    tracking_reward,
)

NUM_ENVS = 16
GRADIENT_STEPS = 8
NET_ARCH = [100, 100]
CHECKPOINT_EVERY = 50_000
EVAL_COMMANDS = np.array([0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 5.5, 6.5, 8.0])
LEGACY_CTRL_COST_WEIGHT = 0.1
"""The weight assumed for a checkpoint without ``reward.json`` (runs before it was recorded)."""


class VelocityTrackingVecEnv(VecEnv):
    """``HalfCheetahEnv`` as an SB3 VecEnv with the tracking reward and v* in the observation.

    All copies run synchronised 1000-step episodes; at the end each episode is marked done with
    ``TimeLimit.truncated`` (SAC bootstraps through it) and v* is redrawn per copy.
    """

    def __init__(self, num_envs: int, seed: int) -> None:
        self.sim = HalfCheetahEnv(num_envs, seed)
        self._rng = np.random.default_rng([seed, 1])
        obs_space = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM + 1,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(ACT_DIM,), dtype=np.float32)
        super().__init__(num_envs, obs_space, act_space)
        self._actions = np.zeros((num_envs, ACT_DIM))

    def _new_episodes(self) -> np.ndarray:
        obs, info = self.sim.reset(seed=int(self._rng.integers(2**31)))
        self.command = self._rng.uniform(*TRAIN_COMMANDS, size=self.num_envs)
        self._x = info["x_position"]
        self._x0 = self._x.copy()
        self._t = 0
        self._return = np.zeros(self.num_envs)
        return policy_input(obs, self.command)

    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng([int(self._seeds[0]), 1])
        self._reset_seeds()
        return self._new_episodes()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, _, info = self.sim.step(self._actions)
        x = info["x_position"]
        reward = tracking_reward((x - self._x) / DT, self.command, self._actions)
        self._x = x
        self._return += reward
        self._t += 1
        obs_in = policy_input(obs, self.command)
        if self._t < HORIZON:
            return obs_in, reward.astype(np.float32), np.zeros(self.num_envs, dtype=bool), [{} for _ in range(self.num_envs)]
        mean_v = (x - self._x0) / (HORIZON * DT)
        infos = [
            {
                "terminal_observation": obs_in[i],
                "TimeLimit.truncated": True,
                "episode": {"r": float(self._return[i]), "l": HORIZON, "t": 0.0},
                "velocity_error": float(mean_v[i] - self.command[i]),
            }
            for i in range(self.num_envs)
        ]
        return self._new_episodes(), reward.astype(np.float32), np.ones(self.num_envs, dtype=bool), infos

    def close(self) -> None:
        self.sim.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * self.num_envs
        raise AttributeError(attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(attr_name)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise AttributeError(method_name)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs


def export_actor(model: SAC, path: Path, meta: dict[str, str]) -> Path:
    """The greedy SAC actor, tanh(mu(latent_pi(obs))), as a plain-data ``VelocityExpert`` file."""
    actor = model.actor
    linears = [m for m in actor.latent_pi if isinstance(m, torch.nn.Linear)] + [actor.mu]
    layers = [(m.weight.detach().cpu().clone(), m.bias.detach().cpu().clone()) for m in linears]
    return VelocityExpert(layers, None, meta).save(path)


def _atomic(save, path: Path) -> None:
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    save(tmp)
    os.replace(tmp, path)


class _Checkpoints(BaseCallback):
    """Progress bar, periodic checkpoint + export + a short evaluation of the greedy actor."""

    def __init__(self, out_dir: Path, total: int, seed: int, progress: Progress) -> None:
        super().__init__()
        self.out_dir, self.total, self.seed, self.progress = out_dir, total, seed, progress
        self.task = progress.add_task("SAC HalfCheetah", total=total)
        self.errors: list[float] = []
        self.last_ckpt = 0
        self.t0 = time.time()

    def _on_training_start(self) -> None:
        self.last_ckpt = self.num_timesteps
        self.progress.update(self.task, completed=self.num_timesteps)

    def _on_step(self) -> bool:
        self.progress.update(self.task, completed=self.num_timesteps)
        for info in self.locals.get("infos", []):
            if "velocity_error" in info:
                self.errors.append(info["velocity_error"])
        if self.num_timesteps - self.last_ckpt >= CHECKPOINT_EVERY or self.num_timesteps >= self.total:
            self.checkpoint()
        return True

    def checkpoint(self) -> None:
        self.last_ckpt = self.num_timesteps
        model: SAC = self.model  # type: ignore[assignment]
        _atomic(lambda p: model.save_replay_buffer(p), self.out_dir / "replay_buffer.pkl")
        _write_reward_config(self.out_dir)  # right after the buffer whose rewards it describes
        _atomic(lambda p: model.save(p), self.out_dir / "sac.zip")
        meta = {"trained_steps": str(self.num_timesteps), "seed": str(self.seed), "net_arch": ",".join(map(str, NET_ARCH))}
        raw = export_actor(model, self.out_dir / "expert_raw.safetensors", meta)
        m = measure_velocities(VelocityExpert.load(raw), EVAL_COMMANDS, episodes=1, seed=self.num_timesteps)
        row = {
            "steps": self.num_timesteps,
            "wall_s": round(time.time() - self.t0, 1),
            "train_abs_velocity_error": float(np.mean(np.abs(self.errors[-64:]))) if self.errors else None,
            "eval_command": EVAL_COMMANDS.tolist(),
            "eval_velocity": np.round(m["velocity"], 3).tolist(),
            "eval_flipped": np.round(m["flipped_fraction"], 3).tolist(),
            "ent_coef": float(torch.exp(model.log_ent_coef.detach()).item()) if model.log_ent_coef is not None else None,
        }
        with open(self.out_dir / "train_log.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
        self.progress.console.log(
            f"step {row['steps']}: |v − v*| (train) {row['train_abs_velocity_error']}, "
            f"eval v* {row['eval_command']} -> v {row['eval_velocity']} flipped {row['eval_flipped']}"
        )


def _write_reward_config(out_dir: Path) -> None:
    (out_dir / "reward.json").write_text(json.dumps({"ctrl_cost_weight": CTRL_COST_WEIGHT}) + "\n")


def _relabel_rewards(model: SAC, out_dir: Path, console: Console) -> None:
    """Make the loaded replay buffer's rewards use ``CTRL_COST_WEIGHT`` (see module docstring)."""
    cfg = out_dir / "reward.json"
    old = json.loads(cfg.read_text())["ctrl_cost_weight"] if cfg.exists() else LEGACY_CTRL_COST_WEIGHT
    if old == CTRL_COST_WEIGHT:
        return
    buf = model.replay_buffer
    rows = buf.buffer_size if buf.full else buf.pos
    buf.rewards[:rows] += (old - CTRL_COST_WEIGHT) * np.sum(np.square(buf.actions[:rows]), axis=-1)
    console.log(f"relabelled {rows * buf.n_envs} buffered rewards: action-cost weight {old} -> {CTRL_COST_WEIGHT}")


def _new_model(env: VelocityTrackingVecEnv, seed: int) -> SAC:
    return SAC(
        "MlpPolicy", env,
        policy_kwargs={"net_arch": list(NET_ARCH)},
        learning_rate=3e-4, buffer_size=1_000_000, batch_size=256, learning_starts=10_000,
        train_freq=1, gradient_steps=GRADIENT_STEPS, gamma=0.99, tau=0.005, ent_coef="auto",
        seed=seed, device="cpu", verbose=0,
    )


def train_sac(out_dir: Path, *, total_steps: int, seed: int, resume: bool) -> Path:
    """Run (or continue) SAC until ``total_steps`` env steps; returns ``expert_raw.safetensors``."""
    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt, buf = out_dir / "sac.zip", out_dir / "replay_buffer.pkl"
    if ckpt.exists() and not resume:
        raise FileExistsError(f"{ckpt} exists: pass resume=True (--resume) to continue it, or use a new folder")
    console = Console()
    if resume and ckpt.exists():
        model = SAC.load(ckpt, device="cpu")
        env = VelocityTrackingVecEnv(NUM_ENVS, seed + model.num_timesteps)
        model.set_env(env)
        if buf.exists():
            model.load_replay_buffer(buf)
            _relabel_rewards(model, out_dir, console)
        console.log(f"resuming {ckpt} at {model.num_timesteps} steps (replay buffer {model.replay_buffer.size()})")
    else:
        env = VelocityTrackingVecEnv(NUM_ENVS, seed)
        model = _new_model(env, seed)
    model.set_logger(configure(str(out_dir / "sb3_log"), ["csv"]))
    remaining = total_steps - model.num_timesteps
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console) as progress:
        cb = _Checkpoints(out_dir, total_steps, seed, progress)
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=cb, reset_num_timesteps=False, log_interval=NUM_ENVS)
            if cb.last_ckpt != model.num_timesteps:
                cb.checkpoint()
    if not (out_dir / "expert_raw.safetensors").exists():
        meta = {"trained_steps": str(model.num_timesteps), "seed": str(seed), "net_arch": ",".join(map(str, NET_ARCH))}
        export_actor(model, out_dir / "expert_raw.safetensors", meta)
    env.close()
    return out_dir / "expert_raw.safetensors"
