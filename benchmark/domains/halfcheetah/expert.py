"""The HalfCheetah expert: one SAC policy conditioned on a target forward velocity v*.

Training (``train``, SB3 SAC, in ``sac.py``) uses the authors' velocity-tracking reward
1 − (v/v* − 1)² − c · Σ a_i² (v = the step's forward velocity), v* resampled per episode from
``TRAIN_COMMANDS`` — wider than Ω = [0.5, 5.5] so that commands calibrated to hit Ω's ends stay
inside the trained range. The policy sees the observation with ``(v* − 3) / 2.5`` appended.

The action-cost weight c (``CTRL_COST_WEIGHT``) is 0.1 / 6, i.e. 0.1 × the *mean* squared action,
not the 0.1 × sum that gymnasium's ctrl cost uses — a measured necessity: with 0.1 × sum the SAC
expert (700k steps) topped out at 3.6 m/s whatever it was commanded. The tracking term's gain
for speeding up, 2(v* − v)/v*² per m/s, falls as v* grows, while the policy's marginal action cost
was ~0.13 per m/s at 3.6 m/s; the best speed v* − c′v*²/2 then peaks near 3.6 m/s (v* ≈ 7). A
sixth of the cost moves that peak far above Ω's 5.5 m/s. (The authors' demos reached 4.87 m/s, so
their effective action cost was lower than 0.1 × sum, too.)

Shipping: the SB3 checkpoint is an internal training file. What ships is plain data, the greedy
actor's weights in ``demos/halfcheetah/expert.safetensors`` (listed in the demos manifest with
its sha256), loaded here into a small torch MLP — evaluation never unpickles and never needs
SB3. The same file holds the calibration curve (commanded v* → measured mean velocity, 5
episodes per command) that ``command_for`` inverts, so that demos and oracles hit a *desired*
velocity; the factor of every demo is still its measured velocity.
"""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from gsd_bench.domains.halfcheetah.env import DT, HORIZON, HalfCheetahEnv

EXPERT_FILE = "halfcheetah/expert.safetensors"
"""Where the shipped expert lives, relative to the demos folder."""
FORMAT = "gsd_bench/halfcheetah-expert/v1"
TRAIN_COMMANDS = (0.3, 8.0)
"""v* range (m/s) the expert is trained on."""
COMMAND_CENTER, COMMAND_SCALE = 3.0, 2.5
"""The policy's extra input is (v* − COMMAND_CENTER) / COMMAND_SCALE."""
CALIBRATION_COMMANDS = np.round(np.arange(0.3, 8.0 + 1e-9, 0.2), 6)
"""Commands at which the calibration curve is measured."""


CTRL_COST_WEIGHT = 0.1 / 6
"""c in the expert's reward: 0.1 × the mean of the 6 squared actions (see the module docstring)."""


def tracking_reward(
    velocity: np.ndarray, command: np.ndarray, actions: np.ndarray, ctrl_cost_weight: float = CTRL_COST_WEIGHT
) -> np.ndarray:
    """The expert's reward 1 − (v/v* − 1)² − c · Σ a_i², per copy."""
    return 1.0 - (velocity / command - 1.0) ** 2 - ctrl_cost_weight * np.sum(np.square(actions), axis=-1)


def policy_input(obs: np.ndarray, command: np.ndarray) -> np.ndarray:
    """Observation (n, 17) with the scaled command appended -> (n, 18) float32."""
    c = (np.asarray(command, dtype=np.float64).reshape(-1, 1) - COMMAND_CENTER) / COMMAND_SCALE
    return np.concatenate([np.asarray(obs, dtype=np.float32), c.astype(np.float32)], axis=1)


