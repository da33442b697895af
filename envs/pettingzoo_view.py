"""PettingZoo views of DecTL environments, and DecTL views of external PettingZoo environments (docs/ARCHITECTURE.md
"Ecosystem both ways").

* :class:`DecPOMDPParallelEnv` exposes one episode of any :class:`~envs.base.BatchedDecPOMDP` as a PettingZoo
  ``ParallelEnv`` (agents ``agent_0`` … ``agent_{n-1}``); it passes ``parallel_api_test`` and ``parallel_seed_test``.
* :func:`make_external` brings any PettingZoo parallel environment into DecTL's canonical layout, batching B copies:
  by default with :class:`PettingZooBatch`, a thin adapter on :class:`~envs.base.BatchedDecPOMDP` (team reward =
  mean of the agents' rewards; the episode ends when any agent's does), or with ``adapter=torchrl`` through TorchRL's
  ``PettingZooWrapper`` batched by ``SerialEnv``/``ParallelEnv`` (per-agent rewards, AEC envs, action masks).
  TorchRL's generic per-step machinery costs several times the raw env step (``bench.py external``), which is why the
  thin adapter exists.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from torchrl.envs import ParallelEnv as TorchRLParallelEnv
from torchrl.envs import PettingZooWrapper, SerialEnv
from torchrl.envs.utils import MarlGroupMapType

from dectl.loading import load_object
from dectl.schema import ConfigError, param
from envs.base import GROUP, BatchedDecPOMDP, EnvInfo


class DecPOMDPParallelEnv(ParallelEnv):
    """One episode at a time of a batched DecTL environment (built with ``num_envs=1`` on CPU)."""

    metadata = {"name": "dectl", "render_modes": []}

    def __init__(self, env: BatchedDecPOMDP):
        if env.batch_size != torch.Size([1]):
            raise ValueError("a PettingZoo view needs an environment built with num_envs=1")
        self.env = env
        self.metadata = {"name": f"dectl_{env.name}", "render_modes": []}
        self.possible_agents = [f"agent_{i}" for i in range(env.n_agents)]
        self.agents: list[str] = []
        self._td = None

    @functools.cache  # noqa: B019 - PettingZoo requires the same space object per agent
    def observation_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, shape=(self.env.info.obs_dim,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return spaces.Discrete(self.env.info.n_actions[self.possible_agents.index(agent)])

    def _observations(self, td) -> dict[str, np.ndarray]:
        obs = td.get((GROUP, "observation"))[0].numpy()
        return {a: obs[i] for i, a in enumerate(self.agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.env.set_seed(seed)
        self.agents = list(self.possible_agents)
        self._td = self.env.reset()
        return self._observations(self._td), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        action = torch.tensor([[int(actions.get(a, 0)) for a in self.possible_agents]], dtype=torch.long)
        self._td.set((GROUP, "action"), action)
        out = self.env.step(self._td)["next"]
        obs = self._observations(out)
        reward = float(out.get((GROUP, "reward"))[0, 0, 0])
        terminated = bool(out.get("terminated")[0, 0])
        truncated = bool(out.get("truncated")[0, 0])
        success = bool(out.get("success")[0, 0])
        agents = self.agents
        rewards = dict.fromkeys(agents, reward)
        terms = dict.fromkeys(agents, terminated)
        truncs = dict.fromkeys(agents, truncated)
        infos = {a: {"success": success} for a in agents}
        self._td = out.exclude((GROUP, "reward"), "done", "terminated", "truncated")
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos


@dataclass
class PettingZooConfig:
    """Any external PettingZoo ``ParallelEnv`` (``factory`` builds one), run through TorchRL's PettingZooWrapper."""

    name: str = param("pettingzoo", "environment name")
    factory: str = param("", "import path 'module:callable' returning a PettingZoo ParallelEnv")
    kwargs: dict[str, Any] = param(help="keyword arguments for the factory", factory=dict)
    horizon: int = param(100, "longest episode the evaluation waits for (steps)", ge=1)
    gamma: float = param(0.99, "discount factor", gt=0.0, le=1.0)
    adapter: str = param("dectl", "dectl: thin batched adapter; torchrl: TorchRL's PettingZooWrapper",
                         choices=("dectl", "torchrl"))
    parallel: bool = param(False, "adapter=torchrl: copies in worker processes (TorchRL ParallelEnv)")

    def check(self, prefix: str) -> None:
        if not self.factory or self.factory == "???":
            raise ConfigError(f"{prefix}.factory must be set to an import path 'module:callable' "
                              f"(e.g. {prefix}.factory=envs:pettingzoo_env).")
        if ":" not in self.factory:
            raise ConfigError(f"{prefix}.factory must be an import path 'module:callable' (got {self.factory!r}).")


class _WrappedCopy:
    """Picklable constructor of one wrapped copy (SerialEnv/ParallelEnv need a callable)."""

    def __init__(self, config: PettingZooConfig, seed: int | None):
        self.config, self.seed = config, seed

    def __call__(self):
        return PettingZooWrapper(
            env=_build_raw(self.config),
            group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
            categorical_actions=True,
            done_on_any=True,
            seed=self.seed,
        )


def _build_raw(config: PettingZooConfig) -> ParallelEnv:
    raw = load_object(config.factory, "env.factory")(**config.kwargs)
    if not isinstance(raw, ParallelEnv):
        raise ConfigError(f"env.factory {config.factory!r} did not return a PettingZoo ParallelEnv.")
    return raw


