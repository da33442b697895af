"""PettingZoo views of DecTL environments, and DecTL views of external PettingZoo environments (ARCHITECTURE.md
"Ecosystem both ways").

* :class:`DecPOMDPParallelEnv` exposes one episode of any :class:`~envs.base.BatchedDecPOMDP` as a PettingZoo
  ``ParallelEnv`` (agents ``agent_0`` … ``agent_{n-1}``); it passes ``parallel_api_test`` and ``parallel_seed_test``.
* :func:`make_external` runs any PettingZoo parallel environment through TorchRL's ``PettingZooWrapper`` (all agents
  in the group ``"agents"``, categorical actions) and batches copies of it with TorchRL's ``SerialEnv`` or
  ``ParallelEnv``, which yields DecTL's canonical layout.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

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
    parallel: bool = param(False, "batch copies in worker processes (TorchRL ParallelEnv) instead of serially")

    def check(self, prefix: str) -> None:
        if ":" not in self.factory:
            raise ConfigError(f"{prefix}.factory must be an import path 'module:callable' (got {self.factory!r}).")


def load_factory(path: str):
    module_name, _, attr = path.partition(":")
    try:
        obj = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"env.factory {path!r} cannot be imported: {err}.") from None
    return obj


class _WrappedCopy:
    """Picklable constructor of one wrapped copy (SerialEnv/ParallelEnv need a callable)."""

    def __init__(self, config: PettingZooConfig, seed: int | None):
        self.config, self.seed = config, seed

    def __call__(self):
        from torchrl.envs import PettingZooWrapper
        from torchrl.envs.utils import MarlGroupMapType

        raw = load_factory(self.config.factory)(**self.config.kwargs)
        if not isinstance(raw, ParallelEnv):
            raise ConfigError(f"env.factory {self.config.factory!r} did not return a PettingZoo ParallelEnv.")
        return PettingZooWrapper(
            env=raw,
            group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
            categorical_actions=True,
            done_on_any=True,
            seed=self.seed,
        )


def external_info(config: PettingZooConfig) -> EnvInfo:
    """Spaces of the external environment, read from one instance."""
    raw = load_factory(config.factory)(**config.kwargs)
    agents = list(raw.possible_agents)
    for agent in agents:
        if not isinstance(raw.action_space(agent), spaces.Discrete):
            raise ConfigError(
                f"env.factory {config.factory!r} has a non-discrete action space for {agent}; DecTL's algorithms "
                "need discrete actions."
            )
    obs_space = raw.observation_space(agents[0])
    cardinality = int(obs_space.n) if isinstance(obs_space, spaces.Discrete) else None
    obs_dim = 1 if cardinality is not None else int(np.prod(obs_space.shape))
    n_actions = tuple(int(raw.action_space(a).n) for a in agents)
    raw.close()
    return EnvInfo("pettingzoo", len(agents), n_actions, obs_dim, cardinality, config.horizon, config.gamma)


def make_external(config: PettingZooConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
    """A batched [num_envs] TorchRL env over copies of the external PettingZoo env, with ``.info`` set."""
    from torchrl.envs import ParallelEnv as TorchRLParallelEnv
    from torchrl.envs import SerialEnv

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
