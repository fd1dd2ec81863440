"""Would ``torch.compile`` lift the population's CPU ratio? One PPO minibatch update (clipped
surrogate + value loss, backward, Adam) of HalfCheetah's preset networks — policy and value MLPs
(19 → 100 → 100 → 6 / 1, tanh), 256 rows — timed in CPU seconds four ways: 5 single runs
(``blocks.mlp``, one fused AdamW each, as ``methods.blocks.adam``) and one 5-member population
(``EnsembleMLP``, one ``baddbmm`` a layer, one AdamW over the stacked tensors),
each eager and with the loss compiled (inductor; forward and backward). Rounds alternate the four,
so load that drifts between rounds falls on all of them; ratios are paired within a round. Freed
memory is retained on both sides, as in ``bench_population.py``.

    python scripts/probe_compile.py --rounds 5

A probe of one update, not of the loop: the population's real update also clips, normalises and
draws minibatches per member. Compiled code does not give the eager kernels' bits, so a compiled
population could not be the single runs' numbers (docs/population.md, *Where the time goes*).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn

from gsd_bench.methods.blocks import mlp
from gsd_bench.methods.population.ensemble import EnsembleMLP
from gsd_bench.methods.population.memory import retain_freed_memory

OBS, ACT, HIDDEN, ROWS, MEMBERS = 19, 6, 100, 256, 5


def ppo_loss(mu, v, log_std, act, old_logp, adv, ret):
    """The clipped surrogate plus half the value loss, summed over any leading member axis."""
    logp = (-0.5 * ((act - mu) / log_std.exp()) ** 2 - log_std - 0.9189385).sum(-1)
    ratio = (logp - old_logp).exp()
    surrogate = -torch.min(ratio * adv, ratio.clamp(0.8, 1.2) * adv).mean(-1)
    return (surrogate + 0.5 * ((v - ret) ** 2).mean(-1)).sum()


class Side(nn.Module):
    """Policy mean and value networks of 5 seeds: 5 ``Side(None)`` single runs (``blocks.mlp``, as
    the single runs build them) or one ``Side(members)`` population (``EnsembleMLP`` over those
    MLPs with ``exact=False``: one ``baddbmm`` per layer)."""

    def __init__(self, members: int | None):
        super().__init__()
        nets = [(mlp(OBS, [HIDDEN, HIDDEN], ACT), mlp(OBS, [HIDDEN, HIDDEN], 1)) for _ in range(members or 1)]
        if members is None:
            self.pi, self.v = nets[0]
            self.log_std = nn.Parameter(torch.zeros(ACT))
        else:
            self.pi = EnsembleMLP([n[0] for n in nets], exact=False)
            self.v = EnsembleMLP([n[1] for n in nets], exact=False)
            self.log_std = nn.Parameter(torch.zeros(members, 1, ACT))

    def forward(self, obs, act, old_logp, adv, ret):
        return ppo_loss(self.pi(obs), self.v(obs).squeeze(-1), self.log_std, act, old_logp, adv, ret)


def batch(*lead):
    return (torch.randn(*lead, ROWS, OBS), torch.randn(*lead, ROWS, ACT), torch.randn(*lead, ROWS),
            torch.randn(*lead, ROWS), torch.randn(*lead, ROWS))


def side(compiled: bool, population: bool):
    """A closure doing one update of 5 seeds' worth, and its warm-up cost is paid here."""
    torch.manual_seed(0)
    models = [Side(MEMBERS)] if population else [Side(None) for _ in range(MEMBERS)]
    opts = [torch.optim.AdamW(m.parameters(), lr=3e-4, weight_decay=0.0, fused=True) for m in models]
    losses = [torch.compile(m, dynamic=False) if compiled else m for m in models]
    data = [batch(MEMBERS)] if population else [batch() for _ in models]

    def update():
        for loss, opt, d in zip(losses, opts, data):
            opt.zero_grad(set_to_none=True)
            loss(*d).backward()
            opt.step()

    for _ in range(5):  # compiles (first call) and warms the allocator
        update()
    return update


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=200, help="updates per side per round (default: 200)")
    args = p.parse_args()
    torch.set_num_threads(1)
    retain_freed_memory()  # as bench_population.py, both sides
    names = {("single", False): "5 single runs, eager", ("single", True): "5 single runs, compiled",
             ("population", False): "population of 5, eager", ("population", True): "population of 5, compiled"}
    updates = {k: side(k[1], k[0] == "population") for k in names}
    ms = {k: [] for k in names}
    for _ in range(args.rounds):
        for k, update in updates.items():
            t0 = time.process_time()
            for _ in range(args.steps):
                update()
            ms[k].append((time.process_time() - t0) / args.steps * 1e3)
    print(f"CPU ms per update of 5 seeds (one thread; median of {args.rounds} rounds [min, max]):")
    for k, name in names.items():
        print(f"  {name:28s} {statistics.median(ms[k]):6.2f} [{min(ms[k]):.2f}, {max(ms[k]):.2f}]")
    base = ms[("single", False)]
    print("ratios against 5 eager single runs, paired per round (median [min, max]):")
    for k, name in names.items():
        if k != ("single", False):
            r = [b / x for b, x in zip(base, ms[k])]
            print(f"  {name:28s} {statistics.median(r):5.2f}× [{min(r):.2f}, {max(r):.2f}]")


if __name__ == "__main__":
    main()
