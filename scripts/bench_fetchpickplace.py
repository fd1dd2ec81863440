"""Speed of the batched FetchPickPlace simulator, side by side with its references, in one run.

    python scripts/bench_fetchpickplace.py [--batch 100 500] [--steps 4000] [--repeats 3]

Env steps/s (uniform random actions; one step = 20 MuJoCo substeps) of
  (a) gymnasium-robotics ``FetchPickAndPlace-v4``, one env (the usual way to run it);
  (b) raw ``mujoco.rollout`` over the same batch on all threads: exactly the steps ours takes
      (ours' recorded start states, CTRL | MOCAP_POS | MOCAP_QUAT controls and solver warm
      starts), nstep = 20, one call per policy step, no action / observation / reward work (the
      physical limit of this machine for a closed-loop policy);
  ours ``FetchPickPlaceEnv`` on all threads, and on one thread (what the thread pool buys).
Measurements are interleaved (a, b, ours, ours-1 per repeat) and the median is reported, so that
load from other processes hits all alike; the ratios are also given paired within each repeat
(median [min, max]). Targets (issue 14): ours ≥ 1.5× (a), ≥ 0.8× (b).
The GSD training loop's own rate and the paper budget's projection come from
``scripts/bench_gsd_loop.py --domain fetchpickplace``; this script prints the env-only floor.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np

from gsd_bench.domains.fetchpickplace.env import HORIZON, N_SUBSTEPS, FetchPickPlaceEnv, default_threads

PAPER_STEPS = 10_000_000
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CONTROL = (mujoco.mjtState.mjSTATE_CTRL.value | mujoco.mjtState.mjSTATE_MOCAP_POS.value
            | mujoco.mjtState.mjSTATE_MOCAP_QUAT.value)


def gymnasium_rate(steps: int, seed: int) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import gymnasium_robotics  # noqa: F401  (registers FetchPickAndPlace-v4)

        env = gym.make("FetchPickAndPlace-v4")
    env.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, (steps, 4))
    t0 = time.perf_counter()
    for t in range(steps):
        _, _, _, truncated, _ = env.step(acts[t])
        if truncated:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def recorded_steps(n: int, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Our env's per-step start states (steps, n, nstate), controls (steps, n, ncontrol) and solver
    warm starts (steps, n, nv) under the same random actions ``ours_rate`` uses, so that (b)
    integrates exactly the steps ours does, with the same solver work."""
    env = FetchPickPlaceEnv(n, nthread=1)
    env.reset()
    m = env.model
    acts = _actions(n, seed)
    state, ctrl, warm = [], [], []
    for t in range(steps):
        state.append([_get(m, d, _FULL) for d in env._datas])
        warm.append([d.qacc_warmstart.copy() for d in env._datas])
        env.step(acts[t % len(acts)])
        ctrl.append([_get(m, d, _CONTROL) for d in env._datas])
    env.close()
    return np.array(state), np.array(ctrl), np.array(warm)


def _actions(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (HORIZON, n, 4)).astype(np.float32)


def _get(m: mujoco.MjModel, d: mujoco.MjData, spec: int) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, out, spec)
    return out


def raw_rollout_rate(n: int, steps: int, seed: int, nthread: int) -> float:
    model = FetchPickPlaceEnv(1, nthread=1).model
    calls = max(1, min(HORIZON, steps // n))
    state, ctrl, warm = recorded_steps(n, seed, calls)
    pool = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)
    datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
    out = np.empty((n, N_SUBSTEPS, state.shape[2]))
    control = np.ascontiguousarray(np.repeat(ctrl[:, :, None, :], N_SUBSTEPS, axis=2))
    chunk = max(1, n // (10 * max(1, nthread)))
    t0 = time.perf_counter()
    for t in range(calls):
        pool.rollout([model] * n, datas, state[t], control[t], control_spec=_CONTROL, skip_checks=True,
                     nstep=N_SUBSTEPS, initial_warmstart=warm[t], state=out, sensordata=None, chunk_size=chunk)
    rate = calls * n / (time.perf_counter() - t0)
    pool.close()
    return rate


def ours_rate(n: int, steps: int, seed: int, nthread: int | None) -> float:
    env = FetchPickPlaceEnv(n, seed, nthread=nthread)
    acts = _actions(n, seed)
    calls = max(1, min(HORIZON, steps // n))
    env.reset()
    t0 = time.perf_counter()
    for t in range(calls):
        env.step(acts[t])
    rate = calls * n / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, nargs="+", default=[100, 500])
    p.add_argument("--steps", type=int, default=5000, help="env steps per measurement (≤ 100 per copy)")
    p.add_argument("--gym-steps", type=int, default=1000, help="env steps of (a) per measurement")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    nthread = default_threads()
    print(f"mujoco {mujoco.__version__}, gymnasium {gym.__version__}, simulator threads {nthread}, "
          f"load average {os.getloadavg()[0]:.2f}")
    for n in args.batch:
        runs: dict[str, list[float]] = {"a": [], "b": [], "ours": [], "ours1": []}
        for r in range(args.repeats):
            runs["a"].append(gymnasium_rate(args.gym_steps, args.seed + r))
            runs["b"].append(raw_rollout_rate(n, args.steps, args.seed + r, nthread))
            runs["ours"].append(ours_rate(n, args.steps, args.seed + r, None))
            runs["ours1"].append(ours_rate(n, args.steps, args.seed + r, 1))
        a, b, ours, ours1 = (statistics.median(runs[k]) for k in ("a", "b", "ours", "ours1"))
        print(f"batch {n:4d}: (a) gymnasium-robotics 1 env {a:7,.0f}/s | (b) raw mujoco.rollout {b:7,.0f}/s | "
              f"ours {ours:7,.0f}/s (1 thread {ours1:7,.0f}/s) | ours/a {ours / a:.2f}× (target ≥ 1.5) | "
              f"ours/b {ours / b:.2f}× (target ≥ 0.8) | paper budget 1e7 steps, env only: "
              f"{PAPER_STEPS / ours / 3600:.1f} h")
        # The same ratios paired within each repeat (measured seconds apart, so that load which
        # drifts between repeats cancels): median [min, max] over the repeats.
        for ref, target in (("a", 1.5), ("b", 0.8)):
            ratios = sorted(o / r for o, r in zip(runs["ours"], runs[ref]))
            print(f"           ours/{ref} paired per repeat: {statistics.median(ratios):.2f}× "
                  f"[{ratios[0]:.2f}, {ratios[-1]:.2f}] over {len(ratios)} repeats (target ≥ {target})")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
