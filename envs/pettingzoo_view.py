"""PettingZoo views of DecTL environments (docs/ARCHITECTURE.md "Principles": ecosystem both ways; the other
direction, external PettingZoo environments as DecTL environments, is ``envs/external.py``).

:class:`DecPOMDPParallelEnv` exposes one episode of any :class:`~envs.base.BatchedDecPOMDP` as a PettingZoo
``ParallelEnv`` (agents ``agent_0`` … ``agent_{n-1}``); it passes ``parallel_api_test`` and ``parallel_seed_test``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.base import GROUP, BatchedDecPOMDP
from envs.capabilities import BoundedObservations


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
        if isinstance(self.env, BoundedObservations):
            low, high = (bound.cpu().numpy().astype(np.float32) for bound in self.env.observation_bounds())
            return spaces.Box(low, high, dtype=np.float32)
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
        extra = {key: out.get(key)[0, 0].item() for key in self.env.step_info}
        infos = {a: {"success": success, **extra} for a in agents}
        self._td = out.exclude((GROUP, "reward"), "done", "terminated", "truncated")
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos
