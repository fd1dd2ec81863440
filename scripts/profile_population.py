"""Where the CPU time goes: cProfile of 5 seeds of a method, trained either as 5 single runs or as
one population, with bench_population.py's settings (3 iterations, a 50-step warm start, one torch
thread, freed memory retained on both sides), printed by self time. Run it once per side and set
the kernels' rows (``run_backward``, ``tanh``, ``linear`` / ``baddbmm``, the simulator) side by side.

    python scripts/profile_population.py --domain halfcheetah --side population
    python scripts/profile_population.py --domain halfcheetah --side single
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
import bench_population as bp  # noqa: E402  (the benchmark's set-up, shared)

from gsd_bench.methods.population.memory import retain_freed_memory  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain", default="halfcheetah")
    p.add_argument("--side", choices=("population", "single"), required=True)
    p.add_argument("--method", default="gsd")
    p.add_argument("--rows", type=int, default=40, help="functions to print (default: 40)")
    args = p.parse_args()
    torch.set_num_threads(1)
    retain_freed_memory()
    overrides = {"bc_warmstart_steps": "50"}
    task, train, budget, _ = bp._setup(args.domain, args.method, overrides, 3, "extrapolation")
    seeds = [0, 1, 2, 3, 4]
    train_side = bp._population if args.side == "population" else bp._singles
    profile = cProfile.Profile(time.process_time)  # CPU seconds: other processes' load left out
    profile.enable()
    total, loop, _ = train_side(args.method, overrides, seeds, task, train, budget)
    profile.disable()
    print(f"{args.side}: {total:.2f} CPU-s in all, {loop:.2f} in iterations 2–3, under the profiler (it "
          "charges every Python call, so it slows the single runs most; ratios: bench_population.py)")
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(args.rows)
    print(text.getvalue())


if __name__ == "__main__":
    main()
