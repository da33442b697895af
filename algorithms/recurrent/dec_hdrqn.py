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
from torchrl.data import Unbounded

from algorithms.base import Algorithm, BatchedRun
from algorithms.exploration import epsilon_greedy, linear_schedule
from algorithms.recurrent.cert import CERTBuffer
from algorithms.recurrent.hysteretic_loss import HystereticDQNLoss
from algorithms.recurrent.network import BACKWARDS, RecurrentQNetwork
from algorithms.recurrent.per_run import PerRunAdam, PerRunHardUpdate, clip_per_run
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


class DecHDRQN(Algorithm):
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
        K, n = self.K, self.n = len(self.runs), info.n_agents
        self.configs = [s.config for s in self.runs]
        self.rngs = [self.rng] + [torch.Generator(device=self.device) for _ in self.runs[1:]]
        for g, s in zip(self.rngs, self.runs, strict=True):
            g.manual_seed(int(s.seed))
        flats = []
        for s in self.runs:  # each run's networks are initialised as they would be alone
            torch.manual_seed(int(s.seed))
            flats.append(RecurrentQNetwork(n, info.obs_dim, info.max_actions, config.share_params).flat.data)
        self.net = RecurrentQNetwork(K * n, info.obs_dim, info.max_actions, config.share_params,
                                     backward=config.backward).to(self.device)
        with torch.no_grad():
            self.net.flat.copy_(torch.cat(flats))
        self._valid = self.valid_actions()
        self.loss = HystereticDQNLoss(self.net, info.gamma, 1.0, self._valid.repeat(K, 1), config.backward,
                                      runs=K).to(self.device)
        self.optimizer = PerRunAdam(self.net.flat, K, [c.lr for c in self.configs])
        self.target_updater = PerRunHardUpdate(self.net.flat, self.loss.target_value_network_params.get("flat"), K,
                                                config.target_update_every)
        self.buffer = CERTBuffer(config.buffer_episodes, info.horizon, n, info.obs_dim, streams=config.num_envs,
                                 seed=[s.seed for s in self.runs], concurrent=[c.concurrent for c in self.configs],
                                 device=self.device, state_size=self.net.hidden if config.burn_in else 0)
        self.updates = [0] * K
        self._credit = [0.0] * K

    @property
    def num_envs(self) -> int:
        return self.K * int(self.config.num_envs)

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

    def _to_rows(self, x: torch.Tensor) -> torch.Tensor:
        """[K·B, n, ...] (run-major episodes) → [B, K·n, ...] (the network's agent rows)."""
        K, n = self.K, self.n
        return x.reshape(K, -1, n, *x.shape[2:]).transpose(0, 1).reshape(-1, K * n, *x.shape[2:])

    def _from_rows(self, x: torch.Tensor) -> torch.Tensor:
        K, n = self.K, self.n
        return x.reshape(-1, K, n, *x.shape[2:]).transpose(0, 1).reshape(-1, n, *x.shape[2:])

    @torch.no_grad()
    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        q = self.q_values(td)
        eps = self._epsilons() if explore else [0.0] * self.K
        action = torch.cat([epsilon_greedy(q[k], self._valid, eps[k], self.rngs[k]) for k in range(self.K)])
        td.set((GROUP, "action"), action)
        return td

    @torch.no_grad()
    def q_values(self, td: TensorDictBase) -> torch.Tensor:
        """[K, B, n, |A|]: each run's Q-values after this step's observations (from the recurrent state the
        step carries, zeroed where ``is_init``); writes the new recurrent state into ``td``."""
        obs = td.get((GROUP, "observation"))
        rows = self._to_rows(obs)
        B = rows.shape[0]
        h, c = td.get((GROUP, "rnn_h"), None), td.get((GROUP, "rnn_c"), None)
        h, c = self.net.initial_state(B, self.device) if h is None else (self._to_rows(h), self._to_rows(c))
        is_init = td.get("is_init", None)
        reset = None if is_init is None else self._to_rows(is_init.view(-1, 1).expand(-1, self.n)).unsqueeze(1)
        q, (h, c) = self.net(rows.unsqueeze(1), (h, c), reset)
        td.set((GROUP, "rnn_h"), self._from_rows(h))
        td.set((GROUP, "rnn_c"), self._from_rows(c))
        return self._from_rows(q[:, 0]).view(self.K, B, self.n, -1)

    def output_spec(self, batch: int):
        spec = super().output_spec(batch)
        shape = (batch, self.info.n_agents, self.net.hidden)
        for key in ("rnn_h", "rnn_c"):
            spec[GROUP, key] = Unbounded(shape=shape, device=self.device)
        return spec

    def restart_episodes(self) -> None:
        self.buffer.abandon_in_flight()

    def learn(self, td: TensorDictBase) -> dict[str, float | list[float]]:
        """One step of every run's episodes; returns each statistic's mean over this step's updates, per run
        (None for a run without updates; plain numbers when the job has one run)."""
        self.store(td)
        finished = self.buffer.finished()
        B = int(self.config.num_envs)
        for k, c in enumerate(self.configs):
            if finished[k] >= c.warmup_episodes:
                self._credit[k] += B * c.updates_per_frame
        sums = torch.zeros(3, self.K, dtype=torch.float64)
        counts = torch.zeros(self.K, dtype=torch.float64)
        while True:
            active = [credit >= 1.0 for credit in self._credit]
            if not any(active):
                break
            self._credit = [credit - 1.0 if on else credit for credit, on in zip(self._credit, active, strict=True)]
            on = torch.tensor(active)
            sums += torch.where(on, self.update(active), 0.0)
            counts += on
        if not counts.any():
            return {}
        means = (sums / counts.clamp(min=1)).tolist()
        out = {key: [m if n else None for m, n in zip(means[i], counts.tolist(), strict=True)]  # None: no update
               for i, key in enumerate(("loss", "td_error", "q"))}
        return self._per_run(out)

    def store(self, td: TensorDictBase) -> None:
        """Count the step's frames and add its transitions to the CERT buffers (no update)."""
        self.frames += td.batch_size[0] // self.K
        nxt = td.get("next")
        self.buffer.add(
            td.get((GROUP, "observation")), td.get((GROUP, "action")), nxt.get((GROUP, "reward")).squeeze(-1),
            nxt.get((GROUP, "observation")), nxt.get((GROUP, "terminated")).squeeze(-1), nxt.get("done").view(-1),
            torch.cat([td.get((GROUP, "rnn_h")), td.get((GROUP, "rnn_c"))], -1) if self.config.burn_in else None,
        )

    def _per_run(self, out: dict[str, list]) -> dict:
        """Per-run lists as they are, or plain values when the job has one run."""
        return out if self.K > 1 else {key: v[0] for key, v in out.items()}

    def update(self, active: list[bool] | None = None) -> torch.Tensor:
        """One gradient step of the ``active`` runs (all: None) on concurrent minibatches of traces; returns
        [3, K] (loss, |δ|, Q taken) per run (float64 on the CPU)."""
        c, K = self.config, self.K
        active = [True] * K if active is None else active
        sample = self.buffer.sample(c.batch_size, c.trace_length, c.burn_in, active=active)
        keys = ("obs", "action", "reward", "terminated", "mask") + (
            ("burn_obs", "burn_state", "burn_reset") if c.burn_in else ())
        batch = TensorDict({k: sample[k] for k in keys}, batch_size=[c.batch_size])
        self.loss.beta = torch.tensor(self._betas(), device=self.device).repeat_interleave(self.n)
        out = self.loss(batch)
        self.net.flat.grad = None
        out["loss"].backward()
        if c.grad_clip > 0:
            clip_per_run(self.net.flat.grad, K, c.grad_clip)
        self.optimizer.step(torch.tensor(active))  # the optimiser's step counts live on the CPU
        self.target_updater.step(active)
        self.updates = [u + int(on) for u, on in zip(self.updates, active, strict=True)]
        return torch.stack([out["loss_value"], out["td_error"], out["q"]]).double().cpu()

    def artifacts(self, env_config) -> list[tuple[str, Any]]:
        """With ``teacher_store_episodes`` > 0: every run's teacher store (``teacher_store.py``)."""
        episodes = self.config.teacher_store_episodes
        if not episodes:
            return []
        stores = record_stores(self, env_config, episodes, self.config.store_epsilon, [s.seed for s in self.runs])
        return [(f"{s.label}/{STORE}" if s.label else STORE, store)
                for s, store in zip(self.runs, stores, strict=True)]

    def diagnostics(self) -> dict[str, float | list[float]]:
        return self._per_run({"epsilon": self._epsilons(), "beta": self._betas(),
                              "updates": [float(u) for u in self.updates]})

    def state_dict(self):
        return {
            **super().state_dict(),
            "rngs": [g.get_state() for g in self.rngs],
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "updates": list(self.updates),
            "credit": list(self._credit),
            "target_counter": list(self.target_updater.counter),
        }

    def load_state_dict(self, state):
        if "rngs" not in state:
            raise ValueError("the checkpoint was written by an earlier DecTL version, before per-run learner "
                             "state; it cannot be continued or replayed by this one")
        super().load_state_dict(state)
        for g, s in zip(self.rngs, state["rngs"], strict=True):
            g.set_state(s)
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates = [int(u) for u in state["updates"]]
        self._credit = [float(x) for x in state["credit"]]
        self.target_updater.counter = [int(x) for x in state["target_counter"]]
        if len(self.updates) != self.K:
            raise ValueError(f"the checkpoint holds {len(self.updates)} runs, this job {self.K}")


class DecDRQN(DecHDRQN):
    name = "dec_drqn"
    Config = DecDRQNConfig
