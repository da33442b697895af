"""Synthetic external PettingZoo teams for the adapter tests: agents with different observation spaces and action
counts, and environments the adapter must refuse."""

from __future__ import annotations

import copy

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

OBS = {"scout_0": spaces.Box(-1.0, 1.0, (2,), np.float32), "scout_1": spaces.Box(0.0, 5.0, (3, 2), np.float32),
       "base": spaces.Discrete(4)}
ACTIONS = {"scout_0": spaces.Discrete(2), "scout_1": spaces.Discrete(3), "base": spaces.Discrete(5)}


class Mixed(ParallelEnv):
    """Three agents with three observation shapes and action counts. Every observation is a deterministic function
    of (step, agent) so tests can recompute it; an action outside an agent's space raises. Rewards: each agent gets
    its own action, ``base`` also 10 at every step (team reward checks)."""

    metadata = {"name": "mixed"}

    def __init__(self, horizon: int = 5, action_spaces: dict | None = None, observation_spaces: dict | None = None,
                 appear_at: int | None = None, leave_at: int | None = None):
        self.possible_agents = list(OBS)
        self.agents = []
        self.horizon, self.t = horizon, 0
        self._actions = copy.deepcopy({**ACTIONS, **(action_spaces or {})})  # spaces of its own: seeded per copy
        self._obs = {**OBS, **(observation_spaces or {})}
        self.appear_at, self.leave_at = appear_at, leave_at
        self.received: list[dict] = []

    def observation_space(self, agent):
        return self._obs[agent]

    def action_space(self, agent):
        return self._actions[agent]

    def observe(self, agent: str, t: int):
        space = self._obs[agent]
        if isinstance(space, spaces.Discrete):
            return t % int(space.n)
        if agent == "scout_0":
            return (np.arange(2, dtype=np.float32) * 0.1 + 0.01 * t).clip(-1, 1)
        return np.full(space.shape, float(t % 5), dtype=np.float32)

    def _observations(self):
        out = {a: self.observe(a, self.t) for a in self.agents}
        if self.appear_at is not None and self.t == self.appear_at:
            out["intruder"] = 0
        return out

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions):
        for agent, a in actions.items():
            if isinstance(self._actions[agent], spaces.Discrete) and not 0 <= int(a) < self._actions[agent].n:
                raise ValueError(f"{agent} got action {a}, outside Discrete({self._actions[agent].n})")
        self.received.append(dict(actions))
        self.t += 1
        rewards = {a: float(np.sum(actions.get(a, 0))) + (10.0 if a == "base" else 0.0) for a in self.agents}
        if self.leave_at is not None and self.t == self.leave_at:
            self.agents = [a for a in self.agents if a != "scout_1"]
        done = self.t >= self.horizon
        obs = self._observations()
        out = (obs, rewards, {a: False for a in rewards}, {a: done for a in rewards}, {a: {} for a in rewards})
        if done:
            self.agents = []
        return out


def make(**kwargs):
    return Mixed(**kwargs)


def discrete_team():
    """Discrete observations of three different sizes (tabular learners can run)."""
    return Mixed(observation_spaces={"scout_0": spaces.Discrete(3), "scout_1": spaces.Discrete(6)})


def continuous_actions():
    return Mixed(action_spaces={"scout_1": spaces.Box(-1.0, 1.0, (2,), np.float32)})


def composite_actions():
    return Mixed(action_spaces={"base": spaces.Tuple((spaces.Discrete(2), spaces.Discrete(2)))})


def unflattenable_observations():
    return Mixed(observation_spaces={"scout_0": spaces.Sequence(spaces.Discrete(2))})


def intruder():
    return Mixed(appear_at=2)


def deserter():
    return Mixed(horizon=8, leave_at=2)


class ZeroSum(ParallelEnv):
    """Two agents whose rewards are exact opposites: a mixed (competitive) environment."""

    metadata = {"name": "zero_sum"}

    def __init__(self):
        self.possible_agents = ["red", "blue"]
        self.agents = []
        self.t = 0

    def observation_space(self, agent):
        return spaces.Box(0.0, 1.0, (1,), np.float32)

    def action_space(self, agent):
        return spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(1, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        r = float(actions["red"]) - float(actions["blue"])
        done = self.t >= 20
        obs = {a: np.zeros(1, np.float32) for a in self.agents}
        out = (obs, {"red": r, "blue": -r}, {a: False for a in self.agents}, {a: done for a in self.agents},
               {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out


def zero_sum():
    return ZeroSum()


def always_last(agent, observation, action_space):
    """A fixed policy for agents outside the team: the highest action."""
    return action_space.n - 1
