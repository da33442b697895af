"""Fixed policies: uniformly random joint actions (``algo=random``, the floor every learner must clear) and one
action everywhere (``algo=constant``)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from algorithms.base import Algorithm
from dectl.schema import ConfigError, param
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


@dataclass
class ConstantConfig:
    """Every agent takes the same action at every step; nothing is learned (the control that a learned policy
    must beat where one action is good almost everywhere, e.g. always accelerating through the intersection)."""

    name: str = param("constant", "algorithm name")
    action: int = param(0, "the action index every agent takes", ge=0)
    num_envs: int = param(8, "episodes stepped in parallel (B)", ge=1)


class ConstantPolicy(Algorithm):
    name = "constant"
    Config = ConstantConfig

    @classmethod
    def check_config(cls, config: ConstantConfig, info) -> None:
        if config.action >= min(info.n_actions):
            raise ConfigError(f"algo.action={config.action} is outside an agent's actions on env={info.name} "
                              f"(agents' action counts: {', '.join(map(str, info.n_actions))}).")

    def act(self, td, explore: bool):
        td.set((GROUP, "action"), torch.full((td.batch_size[0], self.info.n_agents), self.config.action,
                                             dtype=torch.long, device=td.device))
        return td
