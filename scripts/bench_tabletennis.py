"""TableTennis figures: env steps/s (one copy vs batched), the expert's success and return height
per commanded style, and App. E.2's latent metrics for the expert (``--latents``, 5 trials each).

    python scripts/bench_tabletennis.py [--latents 40]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gsd_bench.domains.tabletennis import FACTOR_RANGE, SPEC, command_for, latent_metrics
from gsd_bench.domains.tabletennis.env import TableTennisEnv
from gsd_bench.domains.tabletennis.success import return_height, successful
from gsd_bench.rollout import collect


def run(env, behaviors, seed):
    return collect(env, behaviors, horizon=SPEC.horizon, act_dim=SPEC.act_dim, action_low=SPEC.action_low,
                   action_high=SPEC.action_high, seed=seed)


class Still:
    def reset(self):
        pass

    def act(self, obs):
        return np.zeros((len(obs), 7))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--latents", type=int, default=40)
    args = ap.parse_args()
    for n in (1, 16, 64):
        env = TableTennisEnv(n, 0)
        t = time.perf_counter()
        run(env, Still(), 0)
        print(f"env steps/s, {n:3d} copies: {n * SPEC.horizon / (time.perf_counter() - t):8.0f}")
    rng = np.random.default_rng(0)
    omega = rng.uniform(*FACTOR_RANGE, size=args.latents)
    env, expert = TableTennisEnv(len(omega), 0), SPEC.make_expert(command_for(omega), 0)
    ok, h = [], []
    t = time.perf_counter()
    for seed in range(5):
        track = run(env, expert, 100 + seed).info["ball_pos"]
        ok.append(successful(track))
        h.append(return_height(track))
    wall = time.perf_counter() - t
    ok, h = np.stack(ok, 1), np.stack(h, 1)
    print(f"expert, {args.latents} latents x 5 trials in {wall:.1f} s: trial success {ok.mean():.3f}, "
          f"App. E.2 {latent_metrics(ok, h)}")
    mean_h = h.mean(axis=1)
    print(f"wanted -> measured height: slope {np.polyfit(omega, mean_h, 1)[0]:.3f}, "
          f"r {np.corrcoef(omega, mean_h)[0, 1]:.3f}, mean |error| {np.abs(mean_h - omega).mean():.3f} m, "
          f"per-trial sd {h.std(axis=1).mean():.3f} m, range {h.min():.3f}-{h.max():.3f}")


if __name__ == "__main__":
    main()
