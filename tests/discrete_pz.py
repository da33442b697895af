"""A tiny external PettingZoo env with Discrete observations (a counter), for adapter tests."""

from __future__ import annotations

import functools

from gymnasium import spaces
from pettingzoo import ParallelEnv


class Counter(ParallelEnv):
    metadata = {"name": "counter"}

    def __init__(self):
        self.possible_agents = ["a", "b"]
        self.agents = []
        self.count = 0

    @functools.cache  # noqa: B019
    def observation_space(self, agent):
        return spaces.Discrete(3)

    @functools.cache  # noqa: B019
    def action_space(self, agent):
        return spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        self.agents, self.count = list(self.possible_agents), 0
        return {a: 0 for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.count += 1
        done = self.count >= 2
        obs = {a: self.count for a in self.agents}
        out = (obs, {a: 1.0 for a in self.agents}, {a: done for a in self.agents},
               {a: False for a in self.agents}, {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out


def make():
    return Counter()
