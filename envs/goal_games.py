"""Hallway and Room games of the learning-to-teach chapter, docs/SPEC.md §2.4–2.5.

Both are one game: every agent walks its own copy of a grid from a start cell to a goal cell, observing only its own
position (one-hot); the episode ends as soon as any agent reaches its goal, with team reward +1 if all agents reach
their goals on that same step and 0 otherwise. Hallway is a 1×L grid with actions left / stay / right; Room a W×H
grid with MAST's five noiseless moves, agents starting in distinct corners with the opposite corner as goal. Agents do
not collide (each walks its own copy of the grid).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from dectl.schema import ConfigError, param
from envs.base import BatchedDecPOMDP
from envs.capture import MOVES
from envs.task_family import FamilyConfig, TaskFamily, actions_to_labels, check_task_family, labels_to_actions

HALLWAY_MOVES = ((-1, 0), (0, 0), (1, 0), (2, 0))  # left, stay, right; jump (+2) for ``jumpers`` only


@dataclass
class HallwayConfig:
    """Hallway game (docs/SPEC.md §2.4)."""

    name: str = param("hallway", "environment name")
    n_agents: int = param(2, "number of agents", ge=1)
    length: int = param(6, "hallway length L in cells (start 0, goal L-1)", ge=2)
    horizon: int | None = param(None, "episode length before truncation (default 2L, L the longest length)", ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)
    jumpers: list[int] = param(help="agents with a fourth action, jump (two cells toward the goal): a heterogeneous "
                                    "team", factory=list)
    MIRRORS: ClassVar[bool] = True
    family: FamilyConfig = param(help="per-session task family: permuted actions, mirrored ends, lengths "
                                      "(envs/task_family.py)", factory=FamilyConfig)

    def check(self, prefix: str) -> None:
        bad = [i for i in self.jumpers if not 0 <= i < self.n_agents]
        if bad:
            raise ConfigError(f"{prefix}.jumpers lists agents {bad} outside 0..{self.n_agents - 1}.")
        check_task_family(self.family, prefix, min_size=2, unit="length", can_mirror=self.MIRRORS, can_resize=True,
                     n_actions=self.action_counts())

    def action_counts(self) -> tuple[int, ...]:
        """Left, stay, right — and jump for the jumpers."""
        return tuple(4 if i in self.jumpers else 3 for i in range(self.n_agents))


@dataclass
class RoomConfig:
    """Room game (docs/SPEC.md §2.5)."""

    name: str = param("room", "environment name")
    n_agents: int = param(2, "number of agents (one per corner)", ge=1, le=4)
    width: int = param(5, "room width W in cells", ge=2)
    height: int = param(5, "room height H in cells", ge=2)
    horizon: int | None = param(None, "episode length before truncation (default 2(W+H), of the largest room)",
                                ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)
    MIRRORS: ClassVar[bool] = True
    family: FamilyConfig = param(help="per-session task family: permuted actions, rotated corners, square sides "
                                      "(envs/task_family.py)", factory=FamilyConfig)

    def check(self, prefix: str) -> None:
        check_task_family(self.family, prefix, min_size=2, unit="a room side of", can_mirror=self.MIRRORS,
                     can_resize=True, n_actions=(len(MOVES),) * self.n_agents)


class GoalGameEnv(BatchedDecPOMDP):
    """Batched goal-reaching game. State: agent cells [B, n, 2] (int64); per slot its task: the label permutation
    ``perm`` [B, A], ``mirror`` [B] and ``size`` [B] (``envs/task_family.py``; fixed when no family is set)."""

    def __init__(self, config, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        n = config.n_agents
        hallway = config.name == "hallway"
        if not hallway and n > 4:
            raise ConfigError(f"env.n_agents must be ≤ 4 in the room game (got {n}).")
        n_actions = config.action_counts() if hallway else (len(MOVES),) * n
        self.family = TaskFamily(config.family, max(n_actions), 2 if hallway else 4,
                                 config.length if hallway else 0)
        if hallway:
            self.width, self.height = self.family.max_size, 1
            horizon = config.horizon or 2 * self.width
        else:
            sized = config.family.sizes is not None
            self.width, self.height = (self.family.max_size,) * 2 if sized else (config.width, config.height)
            horizon = config.horizon or 2 * (self.width + self.height)
        self._moves = torch.tensor(HALLWAY_MOVES if hallway else MOVES, dtype=torch.long, device=device)
        self.jumper = torch.tensor([i in getattr(config, "jumpers", ()) for i in range(n)], device=device)
        self.agents = torch.zeros(num_envs, n, 2, dtype=torch.long, device=device)
        self.task = {"perm": torch.arange(max(n_actions), device=device).expand(num_envs, -1).clone(),
                     "mirror": torch.zeros(num_envs, dtype=torch.long, device=device),
                     "size": torch.full((num_envs,), self.width, dtype=torch.long, device=device)}
        self._layout()
        cells = self.width * self.height
        super().__init__(n_agents=n, n_actions=n_actions, obs_dim=cells, obs_cardinality=cells, horizon=horizon,
                         gamma=config.gamma, num_envs=num_envs, device=device, seed=seed)
        if config.family.active:
            self.assign_tasks(self.family.draw(self))

    def assign_tasks(self, task: dict[str, torch.Tensor]) -> None:
        """Give the slots these tasks (e.g. an evaluation batch the tasks of the sessions it evaluates) and start
        every episode anew."""
        for key, value in task.items():
            self.task[key].copy_(value)
        self._layout()
        self._init_state(None)

    def _layout(self) -> None:
        """Per-slot start and goal cells [B, n, 2], bounds [B, 1, 2] and the goal's direction [B] from the tasks."""
        B, n = self.agents.shape[:2]
        size, mirror = self.task["size"], self.task["mirror"]
        if self.name == "hallway":
            end = size - 1
            zero = torch.zeros_like(size)
            start_x, goal_x = torch.where(mirror == 1, end, zero), torch.where(mirror == 1, zero, end)
            self._start = torch.stack([start_x, zero], -1).unsqueeze(1).expand(B, n, 2).clone()
            self._goal = torch.stack([goal_x, zero], -1).unsqueeze(1).expand(B, n, 2).clone()
            self._hi = torch.stack([end, zero], -1).unsqueeze(1)
            self._forward = 1 - 2 * mirror  # +1: goal on the right
        else:
            if self.config.family.sizes is not None:
                w = h = size - 1
            else:
                w, h = torch.full_like(size, self.width - 1), torch.full_like(size, self.height - 1)
            zero = torch.zeros_like(w)
            corners = torch.stack([torch.stack([zero, zero], -1), torch.stack([w, zero], -1),
                                   torch.stack([w, h], -1), torch.stack([zero, h], -1)], 1)  # [B, 4, 2]
            i = torch.arange(n, device=size.device)
            at = lambda k: corners.gather(1, ((i + k.unsqueeze(1)) % 4).unsqueeze(-1).expand(B, n, 2))  # noqa: E731
            self._start, self._goal = at(mirror), at(mirror + 2)
            self._hi = torch.stack([w, h], -1).unsqueeze(1)

    def positions(self) -> dict[str, torch.Tensor]:
        """Agent and goal (x, y) coordinates, [B, n, 2] each."""
        return {"agents": self.agents, "goals": self._goal}

    def state_tensors(self):
        return {"t": self.t, "agents": self.agents, **{f"task_{k}": v for k, v in self.task.items()}}

    def load_episode_state(self, state: dict) -> None:
        # a checkpoint from before task families holds no task: the slots keep their (fixed) one
        super().load_episode_state({**{f"task_{k}": v for k, v in self.task.items()}, **state})
        self._layout()

    def _init_state(self, idx):
        if idx is None:
            self.agents.copy_(self._start)
        else:
            self.agents[idx] = self._start[idx]

    def _displacement(self, action: torch.Tensor) -> torch.Tensor:
        """Each agent's move [B, n, 2] for the domain's actions [B, n] (the jump points toward the goal)."""
        move = self._moves[action]
        if self.name == "hallway":
            move = move * torch.where(action == 3, self._forward.unsqueeze(1), 1).unsqueeze(-1)
        return move

    def _moved(self, action: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.clamp(self.agents + self._displacement(action), min=0), self._hi)

    def _transition(self, action):
        self.agents = self._moved(labels_to_actions(self.task["perm"], action))
        at_goal = (self.agents == self._goal).all(-1)  # [B, n]
        success = at_goal.all(-1)
        return success.float(), at_goal.any(-1), success

    def optimal_actions(self) -> torch.Tensor:
        """[B, n, A] bool, by label: the actions of some time-optimal joint policy from the current state (the team
        arrives together at the earliest step D at which the slowest agent can; an action is optimal when the agent
        can still arrive at step D and does not arrive before it). Actions an agent lacks are False."""
        B, n = self.agents.shape[:2]
        A = self._moves.shape[0]
        D = self._steps_to_goal(self.agents, self._goal).max(1).values.view(B, 1, 1)
        every = torch.arange(A, device=self.device).view(1, 1, A).expand(B, n, A)
        after = torch.stack([self._moved(every[..., a]) for a in range(A)], 2)  # [B, n, A, 2]
        d_after = (after - self._goal.unsqueeze(2)).abs().sum(-1)
        ok = (self._steps_to_goal(after, self._goal.unsqueeze(2)) <= D - 1) & ((d_after >= 1) | (D == 1))
        ok &= every < torch.tensor(self.info.n_actions, device=self.device).view(1, n, 1)
        return actions_to_labels(self.task["perm"], ok)

    def _steps_to_goal(self, cells: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Fewest steps from ``cells`` [B, n, ..., 2] to the goal: the Manhattan distance (halved, rounded up, for a
        jumper)."""
        d = (cells - goal).abs().sum(-1)
        jumper = self.jumper.view(1, -1, *([1] * (d.dim() - 2)))
        return torch.where(jumper, (d + 1) // 2, d)

    def _observe(self, idx=None):
        agents = self.agents if idx is None else self.agents[idx]
        cell = agents[..., 1] * self.width + agents[..., 0]
        return torch.nn.functional.one_hot(cell, self.width * self.height).float(), cell
