"""Env steps/s of the whole GSD training loop on one domain, and the paper budget's projection.

Runs ``GSD.fit`` (extrapolation split, seed 0) with the domain's preset
(``methods/presets/<domain>.json``; e.g. DriveLaneshift: update interval 1000 = 20 env copies ×
50 steps, PPOBC, BC warm start; HalfCheetah: update interval 10,000 = 10 copies × 1000 steps) for
a fixed number of env steps, i.e. everything the loop does: batched rollouts, discriminator,
decoder (with the GSD constraint), rewards, GAE and the PPO(BC) epochs. Prints the rate of the
online loop (warm start excluded), the warm start's one-off seconds, a per-phase breakdown, and
the projected wall time of the domain's paper budget (DriveLaneshift 5e6 env steps, target 15
min; HalfCheetah 1.5e7, target 45 min) and of its quick tier, each = warm start + steps / loop
rate (training only; the evaluation of the behaviour pool is timed by the domain's own benchmark
script and is not included). Each figure is given twice: from wall
time, and from this process's CPU time (the learner runs on one torch thread, so CPU time is what
one uncontended core would take — the robust figure on a machine shared with other jobs).

    python scripts/bench_gsd_loop.py [--domain drivelaneshift] [--steps 200000] [--split extrapolation]
        [--set key=value ...] [--profile out.prof] [--json out.json]
    python scripts/bench_gsd_loop.py --against REV [--rounds 3] [--steps 40000] [...]

``--against REV`` measures a speed-up side by side: it checks git revision REV out into a
temporary worktree and runs the benchmark alternately on REV's code and on this checkout's,
``--rounds`` times each, then prints the loop rates (env steps per CPU-second, warm start
excluded) and their median ratio. Alternating in one run is what makes the ratio meaningful on a
machine whose per-core speed drifts by tens of percent between runs.

``--profile`` also writes a cProfile of the fit (view with ``python -m pstats`` or snakeviz).
Timings on a shared machine vary; the script reports the machine's load average alongside.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from gsd_bench import demos
from gsd_bench.domains import DOMAINS, get_domain
from gsd_bench.runner import get_budget, make_task

TARGET_S = {"drivelaneshift": 15 * 60, "halfcheetah": 45 * 60}
"""Wall-time targets of the paper budget (the domains' issues); other domains have none."""


def bench(domain: str, steps: int, split: str, overrides: dict[str, str], profile: str | None) -> dict:
    from gsd_bench.methods import online
    from gsd_bench.methods.gsd import GSD

    spec = get_domain(domain)
    train, val = demos.load(domain).split(split)
    quick, paper = get_budget(spec, "quick"), get_budget(spec, "paper")
    budget = type(quick)(tier="bench", env_steps=steps, pool_size=quick.pool_size)
    method = GSD()
    if overrides:
        method.set_overrides(overrides)
    phases: dict[str, float] = defaultdict(float)
    cpu: dict[str, float] = defaultdict(float)

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            out = fn(*args, **kwargs)
            phases[name] += time.perf_counter() - t0
            cpu[name] += time.process_time() - c0
            return out
        return wrapper

    patches = {"collect_rollout": online.collect_rollout, "ppo_update": online.ppo_update,
               "infer_demo_latents": online.infer_demo_latents}
    for name, fn in patches.items():
        setattr(online, name, timed(name, fn))
    method._warm_start = timed("bc_warmstart", method._warm_start)
    method.update_discriminator = timed("discriminator", method.update_discriminator)
    method.update_decoder = timed("decoder", method.update_decoder)
    method.rewards = timed("rewards", method.rewards)
    prof = None
    if profile:
        import cProfile

        prof = cProfile.Profile()
    try:
        import torch

        torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # its first construction imports torch._dynamo (~3 s)

        t0, c0 = time.perf_counter(), time.process_time()
        if prof:
            prof.enable()
        method.fit(make_task(spec, split, val), train, budget=budget, seed=0)
        if prof:
            prof.disable()
        wall, cpu_total = time.perf_counter() - t0, time.process_time() - c0
    finally:
        for name, fn in patches.items():
            setattr(online, name, fn)
    if prof:
        prof.dump_stats(profile)
    warm = phases.get("bc_warmstart", 0.0)
    loop = wall - warm
    rate = method.env_steps_used / loop
    warm_cpu = cpu.get("bc_warmstart", 0.0)
    loop_cpu = cpu_total - warm_cpu
    rate_cpu = method.env_steps_used / loop_cpu
    accounted = sum(v for k, v in phases.items() if k != "bc_warmstart")
    phases["other (GAE, values, batch, loop)"] = loop - accounted
    cpu["other (GAE, values, batch, loop)"] = loop_cpu - sum(v for k, v in cpu.items() if k != "bc_warmstart")
    cfg = method.cfg
    return {
        "domain": domain, "split": split, "env_steps": method.env_steps_used, "wall_s": wall, "warmstart_s": warm,
        "loop_s": loop, "loop_steps_per_s": rate, "fit_steps_per_s": method.env_steps_used / wall,
        "num_envs": cfg.update_interval // spec.horizon, "iterations": method.env_steps_used // cfg.update_interval,
        "phases_s": dict(phases),
        "paper_env_steps": paper.env_steps,
        "projected_paper_s": warm + paper.env_steps / rate, "projected_quick_s": warm + quick.env_steps / rate,
        # CPU seconds of this process: what one uncontended core would take (the learner runs
        # on one torch thread), robust to other jobs sharing the machine
        "cpu_s": cpu_total, "warmstart_cpu_s": warm_cpu, "loop_cpu_s": loop_cpu,
        "loop_steps_per_cpu_s": rate_cpu, "phases_cpu_s": dict(cpu),
        "projected_paper_cpu_s": warm_cpu + paper.env_steps / rate_cpu,
        "projected_quick_cpu_s": warm_cpu + quick.env_steps / rate_cpu,
        "target_paper_s": TARGET_S.get(domain), "loadavg_1m_before_after": None,
    }


REPO = Path(__file__).resolve().parent.parent


@contextmanager
def baseline_checkout(rev: str, tmp: Path) -> Iterator[Path]:
    """A PYTHONPATH entry importing ``gsd_bench`` from git revision ``rev``, for the block's length.

    The package maps ``gsd_bench`` to ``benchmark/`` and ``gsd_bench.methods`` to ``methods/``
    (pyproject's package-dir); a symlink farm over a temporary worktree reproduces that layout."""
    tree = tmp / "tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(tree), rev], check=True)
    try:
        (tree / "benchmark" / "methods").symlink_to(tree / "methods")
        (tmp / "pkg").mkdir()
        (tmp / "pkg" / "gsd_bench").symlink_to(tree / "benchmark")
        yield tmp / "pkg"
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False)


