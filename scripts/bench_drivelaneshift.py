"""Env steps per second: batched DriveLaneshift vs highway-env's own highway-v0 on the same task.

    python scripts/bench_drivelaneshift.py [--num-envs 1024] [--steps 200] [--hw-steps 300]

Both run uniform random actions in [−1, 1]² and reset every 50 steps (highway-env also on a
crash, where its episode terminates). highway-env is ``highway-v0`` configured as the domain
(2 lanes, ContinuousAction, Kinematics observation, 15 Hz / 5 Hz) with its random traffic
replaced by the domain's two cars (``drivelaneshift.install_scenario``).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from gsd_bench.domains import drivelaneshift as D


def bench_ours(num_envs: int, steps: int, seed: int = 0) -> float:
    env = D.DriveLaneshiftEnv(num_envs)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (D.HORIZON, num_envs, 2)).astype(np.float32)
    env.reset()
    env.step(actions[0])  # warm-up
    env.reset()
    t0 = time.perf_counter()
    for t in range(steps):
        if t % D.HORIZON == 0:
            env.reset()
        env.step(actions[t % D.HORIZON])
    return steps * num_envs / (time.perf_counter() - t0)


def bench_highway_env(steps: int, seed: int = 0) -> float:
    env = D.make_highway_env()
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    D.install_scenario(env)
    u = env.unwrapped
    t0 = time.perf_counter()
    t_ep = 0
    for _ in range(steps):
        _, _, terminated, truncated, _ = u.step(rng.uniform(-1, 1, 2).astype(np.float32))
        t_ep += 1
        if terminated or truncated or t_ep == D.HORIZON:
            env.reset()
            D.install_scenario(env)
            t_ep = 0
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=200, help="batched steps of our env")
    p.add_argument("--hw-steps", type=int, default=300, help="steps of highway-env")
    args = p.parse_args()
    import highway_env

    ours = bench_ours(args.num_envs, args.steps)
    hw = bench_highway_env(args.hw_steps)
    print(f"machine: {platform.processor() or platform.machine()}, numpy {np.__version__}, "
          f"highway-env {highway_env.__version__}")
    print(f"gsd_bench DriveLaneshift, {args.num_envs} envs : {ours:12,.0f} env steps/s")
    print(f"highway-env highway-v0, 1 env        : {hw:12,.1f} env steps/s")
    print(f"ratio                                : {ours / hw:12,.0f}x")


if __name__ == "__main__":
    main()
