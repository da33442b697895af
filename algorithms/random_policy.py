"""Uniformly random joint actions: ``algo=random``, the floor every learner must clear."""

from __future__ import annotations

from dataclasses import dataclass

from algorithms.base import Algorithm
from dectl.schema import param
from envs.base import GROUP


@dataclass
class RandomConfig:
    """Each agent picks uniformly among its own actions; nothing is learned."""

    name: str = param("random", "algorithm name")
    num_envs: int = param(8, "episodes stepped in parallel (B)", ge=1)


class RandomPolicy(Algorithm):
    name = "random"
    Config = RandomConfig

    def act(self, td, explore: bool):
        td.set((GROUP, "action"), self.random_actions(td.batch_size[0]))
        return td
