"""Dec-DRQN and Dec-HDRQN: independent recurrent Q-learners with hysteresis and CERTs (docs/SPEC.md §3.1–3.2).

Each agent has its own recurrent Q-network (parameters stacked along the agent dimension, one batched call for all
agents), its own slice of a concurrent experience replay buffer, and learns from its own observations, actions and
the team reward only. Per collected frame it makes ``updates_per_frame`` gradient steps (Adam) on minibatches of
``batch_size`` traces of length ``trace_length`` sampled concurrently, with the hysteretic double-DQN loss; the
target network is hard-updated every ``target_update_every`` updates. ε decays linearly; β may follow a linear
schedule from ``beta`` to ``beta_end``. ``algo=dec_drqn`` is the same learner with β = 1.

Seed-batched (``seeds`` = S > 1, optionally ``algo.vary``): one instance trains K independent runs —
their networks are the row blocks of one stacked parameter (K·n agent rows), their buffers the column blocks of
one CERT buffer, their episodes the K blocks of one batched environment — while each keeps its own generators
(network initialisation, exploration, CERT sampling), warm-up, update credit, Adam state, target-update schedule,
ε and β (``algorithms/recurrent/per_run.py``). Run k therefore computes exactly what a run of its own with
its seed computes; every tensor operation of acting and learning serves all K.

:class:`DecHDRQN` holds the runs' networks and acting (``stacked_q.py``: :class:`StackedRecurrentQ`), their learning
(:class:`CertTraining`, which the recurrent task-level learners of ``task_learners.py`` hold too) and their
update credit (``per_run.py``: :class:`UpdateCredit`, per run).

The policy carries its recurrent state in the TensorDict (``("agents", "rnn_h")``, ``("agents", "rnn_c")`` at the
root, kept across steps by TorchRL's step_mdp) and zeroes it where ``is_init`` marks an episode start.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from algorithms.base import Algorithm, BatchedRun
from algorithms.exploration import linear_schedule
from algorithms.recurrent.cert import CERTBuffer
from algorithms.recurrent.hysteretic_loss import HystereticDQNLoss
from algorithms.recurrent.network import BACKWARDS
from algorithms.recurrent.per_run import PerRunAdam, PerRunHardUpdate, UpdateCredit, clip_per_run
from algorithms.recurrent.stacked_q import StackedRecurrentQ
from algorithms.recurrent.teacher_store import STORE, record_stores
from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import GROUP, EnvInfo

VARIABLE = ("beta", "beta_end", "beta_frames", "epsilon_start", "epsilon_end", "epsilon_frames", "concurrent", "lr")
"""Options that may differ between the runs of one seed-batched job (everything else fixes shapes or the
update schedule of the shared tensors)."""


@dataclass
class DecHDRQNConfig:
    """Dec-HDRQN (β < 1) or Dec-DRQN (β = 1) with CERTs."""

    name: str = param("dec_hdrqn", "algorithm name")
    num_envs: int = param(32, "episodes stepped in parallel (B)", ge=1)
    lr: float = param(1e-3, "Adam learning rate", gt=0.0)
    beta: float = param(0.4, "hysteresis β for negative TD errors (1 = Dec-DRQN)", gt=0.0, le=1.0)
    beta_end: float | None = param(None, "if set, β moves linearly from beta to beta_end over beta_frames",
                                   gt=0.0, le=1.0)
    beta_frames: int = param(100_000, "frames of the β schedule", ge=0)
    epsilon_start: float = prob(1.0, "initial exploration rate")
    epsilon_end: float = prob(0.1, "final exploration rate")
    epsilon_frames: int = param(20_000, "frames over which ε decays linearly", ge=0)
    trace_length: int = param(4, "τ: steps per sampled trace", ge=1)
    burn_in: int = param(0, "steps of stored-state burn-in before each trace (0: zero start, as the thesis)", ge=0)
    batch_size: int = param(32, "traces per minibatch", ge=1)
    buffer_episodes: int = param(2_000, "CERT capacity in episodes (FIFO)", ge=1)
    warmup_episodes: int = param(32, "finished episodes before learning starts", ge=1)
    updates_per_frame: float = param(0.25, "gradient updates per collected frame", gt=0.0)
    target_update_every: int = param(200, "updates between hard target-network updates", ge=1)
    grad_clip: float = param(10.0, "gradient-norm clip (0 = none)", ge=0.0)
    share_params: bool = param(False, "one parameter set for all agents (off: each agent its own)")
    concurrent: bool = param(True, "CERT concurrent sampling (off: each agent samples independently)")
    backward: str = param("written", "gradients of the network and loss: written (written-out backward passes, "
                                     "fast on CPU) or autograd (plain autograd: edit the network here)",
                          choices=BACKWARDS)
    teacher_store_episodes: int = param(0, "after training, record this many episodes of the policy as a "
                                           "distillation teacher store (teacher_store.pt: observations and "
                                           "Q-vectors, algo=distill); 0: none", ge=0)
    store_epsilon: float = prob(0.1, "exploration rate of the episodes recorded in the teacher store")
    vary: dict[str, list[Any]] | None = param(None, "seed-batched arms, e.g. {beta:[0.2,1.0]}: option -> values "
                                                    "(beta, beta_end, beta_frames, epsilon_start, epsilon_end, "
                                                    "epsilon_frames, concurrent, lr); the job trains every "
                                                    "combination for each of its seeds")

    def check(self, prefix: str) -> None:
        for key, values in (self.vary or {}).items():
            if key not in VARIABLE:
                raise ConfigError(f"{prefix}.vary.{key}: only {', '.join(VARIABLE)} may differ between the runs "
                                  f"of one job; runs that differ in {key} must be separate jobs.")
            if not isinstance(values, list) or not values:
                raise ConfigError(f"{prefix}.vary.{key} must be a non-empty list of values (got {values!r}).")
            kind = type(getattr(DecHDRQNConfig(), key) if key != "beta_end" else 1.0)
            for i, v in enumerate(values):
                if kind is float and isinstance(v, int) and not isinstance(v, bool):
                    values[i] = v = float(v)
                if type(v) is not kind:
                    raise ConfigError(f"{prefix}.vary.{key} holds {v!r}, which is not of type {kind.__name__}.")
                try:
                    check_ranges(dataclasses.replace(self, vary=None, **{key: v}), prefix)
                except (ConfigError, TypeError) as err:
                    raise ConfigError(f"{prefix}.vary.{key}: {err}") from None
        if self.buffer_episodes < max(self.batch_size, self.num_envs + 1):
            raise ConfigError(
                f"{prefix}.buffer_episodes ({self.buffer_episodes}) must hold at least one minibatch "
                f"({prefix}.batch_size={self.batch_size}) and the {self.num_envs} episodes in progress plus one."
            )


@dataclass
class DecDRQNConfig(DecHDRQNConfig):
    name: str = param("dec_drqn", "algorithm name")
    beta: float = param(1.0, "β = 1: no hysteresis", gt=0.0, le=1.0)


class CertTraining:
    """Dec-HDRQN's learning on a :class:`~algorithms.recurrent.stacked_q.StackedRecurrentQ` (docs/SPEC.md
    §3.1–3.2): the runs' CERT buffers (one buffer, a column block per run), the hysteretic double-DQN loss and
    per-run Adam, gradient clipping and target updates (``per_run.py``). ``configs`` are the runs' own configs (the
    options of ``VARIABLE`` may differ); ``config`` fixes everything else."""

    def __init__(self, core: StackedRecurrentQ, config: DecHDRQNConfig, configs: list[DecHDRQNConfig]):
        info, K, device = core.info, core.K, core.device
        self.core, self.config, self.configs = core, config, configs
        self.loss = HystereticDQNLoss(core.net, info.gamma, 1.0, core.valid.repeat(K, 1), config.backward,
                                      runs=K).to(device)
        self.optimizer = PerRunAdam(core.net.flat, K, [c.lr for c in configs])
        self.target_updater = PerRunHardUpdate(core.net.flat, self.loss.target_value_network_params.get("flat"), K,
                                               config.target_update_every)
        self.buffer = CERTBuffer(config.buffer_episodes, info.horizon, core.n, info.obs_dim, streams=config.num_envs,
                                 seed=[r.seed for r in core.runs], concurrent=[c.concurrent for c in configs],
                                 device=device, state_size=core.hidden if config.burn_in else 0)
        self.updates = [0] * K

    def store(self, td: TensorDictBase) -> None:
        """Add one step's transitions of every run's episodes [K·B] to the CERT buffers."""
        nxt = td.get("next")
        self.buffer.add(
            td.get((GROUP, "observation")), td.get((GROUP, "action")), nxt.get((GROUP, "reward")).squeeze(-1),
            nxt.get((GROUP, "observation")), nxt.get((GROUP, "terminated")).squeeze(-1), nxt.get("done").view(-1),
            torch.cat([td.get((GROUP, "rnn_h")), td.get((GROUP, "rnn_c"))], -1) if self.config.burn_in else None,
        )

    def ready(self) -> list[bool]:
        """Per run: enough finished episodes to learn from (``warmup_episodes``)."""
        return [f >= c.warmup_episodes for f, c in zip(self.buffer.finished(), self.configs, strict=True)]

    def update(self, active: list[bool], betas: list[float]) -> torch.Tensor:
        """One gradient step of the ``active`` runs (β per run) on concurrent minibatches of traces; returns [3, K]
        (loss, |δ|, Q taken) per run (float64 on the CPU)."""
        c, K, device = self.config, self.core.K, self.core.device
        sample = self.buffer.sample(c.batch_size, c.trace_length, c.burn_in, active=active)
        keys = ("obs", "action", "reward", "terminated", "mask") + (
            ("burn_obs", "burn_state", "burn_reset") if c.burn_in else ())
        batch = TensorDict({k: sample[k] for k in keys}, batch_size=[c.batch_size])
        self.loss.beta = torch.tensor(betas, device=device).repeat_interleave(self.core.n)
        out = self.loss(batch)
        flat = self.core.net.flat
        flat.grad = None
        out["loss"].backward()
        if c.grad_clip > 0:
            clip_per_run(flat.grad, K, c.grad_clip)
        self.optimizer.step(torch.tensor(active))  # the optimiser's step counts live on the CPU
        self.target_updater.step(active)
        self.updates = [u + int(on) for u, on in zip(self.updates, active, strict=True)]
        return torch.stack([out["loss_value"], out["td_error"], out["q"]]).double().cpu()

    def restart_episodes(self) -> None:
        self.buffer.abandon_in_flight()

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "optimizer": self.optimizer.state_dict(),
                "buffer": self.buffer.state_dict(), "updates": list(self.updates),
                "target_counter": list(self.target_updater.counter)}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates = [int(u) for u in state["updates"]]
        self.target_updater.counter = [int(x) for x in state["target_counter"]]
        if len(self.updates) != self.core.K:
            raise ValueError(f"the checkpoint holds {len(self.updates)} runs, this job {self.core.K}")


class DecHDRQN(Algorithm):
    """Acting by a :class:`~algorithms.recurrent.stacked_q.StackedRecurrentQ` (``core``), learning by a
    :class:`CertTraining` (``training``), ``updates_per_frame`` updates per frame owed per run."""

    name = "dec_hdrqn"
    Config = DecHDRQNConfig
    metric_keys = ("loss", "td_error", "q", "updates", "epsilon", "beta")
    batches_runs = True

    @classmethod
    def runs_of(cls, config: DecHDRQNConfig, seed: int, seeds: int) -> list[BatchedRun]:
        vary = config.vary or {}
        arms = [dict(zip(vary, values, strict=True)) for values in itertools.product(*vary.values())]
        if (seeds > 1 or len(arms) > 1) and config.share_params:
            raise ConfigError("algo.share_params=true trains one network per team and cannot be seed-batched; "
                              "run the seeds as a sweep (-m seed=...) with seeds=1 and no algo.vary.")
        if seeds == 1 and len(arms) == 1:  # one run: an ordinary run directory
            return [BatchedRun("", seed, dataclasses.replace(config, vary=None, **arms[0]), arms[0])]
        runs = []
        for values in arms:
            for s in range(seed, seed + seeds):
                label = ",".join([*(f"{k}={v}" for k, v in values.items()), f"seed={s}"])
                runs.append(BatchedRun(label, s, dataclasses.replace(config, vary=None, **values), values))
        return runs

    def __init__(self, config: DecHDRQNConfig, info: EnvInfo, device, seed: int,
                 runs: list[BatchedRun] | None = None):
        super().__init__(config, info, device, seed)
        self.runs = runs or [BatchedRun("", seed, config)]
        self.K = len(self.runs)
        self.configs = [r.config for r in self.runs]
        self.core = StackedRecurrentQ(self.runs, info, self.device, self.rng, config.share_params, config.backward)
        self.training = CertTraining(self.core, config, self.configs)
        self.credit = UpdateCredit(self.K, per_run=True)

    @property
    def num_envs(self) -> int:
        return self.K * int(self.config.num_envs)

    @property
    def run_generators(self) -> list[torch.Generator]:
        return self.core.rngs

    def _epsilons(self) -> list[float]:
        return [linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames) for c in self.configs]

    def _betas(self) -> list[float]:
        return [c.beta if c.beta_end is None else linear_schedule(c.beta, c.beta_end, c.beta_frames, self.frames)
                for c in self.configs]

    @property
    def epsilon(self) -> float:
        return self._epsilons()[0]

    @property
    def beta(self) -> float:
        return self._betas()[0]

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        return self.core.act(td, self._epsilons() if explore else [0.0] * self.K)

    def output_spec(self, batch: int):
        return self.core.output_spec(super().output_spec(batch), batch)

    def restart_episodes(self) -> None:
        self.training.restart_episodes()

    def learn(self, td: TensorDictBase) -> dict[str, float | list[float]]:
        """One step of every run's episodes; returns each statistic's mean over this step's updates, per run
        (None for a run without updates; plain numbers when the job has one run)."""
        self.frames += td.batch_size[0] // self.K
        self.training.store(td)
        sums = torch.zeros(3, self.K, dtype=torch.float64)
        counts = torch.zeros(self.K, dtype=torch.float64)
        rates = [c.updates_per_frame for c in self.configs]
        for active in self.credit.updates(int(self.config.num_envs), rates, self.training.ready()):
            on = torch.tensor(active)
            sums += torch.where(on, self.training.update(active, self._betas()), 0.0)
            counts += on
        if not counts.any():
            return {}
        means = (sums / counts.clamp(min=1)).tolist()
        out = {key: [m if n else None for m, n in zip(means[i], counts.tolist(), strict=True)]  # None: no update
               for i, key in enumerate(("loss", "td_error", "q"))}
        return self._per_run(out)

    def _per_run(self, out: dict[str, list]) -> dict:
        """Per-run lists as they are, or plain values when the job has one run."""
        return out if self.K > 1 else {key: v[0] for key, v in out.items()}

    def artifacts(self, env_config) -> list[tuple[str, Any]]:
        """With ``teacher_store_episodes`` > 0: every run's teacher store (``teacher_store.py``)."""
        episodes = self.config.teacher_store_episodes
        if not episodes:
            return []
        stores = record_stores(self.core, env_config, episodes, self.config.store_epsilon,
                               [r.seed for r in self.runs])
        return [(f"{r.label}/{STORE}" if r.label else STORE, store)
                for r, store in zip(self.runs, stores, strict=True)]

    def diagnostics(self) -> dict[str, float | list[float]]:
        return self._per_run({"epsilon": self._epsilons(), "beta": self._betas(),
                              "updates": [float(u) for u in self.training.updates]})

    def state_dict(self):
        return {**super().state_dict(), **self.core.state_dict(), **self.training.state_dict(),
                "credit": self.credit.state_dict()}

    def load_state_dict(self, state):
        if "rngs" not in state:
            raise ValueError("the checkpoint was written by an earlier DecTL version, before per-run learner "
                             "state; it cannot be continued or replayed by this one")
        super().load_state_dict(state)
        self.core.load_state_dict(state)
        self.training.load_state_dict(state)
        self.credit.load_state_dict(state["credit"])


class DecDRQN(DecHDRQN):
    name = "dec_drqn"
    Config = DecDRQNConfig
