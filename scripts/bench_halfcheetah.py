"""Speed of the batched HalfCheetah simulator, side by side with its references, in one run.

    python scripts/bench_halfcheetah.py [--batch 256 1500] [--steps 60000] [--repeats 3] [--full-eval]

Env steps/s (random actions, one step = 5 MuJoCo substeps) of
  (a) gymnasium ``HalfCheetah-v5``, one env (the usual way to run it);
  (b) raw ``mujoco.rollout`` over the same batch on all threads, nstep = 5, no observation /
      reward work (the physical limit of this machine);
  ours ``HalfCheetahEnv`` (the benchmark's simulator).
Measurements are interleaved (a, b, ours per repeat) and the median is reported, so that load
from other processes hits all three alike. Targets (issue 6): ours ≥ 2× (a) and ≥ 0.8× (b).

Then the evaluation rollout a method's behaviour pool costs: 1500 behaviours × 5 episodes ×
1000 steps with a batched (100, 100) MLP policy through ``gsd_bench.rollout.collect`` — one
episode timed and multiplied by 5, or all five with ``--full-eval``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np
import torch

from gsd_bench.domains.halfcheetah import FRAME_SKIP, HORIZON, SPEC, HalfCheetahEnv, default_threads, load_model
from gsd_bench.domains.halfcheetah.expert import VelocityExpert
from gsd_bench.rollout import collect


def gymnasium_rate(steps: int, seed: int) -> float:
    env = gym.make("HalfCheetah-v5")
    env.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, (steps, 6))
    t0 = time.perf_counter()
    for t in range(steps):
        _, _, _, truncated, _ = env.step(acts[t])
        if truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def raw_rollout_rate(n: int, steps: int, seed: int, nthread: int) -> float:
    model = load_model()
    datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
    pool = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
    state = np.zeros((n, nstate))
    start = HalfCheetahEnv(n, seed)
    start.reset(seed=seed)  # the same initial states as ours: contacts, hence cost, are alike
    state[:, 1:10], state[:, 10:] = start.qpos, start.qvel
    start.close()
    out = np.empty((n, FRAME_SKIP, nstate))
    # One random action per env step, held for its 5 substeps, exactly as ours receives them.
    acts = np.random.default_rng(seed).uniform(-1, 1, (8, n, 6)).astype(np.float32).astype(np.float64)
    ctrl = np.ascontiguousarray(np.repeat(acts[:, :, None, :], FRAME_SKIP, axis=2))
    models = [model] * n
    calls = max(1, steps // n)
    t0 = time.perf_counter()
    for i in range(calls):
        pool.rollout(models, datas, state, ctrl[i % 8], skip_checks=True, nstep=FRAME_SKIP,
                     state=out, chunk_size=max(1, n // (10 * max(1, nthread))))
        state[:] = out[:, -1]
    rate = calls * n / (time.perf_counter() - t0)
    pool.close()
    return rate


def ours_rate(n: int, steps: int, seed: int) -> float:
    env = HalfCheetahEnv(n, seed)
    env.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, (8, n, 6)).astype(np.float32)
    calls = max(1, steps // n)
    t0 = time.perf_counter()
    for i in range(calls):
        env.step(acts[i % 8])
    rate = calls * n / (time.perf_counter() - t0)
    env.close()
    return rate


def mlp_policy(hidden: int = 100) -> VelocityExpert:
    g = torch.Generator().manual_seed(0)
    dims = [18, hidden, hidden, 6]
    layers = [(torch.randn(o, i, generator=g) / i**0.5, torch.zeros(o)) for i, o in zip(dims[:-1], dims[1:])]
    return VelocityExpert(layers)


def evaluation_time(pool: int, episodes: int) -> tuple[float, int]:
    env = HalfCheetahEnv(pool, 0)
    behaviors = mlp_policy().behaviors(np.linspace(0.5, 5.5, pool))
    t0 = time.perf_counter()
    for e in range(episodes):
        ro = collect(env, behaviors, horizon=HORIZON, act_dim=6, action_low=SPEC.action_low,
                     action_high=SPEC.action_high, seed=e)
        SPEC.measure_factor(ro)
    return time.perf_counter() - t0, episodes


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, nargs="+", default=[256, 1500])
    ap.add_argument("--steps", type=int, default=60_000, help="env steps per measurement")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pool", type=int, default=1500)
    ap.add_argument("--full-eval", action="store_true", help="time all 5 evaluation episodes")
    args = ap.parse_args()
    torch.set_num_threads(1)
    nthread = default_threads()
    print(f"mujoco {mujoco.__version__}, gymnasium {gym.__version__}, simulator threads {nthread}")
    for n in args.batch:
        rates: dict[str, list[float]] = {"a": [], "b": [], "ours": []}
        for r in range(args.repeats):
            rates["a"].append(gymnasium_rate(min(args.steps, 20_000), r))
            rates["b"].append(raw_rollout_rate(n, args.steps, r, nthread))
            rates["ours"].append(ours_rate(n, args.steps, r))
        a, b, ours = (statistics.median(rates[k]) for k in ("a", "b", "ours"))
        print(f"batch {n:5d}: (a) gymnasium 1 env {a:9,.0f}/s | (b) raw mujoco.rollout {b:9,.0f}/s | "
              f"ours {ours:9,.0f}/s  ->  ours/(a) {ours / a:.2f}× (target ≥ 2), ours/(b) {ours / b:.2f}× "
              f"(target ≥ 0.8)")
    episodes = SPEC.episodes_per_behavior if args.full_eval else 1
    dt, done = evaluation_time(args.pool, episodes)
    total = dt / done * SPEC.episodes_per_behavior
    steps = args.pool * HORIZON * done
    what = "measured" if args.full_eval else f"1 episode measured ({dt:.1f} s) × {SPEC.episodes_per_behavior}"
    print(f"evaluation: {args.pool} behaviours × {SPEC.episodes_per_behavior} episodes × {HORIZON} steps with a "
          f"(100, 100) MLP via collect(): {total:.0f} s ({what}; {steps / dt:,.0f} env steps/s incl. policy)")


if __name__ == "__main__":
    main()
