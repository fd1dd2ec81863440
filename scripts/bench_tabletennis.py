"""TableTennis figures (docs/tabletennis.md).

    python scripts/bench_tabletennis.py speed [--copies 1,16,64,200]
        env steps/s of a still arm, one copy vs batched, and the wall time of a 1000-episode
        evaluation (the evaluator's ``rollout_pool``: 200 behaviours x 5 episodes) for a still arm
        and for the expert with omega ~ U(Omega) (what ``oracle-full`` evaluates)
    python scripts/bench_tabletennis.py precision [--episodes 100] [--seed 1000]
        per interval of Omega: the expert commanded at the midpoint (and at demo-like targets,
        midpoint + N(0, (w/8)^2) clipped) over seeded launches: fraction whose measured return
        height lands inside the interval, mean and largest |error|, success rate; per style
        (push: I1-I2, lob: I4-I5) and App. E.2's latent metrics over 5 trials
    python scripts/bench_tabletennis.py calibrate
        re-runs the calibration sweep and prints the CALIBRATION table for __init__.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gsd_bench.domains.tabletennis import FACTOR_RANGE, SPEC, command_for, latent_metrics
from gsd_bench.domains.tabletennis import calibration
from gsd_bench.domains.tabletennis.env import TableTennisEnv
from gsd_bench.domains.tabletennis.success import return_height, successful
from gsd_bench.evaluator import rollout_pool
from gsd_bench.rollout import collect
from gsd_bench.splits import intervals

STYLES = (("push", 0, 2), ("intermediate", 2, 3), ("lob", 3, 5))
"""Styles by interval: I1-I2 flat pushes, I3 in between, I4-I5 lobs (the stroke family is continuous)."""


def run(env, behaviors, seed):
    return collect(env, behaviors, horizon=SPEC.horizon, act_dim=SPEC.act_dim, action_low=SPEC.action_low,
                   action_high=SPEC.action_high, seed=seed)


class Still:
    def reset(self):
        pass

    def act(self, obs):
        return np.zeros((len(obs), 7))


def speed(copies: list[int]) -> None:
    for n in copies:
        env = TableTennisEnv(n, 0)
        t = time.perf_counter()
        run(env, Still(), 0)
        wall = time.perf_counter() - t
        print(f"env steps/s, still arm, {n:4d} copies: {n * SPEC.horizon / wall:8.0f}  ({wall:.1f} s)")
        env.close()
    t = time.perf_counter()
    rollout_pool(SPEC, Still(), 200, seed=0, who="still")
    print(f"1000-episode evaluation (200 x 5), still arm: {time.perf_counter() - t:.1f} s")
    omega = np.random.default_rng(0).uniform(*FACTOR_RANGE, size=200)
    t = time.perf_counter()
    _, _, extra = rollout_pool(SPEC, SPEC.make_expert(command_for(omega), 0), 200, seed=0, who="expert")
    print(f"1000-episode evaluation (200 x 5), expert omega ~ U(Omega): {time.perf_counter() - t:.1f} s; {extra}")


def precision(episodes: int, seed: int) -> None:
    iv = intervals(FACTOR_RANGE)
    width = iv[0, 1] - iv[0, 0]
    rng = np.random.default_rng(seed)
    mids = np.repeat(iv.mean(axis=1), episodes)
    demo_like = np.clip(mids + rng.normal(0.0, width / 8, size=mids.shape), np.repeat(iv[:, 0], episodes),
                        np.repeat(iv[:, 1], episodes))
    for name, wanted in (("midpoints", mids), ("demo-like targets", demo_like)):
        env = TableTennisEnv(len(wanted), seed)
        t = time.perf_counter()
        ro = run(env, SPEC.make_expert(command_for(wanted), seed), seed)
        wall = time.perf_counter() - t
        env.close()
        h, ok = return_height(ro.info["ball_pos"]), successful(ro.info["ball_pos"])
        err = h - wanted
        print(f"\n{name}: {len(wanted)} episodes, launch seed {seed}, {wall:.1f} s")
        print("interval  range          inside   mean|err|  max|err|  mean err  success")
        for k in range(5):
            s = slice(k * episodes, (k + 1) * episodes)
            inside = (h[s] >= iv[k, 0]) & (h[s] <= iv[k, 1])
            print(f"I{k + 1}        [{iv[k, 0]:.2f}, {iv[k, 1]:.2f}]  {inside.mean():6.3f}   "
                  f"{np.abs(err[s]).mean():.4f}     {np.abs(err[s]).max():.4f}    {err[s].mean():+.4f}   "
                  f"{ok[s].mean():.3f}")
        which = np.repeat(np.arange(5), episodes)
        inside = (h >= iv[which, 0]) & (h <= iv[which, 1])
        print(f"all                      {inside.mean():6.3f}   {np.abs(err).mean():.4f}     {np.abs(err).max():.4f}"
              f"    {err.mean():+.4f}   {ok.mean():.3f}")
        for style, first, stop in STYLES:
            sel = (which >= first) & (which < stop)
            print(f"{style:12s} (I{first + 1}-I{stop}): {sel.sum()} episodes, success {ok[sel].mean():.3f}, "
                  f"inside {inside[sel].mean():.3f}, mean|err| {np.abs(err[sel]).mean():.4f}")
    # App. E.2 over latents (5 trials each)
    latents = np.random.default_rng(seed + 1).uniform(*FACTOR_RANGE, size=40)
    env = TableTennisEnv(len(latents), seed)
    expert = SPEC.make_expert(command_for(latents), seed)
    trials = [run(env, expert, seed + 10 + k).info["ball_pos"] for k in range(5)]
    ok = np.stack([successful(tr) for tr in trials], axis=1)
    h = np.stack([return_height(tr) for tr in trials], axis=1)
    print(f"\nApp. E.2, 40 latents x 5 trials: trial success {ok.mean():.3f}, {latent_metrics(ok, h)}; "
          f"wanted -> mean measured: mean|err| {np.abs(h.mean(axis=1) - latents).mean():.4f} m, "
          f"per-trial sd {h.std(axis=1).mean():.4f} m")


def calibrate() -> None:
    t = time.perf_counter()
    cmd, height, ok = calibration.sweep()
    print(f"{len(cmd)} commands x {calibration.LAUNCHES} launches, {time.perf_counter() - t:.1f} s; "
          f"success {ok.mean():.3f} (lowest command {ok[0].mean():.3f})")
    for c, h in zip(cmd, height):
        print(f"  {c:.2f} -> median {np.median(h):.4f}, sd {h.std():.4f}, range {h.min():.4f}-{h.max():.4f}")
    print("CALIBRATION = (")
    print(f"    {tuple(float(c) for c in cmd)},")
    print(f"    {tuple(round(float(m), 4) for m in np.median(height, axis=1))},")
    print(")")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--copies", default="1,16,64,200")
    p = sub.add_parser("precision")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1000)
    sub.add_parser("calibrate")
    args = ap.parse_args()
    if args.what == "speed":
        speed([int(c) for c in args.copies.split(",")])
    elif args.what == "precision":
        precision(args.episodes, args.seed)
    else:
        calibrate()


if __name__ == "__main__":
    main()