class VelocityExpert:
    """The greedy actor (ReLU MLP, tanh-squashed mean) plus its calibration curve."""

    def __init__(
        self,
        layers: list[tuple[torch.Tensor, torch.Tensor]],
        calibration: tuple[np.ndarray, np.ndarray] | None = None,
        metadata: dict[str, str] | None = None,
    ) -> None:
        mods: list[torch.nn.Module] = []
        for i, (w, b) in enumerate(layers):
            lin = torch.nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                lin.weight.copy_(w)
                lin.bias.copy_(b)
            mods.append(lin)
            if i < len(layers) - 1:
                mods.append(torch.nn.ReLU())
        self.net = torch.nn.Sequential(*mods).eval()
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.calibration = calibration
        self.metadata = dict(metadata or {})

    @property
    def hidden(self) -> list[int]:
        return [m.out_features for m in self.net if isinstance(m, torch.nn.Linear)][:-1]

    def act(self, obs: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Greedy actions (n, 6) for observations (n, 17) and commands (n,)."""
        with torch.no_grad():
            x = torch.from_numpy(policy_input(obs, command))
            return torch.tanh(self.net(x)).numpy()

    def behaviors(self, command: np.ndarray) -> "ExpertBehaviors":
        return ExpertBehaviors(self, np.asarray(command, dtype=np.float64).reshape(-1))

    def command_for(self, desired: np.ndarray) -> np.ndarray:
        """The command whose measured mean velocity is ``desired`` (identity without calibration)."""
        desired = np.asarray(desired, dtype=np.float64)
        if self.calibration is None:
            return desired.copy()
        command, measured = self.calibration
        return np.interp(desired, measured, command)

    # -- plain-data I/O ---------------------------------------------------------------------------

    def save(self, path: Path) -> Path:
        tensors: dict[str, torch.Tensor] = {}
        linears = [m for m in self.net if isinstance(m, torch.nn.Linear)]
        for i, lin in enumerate(linears):
            tensors[f"layers.{i}.weight"] = lin.weight.detach().clone().contiguous()
            tensors[f"layers.{i}.bias"] = lin.bias.detach().clone().contiguous()
        if self.calibration is not None:
            tensors["calibration.command"] = torch.from_numpy(np.ascontiguousarray(self.calibration[0], dtype=np.float64))
            tensors["calibration.measured"] = torch.from_numpy(np.ascontiguousarray(self.calibration[1], dtype=np.float64))
        meta = {
            **self.metadata,
            "format": FORMAT,
            "activation": "relu",
            "output": "tanh",
            "command_center": repr(COMMAND_CENTER),
            "command_scale": repr(COMMAND_SCALE),
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        save_file(tensors, str(tmp), metadata=meta)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: Path) -> "VelocityExpert":
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            if meta.get("format") != FORMAT:
                raise ValueError(f"{path} is not a {FORMAT} file (format={meta.get('format')!r})")
            if float(meta["command_center"]) != COMMAND_CENTER or float(meta["command_scale"]) != COMMAND_SCALE:
                raise ValueError(f"{path}: command scaling differs from this code's")
            keys = set(f.keys())
            layers = []
            i = 0
            while f"layers.{i}.weight" in keys:
                layers.append((f.get_tensor(f"layers.{i}.weight"), f.get_tensor(f"layers.{i}.bias")))
                i += 1
            calibration = None
            if "calibration.command" in keys:
                calibration = (
                    f.get_tensor("calibration.command").numpy(),
                    f.get_tensor("calibration.measured").numpy(),
                )
        return cls(layers, calibration, meta)


@dataclass
class ExpertBehaviors:
    """n copies of the expert, copy i commanded with ``command[i]`` (the Behaviors protocol)."""

    expert: VelocityExpert
    command: np.ndarray

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.act(obs, self.command)


# -- the shipped expert ------------------------------------------------------------------------


@lru_cache(maxsize=4)
def _load_cached(path: str, sha256: str) -> VelocityExpert:
    return VelocityExpert.load(Path(path))


def load_shipped_expert(demos_dir: Path | None = None) -> VelocityExpert:
    """The expert in ``<demos>/halfcheetah/expert.safetensors``, checked against the manifest."""
    from gsd_bench import datafiles

    demos_dir = Path(demos_dir) if demos_dir is not None else datafiles.default_demos_dir()
    try:
        path = datafiles.verify_file(demos_dir, EXPERT_FILE, "halfcheetah")
    except datafiles.DemoFileError as exc:
        raise datafiles.DemoFileError(
            f"{exc} (the expert itself comes from `gsd-bench train-expert --domain halfcheetah`, "
            f"then gsd_bench.domains.halfcheetah.expert.install)"
        ) from exc
    sha = datafiles.read_manifest(demos_dir)["files"][EXPERT_FILE]["sha256"]
    return _load_cached(str(path.resolve()), sha)


def install(expert_path: Path, demos_dir: Path | None = None) -> Path:
    """Copy a trained (calibrated) expert into the demos folder and record it in the manifest."""
    from gsd_bench import datafiles

    demos_dir = Path(demos_dir) if demos_dir is not None else datafiles.default_demos_dir()
    VelocityExpert.load(expert_path)  # refuse anything that is not an expert file
    dest = demos_dir / EXPERT_FILE
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.copyfile(expert_path, tmp)
    tmp.replace(dest)
    datafiles.register_file(demos_dir, EXPERT_FILE)
    return dest


# -- measuring the expert ----------------------------------------------------------------------


def measure_velocities(
    expert: VelocityExpert, commands: np.ndarray, *, episodes: int = 5, seed: int = 0,
    horizon: int = HORIZON,
) -> dict[str, np.ndarray]:
    """Roll out every command ``episodes`` times (all at once); per command: mean velocity over
    the episodes, its per-episode spread, and the fraction of steps with the torso upside down."""
    commands = np.asarray(commands, dtype=np.float64).reshape(-1)
    k = len(commands)
    cmd = np.repeat(commands, episodes)
    env = HalfCheetahEnv(len(cmd), seed)
    obs, info = env.reset(seed=seed)
    x0 = info["x_position"]
    flipped = np.zeros(len(cmd))
    for _ in range(horizon):
        obs, _, info = env.step(expert.act(obs, cmd))
        flipped += np.cos(obs[:, 1].astype(np.float64)) < 0.0
    v = ((info["x_position"] - x0) / (horizon * DT)).reshape(k, episodes)
    return {
        "command": commands,
        "velocity": v.mean(axis=1),
        "velocity_std": v.std(axis=1),
        "flipped_fraction": (flipped / horizon).reshape(k, episodes).mean(axis=1),
    }


def calibrate(expert: VelocityExpert, *, episodes: int = 5, seed: int = 12345) -> VelocityExpert:
    """A copy of ``expert`` carrying its measured command → velocity curve.

    The measured curve is made non-decreasing (running maximum, plus a 1e-6 ramp on ties) so that
    it can be inverted by linear interpolation.
    """
    m = measure_velocities(expert, CALIBRATION_COMMANDS, episodes=episodes, seed=seed)
    measured = np.maximum.accumulate(m["velocity"]) + 1e-6 * np.arange(len(CALIBRATION_COMMANDS))
    linears = [x for x in expert.net if isinstance(x, torch.nn.Linear)]
    layers = [(lin.weight.detach().clone(), lin.bias.detach().clone()) for lin in linears]
    meta = {**expert.metadata, "calibration_episodes": str(episodes), "calibration_seed": str(seed)}
    return VelocityExpert(layers, (CALIBRATION_COMMANDS.astype(np.float64), measured), meta)


def accuracy(
    expert: VelocityExpert, targets: np.ndarray, *, episodes: int = 5, seed: int = 777
) -> dict[str, np.ndarray]:
    """Desired velocity -> calibrated command -> measured mean velocity (``measure_velocities``)."""
    targets = np.asarray(targets, dtype=np.float64)
    m = measure_velocities(expert, expert.command_for(targets), episodes=episodes, seed=seed)
    return {"target": targets, **m, "error": m["velocity"] - targets}


# -- training entry point (the CLI's ``train-expert``) -----------------------------------------


def train(out_dir: Path, *, total_steps: int, seed: int, resume: bool) -> Path:
    """Train the velocity-conditioned SAC expert into ``out_dir`` (resumable), export its greedy
    actor, calibrate it and return the path of the calibrated ``expert.safetensors`` there.

    Install it with ``install(path)`` (copies it to the demos folder and updates the manifest).
    """
    from gsd_bench.domains.halfcheetah.sac import train_sac

    out_dir = Path(out_dir)
    raw = train_sac(out_dir, total_steps=total_steps, seed=seed, resume=resume)
    expert = calibrate(VelocityExpert.load(raw))
    path = expert.save(out_dir / "expert.safetensors")
    table = accuracy(expert, np.linspace(0.5, 5.5, 21))
    (out_dir / "accuracy.json").write_text(
        json.dumps({k: np.asarray(v).tolist() for k, v in table.items()}, indent=1) + "\n"
    )
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="train the HalfCheetah velocity-conditioned SAC expert")
    p.add_argument("--out", default="runs/halfcheetah-expert")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true")
    args = p.parse_args(argv)
    print(train(Path(args.out), total_steps=args.steps, seed=args.seed, resume=args.resume))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
