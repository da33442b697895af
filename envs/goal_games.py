"""Hallway and Room games of the learning-to-teach chapter, docs/SPEC.md §2.4–2.5.

Both are one game: every agent walks its own copy of a grid from a start cell to a goal cell, observing only its own
position (one-hot); the episode ends as soon as any agent reaches its goal, with team reward +1 if all agents reach
their goals on that same step and 0 otherwise. Hallway is a 1×L grid with actions left / stay / right; Room a W×H
grid with MAST's five noiseless moves, agents starting in distinct corners with the opposite corner as goal. Agents do
not collide (each walks its own copy of the grid).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dectl.schema import ConfigError, param
from envs.base import BatchedDecPOMDP
from envs.capture import MOVES

HALLWAY_MOVES = ((-1, 0), (0, 0), (1, 0), (2, 0))  # left, stay, right; jump (+2) for ``jumpers`` only


@dataclass
class HallwayConfig:
    """Hallway game (docs/SPEC.md §2.4)."""

    name: str = param("hallway", "environment name")
    n_agents: int = param(2, "number of agents", ge=1)
    length: int = param(6, "hallway length L in cells (start 0, goal L-1)", ge=2)
    horizon: int | None = param(None, "episode length before truncation (default 2L)", ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)
    jumpers: list[int] = param(help="agents with a fourth action, jump (two cells right): a heterogeneous team",
                               factory=list)

    def check(self, prefix: str) -> None:
        bad = [i for i in self.jumpers if not 0 <= i < self.n_agents]
        if bad:
            raise ConfigError(f"{prefix}.jumpers lists agents {bad} outside 0..{self.n_agents - 1}.")


@dataclass
class RoomConfig:
    """Room game (docs/SPEC.md §2.5)."""

    name: str = param("room", "environment name")
    n_agents: int = param(2, "number of agents (one per corner)", ge=1, le=4)
    width: int = param(5, "room width W in cells", ge=2)
    height: int = param(5, "room height H in cells", ge=2)
    horizon: int | None = param(None, "episode length before truncation (default 2(W+H))", ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)


class GoalGameEnv(BatchedDecPOMDP):
    """Batched goal-reaching game. State: agent cells [B, n, 2] (int64)."""

    def __init__(self, config, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        n = config.n_agents
        if config.name == "hallway":
            self.width, self.height = config.length, 1
            moves = HALLWAY_MOVES
            n_actions = tuple(4 if i in config.jumpers else 3 for i in range(n))
            starts = [(0, 0)] * n
            goals = [(config.length - 1, 0)] * n
            horizon = config.horizon or 2 * config.length
        else:
            self.width, self.height = config.width, config.height
            moves = MOVES
            n_actions = (len(moves),) * n
            corners = [(0, 0), (self.width - 1, 0), (self.width - 1, self.height - 1), (0, self.height - 1)]
            if n > len(corners):
                raise ConfigError(f"env.n_agents must be ≤ 4 in the room game (got {n}).")
            starts = corners[:n]
            goals = [corners[(i + 2) % 4] for i in range(n)]
            horizon = config.horizon or 2 * (self.width + self.height)
        self._moves = torch.tensor(moves, dtype=torch.long, device=device)
        self._start = torch.tensor(starts, dtype=torch.long, device=device)
        self._goal = torch.tensor(goals, dtype=torch.long, device=device)
        self._hi = torch.tensor([self.width - 1, self.height - 1], dtype=torch.long, device=device)
        self.agents = self._start.expand(num_envs, n, 2).clone()
        cells = self.width * self.height
        super().__init__(
            n_agents=n,
            n_actions=n_actions,
            obs_dim=cells,
            obs_cardinality=cells,
            horizon=horizon,
            gamma=config.gamma,
            num_envs=num_envs,
            device=device,
            seed=seed,
        )

    def positions(self) -> dict[str, torch.Tensor]:
        """Agent and goal (x, y) coordinates, [B, n, 2] each."""
        return {"agents": self.agents, "goals": self._goal.expand_as(self.agents)}

    def state_tensors(self):
        return {"t": self.t, "agents": self.agents}

    def _init_state(self, idx):
        if idx is None:
            self.agents.copy_(self._start.expand_as(self.agents))
        else:
            self.agents[idx] = self._start

    def _transition(self, action):
        self.agents = torch.minimum(torch.clamp(self.agents + self._moves[action], min=0), self._hi)
        at_goal = (self.agents == self._goal).all(-1)  # [B, n]
        success = at_goal.all(-1)
        return success.float(), at_goal.any(-1), success

    def _observe(self, idx=None):
        agents = self.agents if idx is None else self.agents[idx]
        cell = agents[..., 1] * self.width + agents[..., 0]
        return torch.nn.functional.one_hot(cell, self.width * self.height).float(), cell
