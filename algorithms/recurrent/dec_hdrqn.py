"""Dec-DRQN and Dec-HDRQN: independent recurrent Q-learners with hysteresis and CERTs (docs/SPEC.md §3.1–3.2).

Each agent has its own recurrent Q-network (parameters stacked along the agent dimension, one batched call for all
agents), its own slice of a concurrent experience replay buffer, and learns from its own observations, actions and
the team reward only. Per collected frame it makes ``updates_per_frame`` gradient steps (Adam) on minibatches of
``batch_size`` traces of length ``trace_length`` sampled concurrently, with the hysteretic double-DQN loss; the
target network is hard-updated every ``target_update_every`` updates. ε decays linearly; β may follow a linear
schedule from ``beta`` to ``beta_end``. ``algo=dec_drqn`` is the same learner with β = 1.

The policy carries its recurrent state in the TensorDict (``("agents", "rnn_h")``, ``("agents", "rnn_c")`` at the
root, kept across steps by TorchRL's step_mdp) and zeroes it where ``is_init`` marks an episode start.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Unbounded
from torchrl.objectives import HardUpdate

from algorithms.base import Algorithm
from algorithms.exploration import epsilon_greedy, linear_schedule
from algorithms.recurrent.cert import CERTBuffer
from algorithms.recurrent.hysteretic_loss import HystereticDQNLoss
from algorithms.recurrent.network import BACKWARDS, RecurrentQNetwork
from dectl.schema import ConfigError, param, prob
from envs.base import GROUP, EnvInfo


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

    def check(self, prefix: str) -> None:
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

    def __init__(self, config: DecHDRQNConfig, info: EnvInfo, device, seed: int):
        super().__init__(config, info, device, seed)
        self.net = RecurrentQNetwork(info.n_agents, info.obs_dim, info.max_actions, config.share_params,
                                     backward=config.backward).to(self.device)
        self._valid = self.valid_actions()
        self.loss = HystereticDQNLoss(self.net, info.gamma, config.beta, self._valid, config.backward).to(self.device)
        self.target_updater = HardUpdate(self.loss, value_network_update_interval=config.target_update_every)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.lr, fused=True)
        self.buffer = CERTBuffer(config.buffer_episodes, info.horizon, info.n_agents, info.obs_dim,
                                 streams=config.num_envs, seed=seed, concurrent=config.concurrent,
                                 device=self.device, state_size=self.net.hidden if config.burn_in else 0)
        self.updates = 0
        self._credit = 0.0

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    @property
    def beta(self) -> float:
        c = self.config
        return c.beta if c.beta_end is None else linear_schedule(c.beta, c.beta_end, c.beta_frames, self.frames)

    @torch.no_grad()
    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        obs = td.get((GROUP, "observation"))
        B = obs.shape[0]
        h, c = td.get((GROUP, "rnn_h"), None), td.get((GROUP, "rnn_c"), None)
        if h is None:
            h, c = self.net.initial_state(B, self.device)
        is_init = td.get("is_init", None)
        reset = None if is_init is None else is_init.view(B, 1, 1).expand(B, 1, self.info.n_agents)
        q, (h, c) = self.net(obs.unsqueeze(1), (h, c), reset)
        action = epsilon_greedy(q[:, 0], self._valid, self.epsilon if explore else 0.0, self.rng)
        td.set((GROUP, "action"), action)
        td.set((GROUP, "rnn_h"), h)
        td.set((GROUP, "rnn_c"), c)
        return td

    def output_spec(self, batch: int):
        spec = super().output_spec(batch)
        shape = (batch, self.info.n_agents, self.net.hidden)
        for key in ("rnn_h", "rnn_c"):
            spec[GROUP, key] = Unbounded(shape=shape, device=self.device)
        return spec

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        super().learn(td)
        nxt = td.get("next")
        self.buffer.add(
            td.get((GROUP, "observation")), td.get((GROUP, "action")), nxt.get((GROUP, "reward")).squeeze(-1),
            nxt.get((GROUP, "observation")), nxt.get((GROUP, "terminated")).squeeze(-1), nxt.get("done").view(-1),
            torch.cat([td.get((GROUP, "rnn_h")), td.get((GROUP, "rnn_c"))], -1) if self.config.burn_in else None,
        )
        if len(self.buffer) < self.config.warmup_episodes:
            return {}
        self._credit += td.batch_size[0] * self.config.updates_per_frame
        stats, n = {}, 0
        while self._credit >= 1.0:
            self._credit -= 1.0
            for key, value in self.update().items():
                stats[key] = stats.get(key, 0.0) + value
            n += 1
        return {k: v / n for k, v in stats.items()} if n else {}

    def update(self) -> dict[str, float]:
        """One gradient step on a concurrent minibatch of traces."""
        c = self.config
        sample = self.buffer.sample(c.batch_size, c.trace_length, c.burn_in)
        keys = ("obs", "action", "reward", "terminated", "mask") + (
            ("burn_obs", "burn_state", "burn_reset") if c.burn_in else ())
        batch = TensorDict({k: sample[k] for k in keys}, batch_size=[c.batch_size])
        self.loss.beta = self.beta
        out = self.loss(batch)
        self.optimizer.zero_grad(set_to_none=True)
        out["loss"].backward()
        if c.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.loss.parameters(), c.grad_clip)
        self.optimizer.step()
        self.target_updater.step()
        self.updates += 1
        return {"loss": float(out["loss_value"]), "td_error": float(out["td_error"]), "q": float(out["q"])}

    def diagnostics(self) -> dict[str, float]:
        return {"epsilon": self.epsilon, "beta": self.beta, "updates": float(self.updates)}

    def state_dict(self):
        return {
            **super().state_dict(),
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "updates": self.updates,
            "credit": self._credit,
            "target_counter": int(self.target_updater.counter),
        }

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates, self._credit = int(state["updates"]), float(state["credit"])
        self.target_updater.counter = int(state["target_counter"])


class DecDRQN(DecHDRQN):
    name = "dec_drqn"
    Config = DecDRQNConfig
