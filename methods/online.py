"""The shared online-imitation loop: PPO plus two hooks (paper Algorithm 2).

One iteration::

    rollout   z^π ~ N(0, I) per env copy; one episode per copy with π(·|·, z^π)     (line 3)
    infer     z^ξ per demonstration from the decoder (product of Gaussians)         (line 3)
    hook 1    update_discriminator(batch)                                          (lines 4–5)
    hook 2    update_decoder(batch)                                                (lines 6–7)
    rewards   r = softplus(D_logit(s, a[, z^π])) + (1 − λ_I) · clip(log q(z^π|s,a)) (line 8)
    update    GAE, then PPO or PPOBC on (s, z^π)                                   (line 8)

A method subclasses ``OnlineImitation`` and supplies ``build_models`` and the two hooks; the loop
and the Method API live here once, the files in ``persistence`` and the diagnostics / progress in
``reporting``. The hooks get everything an iteration trains on in its ``PolicyBatch`` (samples,
demos, the run's generator): no training state is left on the method for later readers.

Why (1 − λ_I): the paper's tables list λ_I = 0.7 … 0.99, but in the authors' code the decoder
reward's weight is 1 − c with c that number (docs/gsd-fidelity.md); ``lambda_i`` here is the table's number.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
import torch
from torch import nn

from gsd_bench.api import Behaviors, Budget, RunContext, Task, curve_iterations
from gsd_bench.methods import configs
from gsd_bench.methods.blocks import (OBS_NORM_MODES, DemoTensors, adam, demo_tensors, mlp, normalise, obs_clip,
                                      observation_normaliser)
from gsd_bench.methods.decoder import GaussianDecoder, decoder_step, gaussian_log_prob, infer_demo_latents
from gsd_bench.methods.discriminators import imitation_reward
from gsd_bench.methods.ppo import (GaussianPolicy, PPOConfig, Rollout, bc_warmstart, bc_weight, collect_rollout,
                                   gae, make_optimizer, ppo_update, rl_weight)
from gsd_bench.methods.persistence import (TRAIN_STATE, load_net_tensors, net_tensors, read_model, read_train_state,
                                           write_model, write_train_state)
from gsd_bench.methods.reporting import DIAGNOSTICS_FILE, Reporter, Trace
from gsd_bench.types import Trajectory


@dataclass(frozen=True, kw_only=True)
class OnlineConfig(PPOConfig):
    """Hyperparameters shared by the InfoGAIL family (paper Tables 1–2)."""

    lambda_i: float = 0.9
    """The tables' λ_I ∈ [0, 1]; the decoder reward's weight is 1 − λ_I (docs/gsd-fidelity.md)."""
    latent_dim: int = 2
    """Dimension of the latent z (prior N(0, I))."""
    disc_lr: float = 1e-3
    """Adam learning rate of the discriminator (f, g, b for ConDist)."""
    disc_steps: int = 5
    """Discriminator gradient steps per iteration."""
    disc_batch: int = 256
    """Expert (and policy) samples per discriminator step."""
    gp_weight: float = 0.1
    """Two-sided gradient-penalty weight of the discriminator."""
    dec_hidden: tuple[int, ...] = (100, 256)
    """Hidden widths of the decoder q (ReLU)."""
    dec_lr: float = 1e-3
    """Adam learning rate of the decoder (Table 2)."""
    dec_steps: int = 5
    """Decoder gradient steps per iteration."""
    dec_batch: int = 256
    """Policy samples per decoder step."""
    dec_grad_clip: float | None = None
    """Decoder gradient-norm clip; None = ∞ (Table 2)."""
    dec_reward_low: float | None = None
    """Lower clip of log q in the reward; None = −∞ (Table 2 "Dec. rewards clip")."""
    dec_reward_high: float | None = None
    """Upper clip of log q in the reward; None = +∞."""
    obs_norm: bool = False
    """Standardise observations with the demos' statistics (Table 2 "Observation norm.")."""
    obs_norm_mode: str = "floor"
    """``floor``: (s − mean) / std, a std below 1e-3 left at 1; ``authors``: (s − mean) / √(var + 0.1)
    clipped to ±10, as the authors' code."""
    dec_weight_decay: float = 0.0
    """Decoupled weight decay on the decoder (the authors' only weight-decay knob, ``wd_p``)."""
    checkpoint_every: int = 10
    """Iterations between resumable training checkpoints (when a checkpoint folder is given)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.obs_norm_mode not in OBS_NORM_MODES:
            raise ValueError(f"obs_norm_mode must be one of {', '.join(OBS_NORM_MODES)}, got {self.obs_norm_mode!r}")
        if not 0.0 <= self.lambda_i <= 1.0:
            raise ValueError(f"lambda_i must be in [0, 1], got {self.lambda_i}")
        for name in ("latent_dim", "disc_steps", "dec_steps", "ppo_epochs", "minibatch_size", "disc_batch",
                     "dec_batch", "update_interval", "checkpoint_every"):
            if getattr(self, name) < (0 if name.endswith("steps") else 1):
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class PolicyBatch:
    """One iteration's policy samples, flat over (T, N) in time-major order (M = T · N rows).

    sa:           (M, obs_dim + act_dim) s ⊕ a (normalised s, applied a)
    z:            (M, latent_dim) z^π of the episode
    x:            (M, obs_dim + latent_dim) policy inputs s ⊕ z
    raw:          (M, act_dim) the sampled (unclipped) actions
    next_obs:     (M, obs_dim) s'
    demo_latents: (num_demos, latent_dim) z^ξ inferred before this iteration's updates
    progress:     fraction of the budget spent before this iteration
    demo:         the (normalised) demonstrations the discriminator and PPOBC train on
    gen:          the run's random stream (every minibatch is drawn from it)
    """

    sa: torch.Tensor
    z: torch.Tensor
    x: torch.Tensor
    raw: torch.Tensor
    next_obs: torch.Tensor
    demo_latents: torch.Tensor
    progress: float
    demo: DemoTensors | None = None
    gen: torch.Generator | None = None


class LatentPolicyBehaviors:
    """n behaviours, one fixed latent each, acting greedily (the policy's mean)."""

    def __init__(self, policy: GaussianPolicy, z: np.ndarray, shift: torch.Tensor, scale: torch.Tensor,
                 clip: float | None = None) -> None:
        self.policy, self.shift, self.scale, self.clip = policy, shift, scale, clip
        self.z = torch.as_tensor(np.asarray(z, dtype=np.float32))

    def reset(self) -> None:
        """The latent stays fixed across episodes; the policy is memoryless."""

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        s = normalise(torch.as_tensor(np.asarray(obs, dtype=np.float32)), self.shift, self.scale, self.clip)
        return self.policy.mean(torch.cat([s, self.z], dim=-1)).numpy()


class OnlineImitation:
    """Base of IG, IG+Lipz, IG+Con, IG+ConDist, IG+ConDist+Lipz and GSD."""

    Config: ClassVar[type[OnlineConfig]] = OnlineConfig
    method_id: ClassVar[str] = "online"
    conditioned: ClassVar[bool] = False
    """Whether the discriminator sees z (its input is s⊕a⊕z instead of s⊕a)."""
    legacy_config: ClassVar[dict[str, Any]] = {
        "bc_mixing": "additive", "bc_warmstart_latent": "demo", "obs_norm_mode": "floor", "dec_weight_decay": 0.0,
        "constraint_form": "norm", "lambda_max": None, "lambda_update": "slack",
        "violation_target": 0.1, "bc_warmstart_loss": "mse",
    }
    """Options added after the first records, at the values every earlier run used (the GSD
    constraint's included: a key a method's config lacks is ignored)."""
    iteration_hook: ClassVar[Callable[["OnlineImitation", int], None] | None] = None
    """Instrumentation seam called after every iteration (tests inject interruptions here)."""

    def __init__(self) -> None:
        self._overrides: dict[str, Any] = {}
        self.cfg: OnlineConfig = self.Config()
        self.preset: str | None = None
        self.ctx = RunContext(progress=False)
        self.env_steps_used = 0
        self.nets: dict[str, nn.Module] = {}
        self.opts: dict[str, torch.optim.Optimizer] = {}
        self.trace = Trace()

    # ----------------------------------------------------------------- hooks (Algorithm 2)
    def build_models(self, sa_dim: int) -> None:
        """Create ``self.disc`` and ``self.decoder`` (and their optimisers) with ``self.register``."""
        raise NotImplementedError

    def update_discriminator(self, batch: PolicyBatch) -> dict[str, float]:
        """Algorithm 2 lines 4–5."""
        raise NotImplementedError

    def update_decoder(self, batch: PolicyBatch) -> dict[str, float]:
        """Algorithm 2 lines 6–7 without a constraint: maximise E_π[log q(z^π | s, a)]."""
        cfg, metrics = self.cfg, {}
        for _ in range(cfg.dec_steps):
            metrics = decoder_step(self.nets["decoder"], self.opts["decoder"], batch.sa, batch.z,
                                   batch=cfg.dec_batch, gen=batch.gen, grad_clip=cfg.dec_grad_clip)
        return metrics

    def lipschitz_scale(self) -> float | None:
        """λ_C for a spectral-normalised decoder (the Lipz variants); None: unconstrained."""
        return None

    # ----------------------------------------------------------------- shared pieces
    def register(self, name: str, module: nn.Module, lr: float | None = None,
                 weight_decay: float = 0.0) -> nn.Module:
        """Keep ``module`` (and an Adam optimiser over it when ``lr`` is given) for saving."""
        self.nets[name] = module
        if lr is not None:
            self.opts[name] = adam(module.parameters(), lr=lr, weight_decay=weight_decay)
        return module

    def make_decoder(self, sa_dim: int) -> GaussianDecoder:
        cfg = self.cfg
        dec = GaussianDecoder(sa_dim, cfg.latent_dim, cfg.dec_hidden, lipschitz_scale=self.lipschitz_scale())
        return self.register("decoder", dec, cfg.dec_lr, cfg.dec_weight_decay)

    def disc_input(self, sa: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return torch.cat([sa, z], dim=-1) if self.conditioned else sa

    @torch.no_grad()
    def rewards(self, batch: PolicyBatch) -> tuple[torch.Tensor, dict[str, float]]:
        """Algorithm 2 line 8: softplus(D_logit) + (1 − λ_I) · clip(log q(z^π | s, a)), flat (M,),
        and the batch's reward statistics. ``charts/log_q_gain`` is E[log q(z|s,a) − log p(z)]
        before clipping: the variational lower bound on I(z; s, a) in nats (0 = a decoder that
        learned nothing beyond the prior)."""
        imitation = imitation_reward(self.nets["disc"](self.disc_input(batch.sa, batch.z)))
        raw_log_q = self.nets["decoder"].log_prob(batch.z, batch.sa)
        log_q = raw_log_q
        if self.cfg.dec_reward_low is not None or self.cfg.dec_reward_high is not None:
            log_q = torch.clamp(log_q, min=self.cfg.dec_reward_low, max=self.cfg.dec_reward_high)
        log_prior = gaussian_log_prob(batch.z, torch.zeros_like(batch.z), torch.zeros_like(batch.z))
        stats = {"charts/reward_imitation": float(imitation.mean()), "charts/log_q": float(log_q.mean()),
                 "charts/log_q_gain": float((raw_log_q - log_prior).mean())}
        return imitation + (1.0 - self.cfg.lambda_i) * log_q, stats

    # ----------------------------------------------------------------- Method API
    def set_overrides(self, overrides: dict[str, str]) -> None:
        typed = configs.typed_values(self.Config, dict(overrides), where=f"--set for {self.method_id}")
        self.Config(**{**self._overrides, **typed})  # validate now, not at fit time
        self._overrides.update(typed)
        self.cfg = self.Config(**self._overrides)

    def config(self) -> dict:
        return self._describe(self.preset, self.cfg)

    def _describe(self, preset: str | None, cfg: OnlineConfig) -> dict:
        return {"method": self.method_id, "preset": preset, **dataclasses.asdict(cfg)}

    def _resolve(self, domain_id: str, split: str) -> tuple[str, OnlineConfig]:
        """(preset name, config) for this domain and split: the preset under the ``--set`` overrides."""
        name, preset = configs.preset_values(self.Config, self.method_id, domain_id, split)
        return name, self.Config(**{**preset, **self._overrides})

    def planned_config(self, domain_id: str, split: str) -> dict:
        """The ``config()`` that ``fit`` on this domain and split will report (sweeps compare it
        with finished records' to find records made with since-changed presets)."""
        return self._describe(*self._resolve(domain_id, split))

    def set_context(self, ctx: RunContext) -> None:
        self.ctx = ctx

    @property
    def latent_dim(self) -> int:
        """The latent's dimension, from the config (``--set latent_dim=3`` included)."""
        return self.cfg.latent_dim

    def population_twin(self) -> type | None:
        """The class that trains several runs of this method as one batched population
        (``methods/population``), or None: sweeps then run it as single runs. Exact class only —
        a subclass that changes the maths has no twin until it names one."""
        from gsd_bench.methods.population.methods import POPULATION_CLASSES

        return POPULATION_CLASSES.get(type(self))

    def diagnostics(self) -> dict[str, float]:
        """What the record shows of training's inner state: the decoder's log q and its gain over
        the prior (nats), and for GSD λ at the end, its maximum and the constraint-violation rate."""
        return self.trace.summary()

    def fit(self, task: Task, demos: Sequence[Trajectory], *, budget: Budget, seed: int) -> None:
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # the learner is small; the simulator gets the cores (README "Speed")
        try:
            self._fit(task, demos, budget, seed)
        finally:
            torch.set_num_threads(threads)

    def behaviors(self, n: int, *, seed: int) -> Behaviors:
        z = np.random.default_rng(seed).standard_normal((n, self.cfg.latent_dim))
        return self.behaviors_for_latents(z)

    def behaviors_for_latents(self, z: np.ndarray) -> Behaviors:
        if "policy" not in self.nets:
            raise RuntimeError(f"{self.method_id}: call fit() or load() before behaviors()")
        z = np.asarray(z, dtype=np.float32)
        if z.ndim != 2 or z.shape[1] != self.cfg.latent_dim:
            raise ValueError(f"latents must have shape (n, {self.cfg.latent_dim}), got {z.shape}")
        clip = obs_clip(self.cfg.obs_norm_mode) if self.cfg.obs_norm else None
        return LatentPolicyBehaviors(self.nets["policy"], z, self.shift, self.scale, clip)

    def demo_latents(self, demos: Sequence[Trajectory]) -> np.ndarray:
        """z^ξ of each demo under the decoder as it is, (len(demos), latent_dim); in eval mode, so a
        spectrally normed decoder's power iteration does not advance (training is unchanged)."""
        clip = obs_clip(self.cfg.obs_norm_mode) if self.cfg.obs_norm else None
        demo = demo_tensors(demos, self.shift.numpy(), self.scale.numpy(), clip)
        decoder = self.nets["decoder"]
        was_training = decoder.training
        decoder.eval()
        try:
            with torch.no_grad():
                return infer_demo_latents(decoder, demo).numpy().astype(np.float64)
        finally:
            decoder.train(was_training)

    def save(self, directory: Path) -> None:
        tensors = {**net_tensors(self.nets), "obs_shift": self.shift, "obs_scale": self.scale}
        write_model(directory, tensors, self.config(), {DIAGNOSTICS_FILE: self.trace.to_json()})

    def load(self, directory: Path, task: Task) -> None:
        saved, tensors = read_model(directory)
        self.preset = saved.pop("preset", None)
        saved.pop("method", None)
        self.cfg = self.Config(**configs.typed_values(self.Config, saved, where=f"{Path(directory) / 'config.json'}"))
        self._build(task)
        load_net_tensors(self.nets, tensors)
        self.shift, self.scale = tensors["obs_shift"], tensors["obs_scale"]
        diag = Path(directory) / DIAGNOSTICS_FILE
        self.trace = Trace.from_json(json.loads(diag.read_text())) if diag.exists() else Trace()

    # ----------------------------------------------------------------- training
    def _build(self, task: Task) -> None:
        cfg = self.cfg
        self.nets, self.opts = {}, {}
        self.low = torch.as_tensor(task.action_low, dtype=torch.float32)
        self.high = torch.as_tensor(task.action_high, dtype=torch.float32)
        inp = task.obs_dim + cfg.latent_dim
        policy = GaussianPolicy(inp, task.act_dim, cfg.hidden, task.action_low, task.action_high, cfg.init_log_std)
        value = mlp(inp, cfg.hidden, 1, "tanh")
        self.register("policy", policy)
        self.register("value", value)
        self.opts["ppo"] = make_optimizer(policy, value, cfg)
        self.build_models(task.obs_dim + task.act_dim)

    def _fit(self, task: Task, demos: Sequence[Trajectory], budget: Budget, seed: int) -> None:
        self.preset, self.cfg = self._resolve(task.domain_id, task.split)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self._build(task)
        shift, scale = observation_normaliser(demos, self.cfg.obs_norm, self.cfg.obs_norm_mode)
        self.shift, self.scale = torch.as_tensor(shift), torch.as_tensor(scale)
        clip = obs_clip(self.cfg.obs_norm_mode) if self.cfg.obs_norm else None
        demo = demo_tensors(demos, shift, scale, clip)
        horizon = task.horizon
        num_envs = max(1, self.cfg.update_interval // horizon)
        if budget.env_steps < num_envs * horizon:
            num_envs = max(1, budget.env_steps // horizon)
        iterations = max(1, budget.env_steps // (num_envs * horizon))
        gen = torch.Generator().manual_seed(seed)
        self.trace = Trace()
        start = self._resume(gen) if self.ctx.resume else None
        if start is None:
            start = 0
            self._warm_start(demo, gen)
        env = task.make_env(num_envs, seed)
        buf = Rollout.empty(horizon, num_envs, task.obs_dim, task.act_dim, self.cfg.latent_dim)
        reporter = Reporter(self.ctx, total=iterations * num_envs * horizon, start=start * num_envs * horizon)
        curve_at = curve_iterations(iterations, self.ctx.curve_points) if self.ctx.curve is not None else ()
        try:
            for it in range(start, iterations):
                t0 = time.perf_counter()
                env_seed = int(np.random.SeedSequence([seed, it]).generate_state(1)[0])
                metrics = self._iteration(env, buf, demo, gen, env_seed, progress=it / iterations)
                metrics["charts/env_steps_per_s"] = num_envs * horizon / (time.perf_counter() - t0)
                self.trace.add(metrics)
                reporter.update((it + 1) * num_envs * horizon, metrics)
                if it + 1 in curve_at:  # before the checkpoint: a run killed between the two re-scores the point
                    self.env_steps_used = (it + 1) * num_envs * horizon
                    self.ctx.curve(self.env_steps_used)
                if self.ctx.checkpoint_dir is not None and ((it + 1) % self.cfg.checkpoint_every == 0
                                                            or it + 1 == iterations):
                    self._save_state(it + 1, gen)
                if type(self).iteration_hook is not None:
                    type(self).iteration_hook(self, it + 1)
        finally:
            reporter.close()
        self.env_steps_used = iterations * num_envs * horizon

    def _warm_start(self, demo: DemoTensors, gen: torch.Generator) -> None:
        """BC warm start on demo (s, z) with prior latents (one per demonstration, or one per
        transition): the decoder is untrained, so inferred latents would carry no information yet."""
        cfg = self.cfg
        if cfg.bc_warmstart_steps <= 0:
            return
        if cfg.bc_warmstart_latent == "transition":
            z = torch.randn(len(demo.obs), cfg.latent_dim, generator=gen)
        else:
            z = torch.randn(demo.num_demos, cfg.latent_dim, generator=gen)[demo.demo]
        x = torch.cat([demo.obs, z], dim=-1)
        self.bc_warmstart_mse = bc_warmstart(self.nets["policy"], x, demo.acts, steps=cfg.bc_warmstart_steps,
                                             lr=cfg.bc_warmstart_lr, minibatch=cfg.minibatch_size, gen=gen,
                                             loss=cfg.bc_warmstart_loss)

    def _iteration(self, env, buf: Rollout, demo: DemoTensors, gen: torch.Generator, env_seed: int,
                   progress: float) -> dict[str, float]:
        cfg = self.cfg
        policy, value = self.nets["policy"], self.nets["value"]
        # --- rollout (line 3): z^π ~ N(0, I), one episode per copy
        buf.z.copy_(torch.randn(buf.num_envs, cfg.latent_dim, generator=gen))
        collect_rollout(env, policy, buf, seed=env_seed, shift=self.shift, scale=self.scale,
                        low=self.low, high=self.high, gen=gen,
                        clip=obs_clip(cfg.obs_norm_mode) if cfg.obs_norm else None)
        batch = self._policy_batch(buf, demo, gen, progress)
        # --- the two hooks (lines 4–7)
        metrics = self.update_discriminator(batch)
        metrics |= self.update_decoder(batch)
        # --- rewards from the updated D and q, then GAE (horizon end = terminal, see ppo.py)
        T, N = buf.horizon, buf.num_envs
        rewards, reward_stats = self.rewards(batch)
        rewards = rewards.reshape(T, N)
        with torch.no_grad():
            values = value(batch.x).reshape(T, N)
        adv, ret = gae(rewards, values, cfg.gamma, cfg.gae_lambda)
        # --- policy update: PPO, plus the BC term on (s, z^ξ, a) for PPOBC
        w = bc_weight(cfg, progress)
        bc = None
        if w > 0:
            bc = (torch.cat([demo.obs, batch.demo_latents[demo.demo]], dim=-1), demo.acts, w)
        metrics |= ppo_update(policy, value, self.opts["ppo"], x=batch.x, raw=batch.raw, advantages=adv.reshape(-1),
                              returns=ret.reshape(-1), cfg=cfg, gen=gen, bc=bc, rl_weight=rl_weight(cfg, progress))
        metrics |= reward_stats
        metrics["charts/bc_weight"] = w
        return metrics

    def _policy_batch(self, buf: Rollout, demo: DemoTensors, gen: torch.Generator, progress: float) -> PolicyBatch:
        T, N = buf.horizon, buf.num_envs
        sa = torch.cat([buf.obs[:-1], buf.acts], dim=-1).reshape(T * N, -1)
        z = buf.z.expand(T, -1, -1).reshape(T * N, -1)
        return PolicyBatch(
            sa=sa, z=z, x=buf.policy_inputs().reshape(T * N, -1), raw=buf.raw.reshape(T * N, -1),
            next_obs=buf.obs[1:].reshape(T * N, -1), demo_latents=infer_demo_latents(self.nets["decoder"], demo),
            progress=progress, demo=demo, gen=gen,
        )

    # ----------------------------------------------------------------- resumable state
    def _state_path(self) -> Path:
        return Path(self.ctx.checkpoint_dir) / TRAIN_STATE

    def _save_state(self, iteration: int, gen: torch.Generator) -> None:
        write_train_state(self._state_path(), iteration=iteration, config=self.config(), nets=self.nets,
                          opts=self.opts, gen=gen, trace=self.trace.to_json())

    def _resume(self, gen: torch.Generator) -> int | None:
        """Load the latest training state; returns the iteration to continue from (None: none)."""
        if self.ctx.checkpoint_dir is None:
            return None
        loaded = read_train_state(self._state_path(), config=self.config(), nets=self.nets, opts=self.opts, gen=gen,
                                  legacy=self.legacy_config)
        if loaded is None:
            return None
        iteration, trace = loaded
        if trace is not None:
            self.trace = Trace.from_json(trace)
        return iteration
