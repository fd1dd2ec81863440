"""Env steps/s of our GSD training loop vs stable-baselines3 PPO on the same PointMaze.

Side by side, on this machine:

- SB3 PPO with its defaults (MlpPolicy, n_steps 2048, batch 64, 10 epochs, one env) on the
  Gymnasium-registered ``gsd_bench/PointMaze-v0``, at torch's default thread count and at one;
- our whole GSD loop (batched rollouts + discriminator + decoder + PPO) through ``GSD.fit``, once
  without BC warm start (the loop alone) and once with the preset's warm start, plus a per-phase
  breakdown of the loop.

    python scripts/bench_ppo.py [--sb3-steps 16384] [--gsd-steps 300000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import gymnasium as gym
import torch

from gsd_bench import demos
from gsd_bench.domains import get_domain
from gsd_bench.runner import get_budget, make_task


def bench_sb3(steps: int, threads: int | None) -> float:
    from stable_baselines3 import PPO

    import gsd_bench.envs  # noqa: F401  (registers gsd_bench/PointMaze-v0)

    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        model = PPO("MlpPolicy", gym.make("gsd_bench/PointMaze-v0"), seed=0, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        return model.num_timesteps / (time.perf_counter() - t0)
    finally:
        torch.set_num_threads(old)


def bench_gsd(steps: int, warm_start: bool) -> tuple[float, float, dict[str, float]]:
    """(env steps/s of the whole fit, wall seconds, seconds per phase)."""
    from gsd_bench.methods import online
    from gsd_bench.methods.gsd import GSD

    spec = get_domain("pointmaze")
    train, val = demos.load("pointmaze").split("extrapolation")
    budget = get_budget(spec, "quick")
    budget = type(budget)(tier="bench", env_steps=steps, pool_size=budget.pool_size)
    method = GSD()
    if not warm_start:
        method.set_overrides({"bc_warmstart_steps": "0"})
    phases: dict[str, float] = defaultdict(float)

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            phases[name] += time.perf_counter() - t0
            return out
        return wrapper

    patches = {"collect_rollout": online.collect_rollout, "ppo_update": online.ppo_update}
    for name, fn in patches.items():
        setattr(online, name, timed(name, fn))
    method.update_discriminator = timed("discriminator", method.update_discriminator)
    method.update_decoder = timed("decoder", method.update_decoder)
    method.rewards = timed("rewards", method.rewards)
    try:
        t0 = time.perf_counter()
        method.fit(make_task(spec, "extrapolation", val), train, budget=budget, seed=0)
        wall = time.perf_counter() - t0
    finally:
        for name, fn in patches.items():
            setattr(online, name, fn)
    return method.env_steps_used / wall, wall, dict(phases)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sb3-steps", type=int, default=8192)
    ap.add_argument("--gsd-steps", type=int, default=300_000)
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args()
    out: dict[str, object] = {"torch_threads_default": torch.get_num_threads()}
    out["sb3_steps_per_s_default_threads"] = bench_sb3(args.sb3_steps, None)
    out["sb3_steps_per_s_1_thread"] = bench_sb3(args.sb3_steps, 1)
    rate, wall, phases = bench_gsd(args.gsd_steps, warm_start=False)
    out["gsd_loop_steps_per_s"], out["gsd_loop_wall_s"], out["gsd_loop_phases_s"] = rate, wall, phases
    rate_ws, wall_ws, _ = bench_gsd(args.gsd_steps, warm_start=True)
    out["gsd_fit_with_warmstart_steps_per_s"], out["gsd_fit_with_warmstart_wall_s"] = rate_ws, wall_ws
    sb3 = max(out["sb3_steps_per_s_default_threads"], out["sb3_steps_per_s_1_thread"])
    out["ratio_loop_vs_best_sb3"] = rate / sb3
    out["ratio_fit_vs_best_sb3"] = rate_ws / sb3
    for k, v in out.items():
        print(f"{k:40s} {json.dumps(v) if isinstance(v, dict) else f'{v:,.3f}' if isinstance(v, float) else v}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
