"""The online-imitation loop (paper Algorithm 2) for a population: P members of one method —
different seeds, and different numeric hyperparameters — trained as one batched computation.

One iteration, every tensor (P, …) with member k's rows from member k's networks and stream::

    rollout   z^π ~ N(0, I) per copy; one episode per copy in P × n batched env copies  (line 3)
    infer     z^ξ per member and demonstration (product of Gaussians)                 (line 3)
    hook 1    update_discriminator(batch)                                            (lines 4–5)
    hook 2    update_decoder(batch)                                                  (lines 6–7)
    rewards   r = softplus(D_logit) + (1 − λ_I) · clip(log q(z^π|s,a)), λ_I per member  (line 8)
    update    GAE, then PPO / PPOBC per member                                       (line 8)

A population is built from P ordinary single-run method instances (``OnlineImitation``
subclasses, each with its own ``--set`` overrides): each builds its networks from its own seed
exactly as its single run would, and the population stacks them (``ensemble.ensemble_of``) and
their optimisers (``optim.MemberAdam``). At the end (and at every checkpoint) each member's
slice is written back into its instance, whose own ``save`` / ``behaviors`` / ``config`` /
``diagnostics`` then serve the record — so a member's record is made by the same code as a
single run's. A population hook class (``methods.py``) supplies the method's two hooks, like the
single-run method files.

Members may differ in any float option (``PER_MEMBER``); everything else — widths, step counts,
batch sizes, the update interval, strings and switches — shapes the batched computation and must
agree (``check_compatible`` says which option differs).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
import torch

from gsd_bench.api import Budget, ResumeError, Task, atomic_write_bytes, curve_iterations
from gsd_bench.methods.blocks import DemoTensors, demo_tensors, obs_clip, observation_normaliser
from gsd_bench.methods.decoder import gaussian_log_prob
from gsd_bench.methods.online import OnlineConfig, OnlineImitation
from gsd_bench.methods.persistence import TRAIN_STATE, same_config, saved_iteration
from gsd_bench.methods.population.elementwise import softplus
from gsd_bench.methods.population.ensemble import Ensemble, ensemble_of
from gsd_bench.methods.population.envs import MemberEnvs
from gsd_bench.methods.population.determinism import deterministic_kernels
from gsd_bench.methods.population.memory import retain_freed_memory
from gsd_bench.methods.population.objectives import (PPOValues, bc_warmstart, column, gae, infer_demo_latents,
                                                     ppo_update, take)
from gsd_bench.methods.population.optim import MemberAdam, MemberRandom
from gsd_bench.methods.population.rollout import MemberBatch, MemberRollout, collect_rollout
from gsd_bench.methods.ppo import bc_weight, rl_weight
from gsd_bench.types import Trajectory

POPULATION_STATE = "population.pt"
"""The population's resumable state (all members, one file), in member 0's checkpoint folder."""

PER_MEMBER = frozenset({
    # PPO / PPOBC
    "policy_lr", "policy_weight_decay", "init_log_std", "clip", "entropy_coef", "value_coef", "gamma", "gae_lambda",
    "max_grad_norm", "bc_weight", "bc_halflife", "bc_warmstart_lr",
    # the shared online options
    "lambda_i", "disc_lr", "gp_weight", "dec_lr", "dec_grad_clip", "dec_reward_low", "dec_reward_high",
    "dec_weight_decay",
    # conditioned distillation
    "lambda_s", "b_init", "distill_weight",
    # the GSD constraint
    "lambda_c", "lambda_init", "lambda_lr", "slack", "lambda_max", "violation_target",
})
"""Options that may differ between members: each is read per member wherever it is used (the
learning rates and weight decays through the members' own optimisers, the initial values through
the members' own networks)."""


class PopulationError(ValueError):
    """Members that cannot be trained as one population (another method, an option that shapes the
    computation differs, a method without a population twin)."""


def check_compatible(configs: Sequence[OnlineConfig]) -> None:
    """Raise ``PopulationError`` naming the first option (outside ``PER_MEMBER``) that differs."""
    first = configs[0]
    for cfg in configs[1:]:
        if type(cfg) is not type(first):
            raise PopulationError(f"members have different config types: {type(first).__name__}, {type(cfg).__name__}")
        for f in dataclasses.fields(first):
            if f.name not in PER_MEMBER and getattr(cfg, f.name) != getattr(first, f.name):
                raise PopulationError(f"members differ in {f.name} ({getattr(first, f.name)!r} vs "
                                      f"{getattr(cfg, f.name)!r}), which shapes the batched computation; only "
                                      f"{', '.join(sorted(PER_MEMBER & {g.name for g in dataclasses.fields(first)}))} "
                                      f"may differ within a population")
        if (cfg.bc_weight > 0) != (first.bc_weight > 0):
            raise PopulationError("members differ in whether they use PPOBC (bc_weight > 0 for some, 0 for others)")


class PopulationOnline:
    """The population twin of ``OnlineImitation``: the loop here, two hooks per method."""

    single: ClassVar[type[OnlineImitation]] = OnlineImitation
    """The single-run method whose members this class trains (exactly this class)."""
    member_options: ClassVar[frozenset[str]] = PER_MEMBER
    """Options that may differ between members (the runner groups jobs by it)."""
    state_file: ClassVar[str] = POPULATION_STATE
    """File name of the population's resumable state, in its first member's checkpoint folder."""
    error: ClassVar[type[Exception]] = PopulationError
    """What the class raises for members it cannot batch together (the runner reports it, exit 2)."""
    iteration_hook: ClassVar[Callable[["PopulationOnline", int], None] | None] = None
    """Instrumentation seam called after every iteration (tests inject interruptions here)."""

    @staticmethod
    def saved_iteration(checkpoint_dir: Path) -> int | None:
        """The iteration a member's single-run state in ``checkpoint_dir`` was saved after (None:
        none). Members resumed to different points cannot be batched (``_restart_members``), so a
        sweep puts only members saved at one point into one population."""
        return saved_iteration(Path(checkpoint_dir) / TRAIN_STATE)

    def __init__(self, members: Sequence[OnlineImitation], seeds: Sequence[int], *, device: str = "cpu",
                 exact: bool | None = None, state_path: Path | None = None, resume: bool = False,
                 progress: Callable[[int, int], None] | None = None) -> None:
        if not members or len(members) != len(seeds):
            raise PopulationError(f"need one seed per member, got {len(members)} members and {len(seeds)} seeds")
        for m in members:
            if type(m) is not self.single:
                raise PopulationError(f"{type(self).__name__} trains {self.single.__name__} members, "
                                      f"not {type(m).__name__}")
        self.members, self.seeds = list(members), [int(s) for s in seeds]
        self.P = len(self.members)
        self.device = torch.device(device)
        self.exact = self.device.type == "cpu" if exact is None else exact
        self.state_path, self.resume = state_path, resume
        self.progress = progress
        self.env_steps_used = 0

    @property
    def conditioned(self) -> bool:
        return self.single.conditioned

    # ----------------------------------------------------------------- hooks (Algorithm 2)
    def update_discriminator(self, batch: MemberBatch) -> dict[str, list[float]]:
        raise NotImplementedError

    def update_decoder(self, batch: MemberBatch) -> dict[str, list[float]]:
        from gsd_bench.methods.population.objectives import decoder_step

        metrics: dict[str, list[float]] = {}
        for _ in range(self.cfg.dec_steps):
            metrics = decoder_step(self.nets["decoder"], self.opts["decoder"], batch.sa, batch.z,
                                   batch=self.cfg.dec_batch, rng=self.rng, grad_clip=self.dec_clip,
                                   clipped=self.dec_clipped)
        return metrics

    # ----------------------------------------------------------------- per-member values
    def per_member(self, name: str, fn: Callable[[Any], float] = float) -> torch.Tensor:
        """(P, 1) float32 of ``fn(member's option)`` computed in double, as the single run does."""
        return column([fn(getattr(c, name)) for c in self.cfgs], self.device)

    def disc_input(self, sa: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return torch.cat([sa, z], dim=-1) if self.conditioned else sa

    @torch.no_grad()
    def rewards(self, batch: MemberBatch) -> tuple[torch.Tensor, dict[str, list[float]]]:
        """``OnlineImitation.rewards`` per member, (P, M)."""
        imitation = softplus(self.nets["disc"](self.disc_input(batch.sa, batch.z)))  # discriminators.imitation_reward
        raw_log_q = self.nets["decoder"].log_prob(batch.z, batch.sa)
        log_q = raw_log_q
        if self.reward_clipped:
            log_q = torch.clamp(log_q, min=self.reward_low, max=self.reward_high)
        log_prior = gaussian_log_prob(batch.z, torch.zeros_like(batch.z), torch.zeros_like(batch.z))
        stats = {"charts/reward_imitation": imitation.mean(-1).tolist(), "charts/log_q": log_q.mean(-1).tolist(),
                 "charts/log_q_gain": (raw_log_q - log_prior).mean(-1).tolist()}
        return imitation + self.info_weight * log_q, stats

    # ----------------------------------------------------------------- fit
    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget) -> None:
        retain_freed_memory()
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # as OnlineImitation.fit: the learner is small
        try:
            with deterministic_kernels(self.device):
                self._fit(task, demos, budget)
        finally:
            torch.set_num_threads(threads)

    def _prepare(self, task: Task, demos: Sequence[Trajectory]) -> None:
        """Resolve and build every member as its single run would, then the batched twins."""
        for m in self.members:
            m.preset, m.cfg = m._resolve(task.domain_id, task.split)
        self.cfgs = [m.cfg for m in self.members]
        check_compatible(self.cfgs)
        self.cfg = cfg = self.cfgs[0]
        self._task = task
        for m, seed in zip(self.members, self.seeds):
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                m._build(task)
        shift, scale = observation_normaliser(demos, cfg.obs_norm, cfg.obs_norm_mode)
        for m in self.members:
            m.shift, m.scale = torch.as_tensor(shift), torch.as_tensor(scale)
            m.trace = type(m.trace)()  # the single run's fresh trace (its class lives in online's module)
        dev = self.device
        self.shift, self.scale = torch.as_tensor(shift).to(dev), torch.as_tensor(scale).to(dev)
        self.obs_clip = obs_clip(cfg.obs_norm_mode) if cfg.obs_norm else None
        d = demo_tensors(demos, shift, scale, self.obs_clip)
        self.demo = DemoTensors(obs=d.obs.to(dev), acts=d.acts.to(dev), demo=d.demo.to(dev), num_demos=d.num_demos)
        self.low = torch.as_tensor(task.action_low, dtype=torch.float32).to(dev)
        self.high = torch.as_tensor(task.action_high, dtype=torch.float32).to(dev)
        self.rng = MemberRandom(self.seeds, dev)
        self._stack_members()
        # per-member constants, from the doubles the single run computes in Python
        inf = math.inf
        self.info_weight = self.per_member("lambda_i", lambda v: 1.0 - v)
        self.reward_clipped = any(c.dec_reward_low is not None or c.dec_reward_high is not None for c in self.cfgs)
        self.reward_low = self.per_member("dec_reward_low", lambda v: -inf if v is None else v)
        self.reward_high = self.per_member("dec_reward_high", lambda v: inf if v is None else v)
        self.dec_clip = self.per_member("dec_grad_clip", lambda v: inf if v is None else v).squeeze(1)
        clipped = [c.dec_grad_clip is not None for c in self.cfgs]
        self.dec_clipped = torch.tensor(clipped, device=dev) if any(clipped) else None
        self.ppo = PPOValues(clip_low=self.per_member("clip", lambda v: 1 - v),
                             clip_high=self.per_member("clip", lambda v: 1 + v), clip=self.per_member("clip"),
                             value_coef=self.per_member("value_coef"), entropy_coef=self.per_member("entropy_coef"),
                             max_grad_norm=self.per_member("max_grad_norm"))
        self.gamma = self.per_member("gamma")
        self.gamma_lam = column([c.gamma * c.gae_lambda for c in self.cfgs], dev)

    def _stack_members(self) -> None:
        """The ensembled networks and optimisers from the members' current ones."""
        self.nets: dict[str, Ensemble] = {}
        self.stacked_of: dict[int, torch.Tensor] = {}
        for name in self.members[0].nets:
            ens = ensemble_of([m.nets[name] for m in self.members], exact=self.exact).to(self.device)
            self.nets[name] = ens
            mine = dict(ens.named_parameters())
            for m in self.members:
                for pname, p in m.nets[name].named_parameters():
                    self.stacked_of[id(p)] = mine[pname]
        self.opts = {name: MemberAdam.like([m.opts[name] for m in self.members], self.stacked_of)
                     for name in self.members[0].opts}
        # the PPO optimiser's parameters in the single run's clipping order (policy, then value)
        ppo0 = self.members[0].opts["ppo"]
        self.ppo_params = [self.stacked_of[id(p)] for g in ppo0.param_groups for p in g["params"]]

    def _fit(self, task: Task, demos: Sequence[Trajectory], budget: Budget) -> None:
        self._prepare(task, demos)
        cfg, horizon = self.cfg, task.horizon
        num_envs = max(1, cfg.update_interval // horizon)
        if budget.env_steps < num_envs * horizon:
            num_envs = max(1, budget.env_steps // horizon)
        iterations = max(1, budget.env_steps // (num_envs * horizon))
        start = self._resume() if self.resume else None
        if start is None:
            start = 0
            self._warm_start()
        env = MemberEnvs(task.make_env, self.P, num_envs, self.seeds)
        buf = MemberRollout.empty(horizon, self.P, num_envs, task.obs_dim, task.act_dim, cfg.latent_dim, self.device)
        curves = [m.ctx.curve is not None for m in self.members]
        if any(curves) and not all(curves):
            raise PopulationError("either every member of a population keeps a learning curve or none does")
        curve_at = curve_iterations(iterations, self.members[0].ctx.curve_points) if all(curves) else ()
        try:
            for it in range(start, iterations):
                t0 = time.perf_counter()
                env_seeds = [int(np.random.SeedSequence([s, it]).generate_state(1)[0]) for s in self.seeds]
                metrics = self._iteration(env, buf, env_seeds, progress=it / iterations)
                rate = num_envs * horizon / (time.perf_counter() - t0)
                # the steps' metrics stay tensors until here: one device-to-host copy per iteration
                metrics = {key: v.tolist() if isinstance(v, torch.Tensor) else v for key, v in metrics.items()}
                for k, m in enumerate(self.members):
                    m.trace.add({key: v[k] for key, v in metrics.items()} | {"charts/env_steps_per_s": rate})
                if it + 1 in curve_at:  # each member scored as its single run would be (OnlineImitation._fit)
                    self.export()
                    for m in self.members:
                        m.env_steps_used = (it + 1) * num_envs * horizon
                        m.ctx.curve(m.env_steps_used)
                if self.state_path is not None and ((it + 1) % cfg.checkpoint_every == 0 or it + 1 == iterations):
                    self._save_state(it + 1)
                if self.progress is not None:
                    self.progress(it + 1, iterations)
                if type(self).iteration_hook is not None:
                    type(self).iteration_hook(self, it + 1)
        finally:
            env.close()
        self.export()
        self.env_steps_used = iterations * num_envs * horizon
        for m in self.members:
            m.env_steps_used = self.env_steps_used

    def _warm_start(self) -> None:
        """``OnlineImitation._warm_start`` for every member (BC on demo (s, prior z))."""
        cfg = self.cfg
        if cfg.bc_warmstart_steps <= 0:
            return
        if cfg.bc_warmstart_latent == "transition":
            z = self.rng.randn(len(self.demo.obs), cfg.latent_dim)
        else:
            z = self.rng.randn(self.demo.num_demos, cfg.latent_dim)[:, self.demo.demo]
        x = torch.cat([self.demo.obs.expand(self.P, -1, -1), z], dim=-1)
        mse = bc_warmstart(self.nets["policy"], x, self.demo.acts, steps=cfg.bc_warmstart_steps,
                           lrs=[c.bc_warmstart_lr for c in self.cfgs], minibatch=cfg.minibatch_size, rng=self.rng,
                           loss=cfg.bc_warmstart_loss)
        for m, v in zip(self.members, mse):
            m.bc_warmstart_mse = v

    def _iteration(self, env: MemberEnvs, buf: MemberRollout, env_seeds: list[int],
                   progress: float) -> dict[str, list[float]]:
        cfg, P = self.cfg, self.P
        policy, value = self.nets["policy"], self.nets["value"]
        # --- rollout (line 3)
        buf.z.copy_(self.rng.randn(buf.num_envs, cfg.latent_dim))
        collect_rollout(env, policy, buf, seeds=env_seeds, shift=self.shift, scale=self.scale, low=self.low,
                        high=self.high, rng=self.rng, clip=self.obs_clip, noise_at_once=self.device.type != "cpu")
        batch = self._policy_batch(buf, progress)
        # --- the two hooks (lines 4–7)
        metrics = self.update_discriminator(batch)
        metrics |= self.update_decoder(batch)
        # --- rewards from the updated D and q, then GAE
        T, N = buf.horizon, buf.num_envs
        rewards, reward_stats = self.rewards(batch)
        rewards = rewards.view(P, T, N).transpose(0, 1)
        with torch.no_grad():
            values = value(batch.x).view(P, T, N).transpose(0, 1)
        adv, ret = gae(rewards, values, self.gamma, self.gamma_lam)
        # --- policy update: PPO, plus the BC term on (s, z^ξ, a) for PPOBC
        w = [bc_weight(c, progress) for c in self.cfgs]
        bc = None
        if any(v > 0 for v in w):
            if not all(v > 0 for v in w):
                raise PopulationError(f"members' PPOBC weights reached 0 at different iterations ({w})")
            latents = take(batch.demo_latents, self.demo.demo.expand(P, -1))
            bc = (torch.cat([self.demo.obs.expand(P, -1, -1), latents], dim=-1), self.demo.acts,
                  column(w, self.device))
        rl = [rl_weight(c, progress) for c in self.cfgs]
        metrics |= ppo_update(policy, value, self.opts["ppo"], self.ppo_params, x=batch.x, raw=batch.raw,
                              advantages=adv.transpose(0, 1).reshape(P, -1), returns=ret.transpose(0, 1).reshape(P, -1),
                              c=self.ppo, epochs=cfg.ppo_epochs, minibatch_size=cfg.minibatch_size, rng=self.rng,
                              bc=bc, rl_weight=column(rl, self.device), rl_is_one=[v == 1.0 for v in rl])
        metrics |= reward_stats
        metrics["charts/bc_weight"] = w
        return metrics

    def _policy_batch(self, buf: MemberRollout, progress: float) -> MemberBatch:
        z = buf.z.unsqueeze(0).expand(buf.horizon, -1, -1, -1)
        return MemberBatch(
            sa=buf.members_first(torch.cat([buf.obs[:-1], buf.acts], dim=-1)), z=buf.members_first(z),
            x=buf.members_first(torch.cat([buf.obs[:-1], z], dim=-1)), raw=buf.members_first(buf.raw),
            next_obs=buf.members_first(buf.obs[1:]),
            demo_latents=infer_demo_latents(self.nets["decoder"], self.demo, self.P), progress=progress,
        )

    # ----------------------------------------------------------------- members
    def export(self, *, optimisers: bool = False) -> None:
        """Write each member's slice back into its single-run instance (networks; with
        ``optimisers`` their Adam states too), so its save / behaviors / checkpoints are its own."""
        with torch.no_grad():
            for k, m in enumerate(self.members):
                for name, ens in self.nets.items():
                    m.nets[name].load_state_dict(ens.member_state(k))
                if optimisers:
                    for name, opt in self.opts.items():
                        opt.export_state(k, m.opts[name])

    # ----------------------------------------------------------------- resumable state
    def identity(self) -> str:
        """What a population state must have been written by: its members' seeds and configs."""
        return json.dumps([{"seed": s, "config": m.config()} for s, m in zip(self.seeds, self.members)],
                          sort_keys=True, default=str)

    def _save_state(self, iteration: int) -> None:
        """The population's state (one atomic file), then each member's single-run state in its
        own checkpoint folder (a member can then be resumed on its own, as an ordinary run)."""
        state = {
            "iteration": iteration, "members": self.identity(), "device": str(self.device),
            "nets": {k: v.state_dict() for k, v in self.nets.items()},
            "opts": {k: v.state_dict() for k, v in self.opts.items()},
            "generators": self.rng.get_state(),
            "traces": [json.dumps(m.trace.to_json()) for m in self.members],
        }
        buf = io.BytesIO()
        torch.save(state, buf)
        atomic_write_bytes(self.state_path, buf.getvalue())
        if self.device.type == "cpu":  # a single run's generator state is a CPU generator's
            self.export(optimisers=True)
            for k, m in enumerate(self.members):
                if m.ctx.checkpoint_dir is not None:
                    m._save_state(iteration, self.rng.gens[k])

    def _same_members(self, saved: str) -> bool:
        """Whether a saved population's identity is this one's: the same seeds, and configs equal up
        to options added since (``persistence.same_config``)."""
        if saved == self.identity():
            return True
        try:
            entries = json.loads(saved)
        except ValueError:
            return False
        return (isinstance(entries, list) and len(entries) == len(self.members)
                and all(isinstance(e, dict) and e.get("seed") == s and same_config(e.get("config"), m.config(), m.legacy_config)
                        for e, s, m in zip(entries, self.seeds, self.members)))

    def _resume(self) -> int | None:
        """Continue from the population's state, else from its members' single-run states when
        all are at one iteration; None: start from scratch."""
        if self.state_path is not None and Path(self.state_path).exists():
            try:
                state = torch.load(self.state_path, weights_only=True, map_location="cpu")
                mine = self._same_members(state["members"])
                saved_on = state.get("device", "cpu")  # states written before the device was kept were CPU's
            except Exception as exc:
                raise ResumeError(f"{self.state_path} cannot be resumed: it is not a readable population state "
                                  f"({type(exc).__name__}: {exc}); remove it to start from scratch") from exc
            if mine and torch.device(saved_on).type != self.device.type:
                # its random streams are the other device's generators: it cannot continue here
                raise PopulationError(f"{self.state_path} was saved by this population training on {saved_on}; "
                                      f"resume it with --device {saved_on}, or remove it to start over on "
                                      f"{self.device}")
            if mine:
                try:
                    for k, net in self.nets.items():
                        net.load_state_dict(state["nets"][k])
                    for k, opt in self.opts.items():
                        opt.load_state_dict(state["opts"][k])
                    self.rng.set_state(state["generators"])
                    for m, trace in zip(self.members, state["traces"], strict=True):
                        m.trace = type(m.trace).from_json(json.loads(trace))
                    return int(state["iteration"])
                except Exception as exc:
                    raise ResumeError(f"{self.state_path} cannot be resumed: its contents do not fit this population "
                                      f"({type(exc).__name__}: {exc}); remove it to start from scratch") from exc
        if self.device.type != "cpu" or any(m.ctx.checkpoint_dir is None for m in self.members):
            return None
        starts = []
        for k, m in enumerate(self.members):
            try:
                starts.append(m._resume(self.rng.gens[k]))
            except ResumeError:
                starts.append(None)
        if starts[0] is None or any(s != starts[0] for s in starts):
            if any(s is not None for s in starts):
                self._restart_members()
            return None
        self._stack_members()  # the members' resumed networks and Adam states
        return starts[0]

    def _restart_members(self) -> None:
        """Members resumed to different points cannot be batched: rebuild all from their seeds."""
        self.rng = MemberRandom(self.seeds, self.device)
        for m, seed in zip(self.members, self.seeds):
            m.trace = type(m.trace)()
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                m._build(self._task)
        self._stack_members()
