"""Repeated two-agent coordination game, docs/SPEC.md §2.3.

One state, episodes of one step: agent 0 picks a row, agent 1 a column, both receive the payoff-matrix entry.
The observation is the constant 1. ``success`` means the joint action reached the matrix's maximum payoff. The
matrix may be rectangular, which gives the two agents different action counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from dectl.schema import ConfigError, param
from envs.base import BatchedDecPOMDP
from envs.task_family import FamilyConfig, TaskFamily, actions_to_labels, check_task_family, labels_to_actions

PRESETS = {
    "coordination": [[1.0, 0.0], [0.0, 0.5]],
    "climbing": [[11.0, -30.0, 0.0], [-30.0, 7.0, 6.0], [0.0, 0.0, 5.0]],
}


def penalty_matrix(k: float) -> list[list[float]]:
    """The penalty game of Claus & Boutilier with miscoordination penalty k."""
    return [[10.0, 0.0, k], [0.0, 2.0, 0.0], [k, 0.0, 10.0]]


@dataclass
class RepeatedGameConfig:
    """Repeated coordination game (docs/SPEC.md §2.3)."""

    name: str = param("repeated_game", "environment name")
    preset: str = param("coordination", "payoff preset", choices=("coordination", "climbing", "penalty", "custom"))
    payoff: Any = param(None, "payoff matrix (list of rows; rows = agent 0's actions) when preset=custom")
    penalty_k: float = param(-10.0, "miscoordination penalty k of the penalty preset")
    n_agents: int = param(2, "number of agents (the game is defined for two)", ge=2, le=2)
    gamma: float = param(0.95, "discount factor (episodes have one step)", gt=0.0, le=1.0)
    MIRRORS: ClassVar[bool] = False
    family: FamilyConfig = param(help="per-session task family: permuted action labels (one permutation of rows "
                                      "and columns; envs/task_family.py)", factory=FamilyConfig)

    def matrix(self) -> list[list[float]]:
        if self.preset == "custom":
            if not self.payoff:
                raise ConfigError("env.payoff must be a non-empty matrix when env.preset=custom.")
            return self.payoff
        return penalty_matrix(self.penalty_k) if self.preset == "penalty" else PRESETS[self.preset]

    def check(self, prefix: str) -> None:
        rows = self.matrix()
        shaped = isinstance(rows, list) and all(isinstance(r, list) for r in rows)
        if not shaped or len({len(r) for r in rows}) != 1 or len(rows[0]) == 0:
            raise ConfigError(f"{prefix}.payoff must be a rectangular matrix (a list of equal-length rows).")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for r in rows for v in r):
            raise ConfigError(f"{prefix}.payoff must hold numbers only.")
        check_task_family(self.family, prefix, min_size=1, unit="size", can_mirror=self.MIRRORS, can_resize=False,
                     n_actions=(len(rows), len(rows[0])))


class RepeatedGameEnv(BatchedDecPOMDP):
    def __init__(self, config: RepeatedGameConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        self.payoff = torch.tensor(config.matrix(), dtype=torch.float32, device=device)
        rows, cols = self.payoff.shape
        self.best = self.payoff.max()
        self.family = TaskFamily(config.family, max(rows, cols), 1, 1)
        self.task = {"perm": torch.arange(max(rows, cols), device=device).expand(num_envs, -1).clone()}
        super().__init__(
            n_agents=2,
            n_actions=(rows, cols),
            obs_dim=1,
            obs_cardinality=1,
            horizon=1,
            gamma=config.gamma,
            num_envs=num_envs,
            device=device,
            seed=seed,
        )
        if config.family.active:
            self.assign_tasks(self.family.draw(self))

    def assign_tasks(self, task: dict[str, torch.Tensor]) -> None:
        """Give the slots these permutations (``envs/task_family.py``)."""
        self.task["perm"].copy_(task["perm"])

    def state_tensors(self):
        return {"t": self.t, "task_perm": self.task["perm"]}

    def load_episode_state(self, state: dict) -> None:
        # a checkpoint from before task families holds no task: the slots keep their (fixed) one
        super().load_episode_state({"task_perm": self.task["perm"], **state})

    def _init_state(self, idx):
        pass

    def optimal_actions(self) -> torch.Tensor:
        """[B, 2, A] bool, by label: each agent's part of a joint action with the matrix's maximum payoff."""
        rows, cols = self.payoff.shape
        A = max(rows, cols)
        best = self.payoff == self.best
        mask = torch.zeros(2, A, dtype=torch.bool, device=self.device)
        mask[0, :rows], mask[1, :cols] = best.any(1), best.any(0)
        B = self.batch_size[0]
        return actions_to_labels(self.task["perm"], mask.expand(B, 2, A))

    def _transition(self, action):
        rows, cols = self.payoff.shape
        action = labels_to_actions(self.task["perm"], action)
        reward = self.payoff[action[:, 0].clamp(max=rows - 1), action[:, 1].clamp(max=cols - 1)]
        done = torch.ones_like(reward, dtype=torch.bool)
        return reward, done, reward >= self.best

    def _observe(self, idx=None):
        B = self.batch_size[0] if idx is None else idx.numel()
        return (
            torch.ones(B, 2, 1, device=self.device),
            torch.zeros(B, 2, dtype=torch.long, device=self.device),
        )