def compare(args: argparse.Namespace) -> None:
    passthrough = ["--domain", args.domain, "--steps", str(args.steps), "--split", args.split]
    for kv in args.set:
        passthrough += ["--set", kv]
    rates: dict[str, list[float]] = {"baseline": [], "current": []}
    with tempfile.TemporaryDirectory() as tmp, baseline_checkout(args.against, Path(tmp)) as old:
        for r in range(args.rounds):
            for name in ("baseline", "current"):
                env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
                if name == "baseline":
                    env["PYTHONPATH"] = str(old)
                out = Path(tmp) / f"{name}{r}.json"
                subprocess.run([sys.executable, __file__, *passthrough, "--json", str(out)], env=env, check=True,
                               stdout=subprocess.DEVNULL)
                res = json.loads(out.read_text())
                rates[name].append(res["loop_steps_per_cpu_s"])
                print(f"round {r + 1} {name:8s} {res['loop_steps_per_cpu_s']:8,.0f} env steps per CPU-second  "
                      f"(paper budget {res['projected_paper_cpu_s'] / 60:.1f} min)", flush=True)
    ratios = [c / b for b, c in zip(rates["baseline"], rates["current"])]
    print(f"current / {args.against}: median {statistics.median(ratios):.3f}× "
          f"(rounds: {', '.join(f'{x:.3f}' for x in ratios)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain", default="drivelaneshift", choices=sorted(DOMAINS))
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--split", default="extrapolation", choices=["extrapolation", "interpolation"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="GSD config override")
    ap.add_argument("--profile", help="write a cProfile of the fit here")
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument("--against", metavar="REV", help="compare with git revision REV, side by side")
    ap.add_argument("--rounds", type=int, default=3, help="alternations of --against (default 3)")
    args = ap.parse_args()
    if args.against:
        compare(args)
        return
    overrides = dict(kv.split("=", 1) for kv in args.set)
    load0 = os.getloadavg()[0]
    out = bench(args.domain, args.steps, args.split, overrides, args.profile)
    out["loadavg_1m_before_after"] = [load0, os.getloadavg()[0]]
    out["cpus"] = os.cpu_count()
    for k, v in out.items():
        if k in ("phases_s", "phases_cpu_s"):
            total = out["wall_s" if k == "phases_s" else "cpu_s"]
            unit = "s" if k == "phases_s" else "cpu-s"
            for name, s in sorted(v.items(), key=lambda kv: -kv[1]):
                print(f"  phase {name:34s} {s:9.2f} {unit}  ({s / total:5.1%})")
        else:
            print(f"{k:40s} {f'{v:,.2f}' if isinstance(v, float) else v}")
    target = out["target_paper_s"]
    for key, what in (("projected_paper_s", "wall clock, as measured"),
                      ("projected_paper_cpu_s", "one uncontended core, from CPU time")):
        line = f"paper budget ({out['paper_env_steps']:.3g} steps), {what}: {out[key] / 60:.1f} min projected"
        if target is not None:
            line += f", {'under' if out[key] < target else 'OVER'} the {target // 60}-minute target"
        print(line)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