def _info_of(raw: ParallelEnv, config: PettingZooConfig) -> EnvInfo:
    agents = list(raw.possible_agents)
    for agent in agents:
        if not isinstance(raw.action_space(agent), spaces.Discrete):
            raise ConfigError(
                f"env.factory {config.factory!r} has a non-discrete action space for {agent}; DecTL's algorithms "
                "need discrete actions."
            )
    obs_space = raw.observation_space(agents[0])
    if not isinstance(obs_space, spaces.Discrete | spaces.Box):
        raise ConfigError(f"env.factory {config.factory!r} has {type(obs_space).__name__} observations; DecTL "
                          "supports Box and Discrete observation spaces.")
    cardinality = int(obs_space.n) if isinstance(obs_space, spaces.Discrete) else None
    obs_dim = cardinality if cardinality is not None else int(np.prod(obs_space.shape))
    n_actions = tuple(int(raw.action_space(a).n) for a in agents)
    return EnvInfo("pettingzoo", len(agents), n_actions, obs_dim, cardinality, config.horizon, config.gamma)


def external_info(config: PettingZooConfig) -> EnvInfo:
    """Spaces of the external environment, read from one instance."""
    raw = _build_raw(config)
    info = _info_of(raw, config)
    raw.close()
    return info


class PettingZooBatch(BatchedDecPOMDP):
    """B copies of an external PettingZoo ``ParallelEnv`` stepped in one loop, in DecTL's layout.

    Observations (Box: flattened; Discrete: one-hot plus ``observation_index``) are gathered into one array per
    step; the team reward is the mean of the agents' rewards; an episode ends (terminated or truncated) when any
    agent's does, and ``success`` is any agent's ``info["success"]``. Copy b is seeded with ``seed + b`` at its
    first reset. In-flight episodes of an external simulator cannot be checkpointed (``restorable = False``).
    """

    restorable = False

    def __init__(self, config: PettingZooConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = "pettingzoo"
        self.raw = [_build_raw(config) for _ in range(num_envs)]
        info = _info_of(self.raw[0], config)
        self.agent_ids = list(self.raw[0].possible_agents)
        self._discrete = info.obs_cardinality is not None
        self._obs = np.zeros((num_envs, info.n_agents, info.obs_dim), dtype=np.float32)
        self._index = np.zeros((num_envs, info.n_agents), dtype=np.int64)
        self._first_seed = seed
        self._started = [False] * num_envs
        super().__init__(
            n_agents=info.n_agents, n_actions=info.n_actions, obs_dim=info.obs_dim,
            obs_cardinality=info.obs_cardinality, horizon=config.horizon, gamma=config.gamma,
            num_envs=num_envs, device=device, seed=seed,
        )

    def _store(self, b: int, observations: dict) -> None:
        for i, agent in enumerate(self.agent_ids):
            o = observations.get(agent)
            if o is None:
                continue
            if self._discrete:
                self._obs[b, i] = 0.0
                self._obs[b, i, int(o)] = 1.0
                self._index[b, i] = int(o)
            else:
                self._obs[b, i] = np.asarray(o, dtype=np.float32).reshape(-1)

    def _init_state(self, idx):
        for b in range(len(self.raw)) if idx is None else idx.tolist():
            seed = None
            if not self._started[b] and self._first_seed is not None:
                seed = self._first_seed + b
            self._started[b] = True
            observations, _ = self.raw[b].reset(seed=seed)
            self._store(b, observations)

    def _transition(self, action):
        B = len(self.raw)
        actions = action.tolist()
        reward = np.zeros(B, dtype=np.float32)
        flags = np.zeros((3, B), dtype=bool)  # terminated, truncated, success
        for b, env in enumerate(self.raw):
            live = env.agents
            observations, rewards, terms, truncs, infos = env.step(
                {a: actions[b][i] for i, a in enumerate(self.agent_ids) if a in live}
            )
            self._store(b, observations)
            reward[b] = sum(rewards.values()) / max(1, len(rewards))
            flags[0, b] = any(terms.values())
            flags[1, b] = any(truncs.values()) or not env.agents
            flags[2, b] = any(bool(i.get("success", False)) for i in infos.values())
        flags_t = torch.from_numpy(flags).to(self.device)
        return torch.from_numpy(reward).to(self.device), flags_t[0], flags_t[2], flags_t[1]

    def _observe(self, idx=None):
        rows = slice(None) if idx is None else idx.cpu().numpy()
        return (torch.tensor(self._obs[rows], device=self.device),
                torch.tensor(self._index[rows], device=self.device))

    def close(self, *args, **kwargs):
        for env in self.raw:
            env.close()
        super().close(*args, **kwargs)


def make_external(config: PettingZooConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
    """A batched [num_envs] TorchRL env over copies of the external PettingZoo env, with ``.info`` set."""
    if config.adapter == "dectl":
        return PettingZooBatch(config, num_envs=num_envs, device=device, seed=seed)
    info = external_info(config)
    batched_cls = TorchRLParallelEnv if config.parallel else SerialEnv
    env = batched_cls(num_envs, _WrappedCopy(config, seed), device=device)
    if seed is not None:
        env.set_seed(seed)
    env.info = info
    env.n_agents = info.n_agents
    env.horizon = config.horizon
    env.name = "pettingzoo"
    return env
