"""Multiagent target capture: MAST (single target) and MAMT (multiple targets), docs/SPEC.md §2.1–2.2.

Coordinates are (x, y) on an m×m grid; actions are 0 north (y+1), 1 south (y−1), 2 west (x−1), 3 east (x+1),
4 stay. By default (``capture_before_target_moves``, as in the public reference implementation of this domain) the
agents move first, a capture is checked, and only then do uncaptured targets move, a capture being checked again; with
the option off, agents and targets move simultaneously and capture is checked once on the new positions. With
``target_avoids_agents`` the target chooses uniformly among the moves that do not land on an agent's new cell
(uniformly among all five if every one does) — this project's definition, docs/SPEC.md leaves it open.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dectl.schema import ConfigError, param, prob
from envs.base import BatchedDecPOMDP

NORTH, SOUTH, WEST, EAST, STAY = range(5)
MOVES = ((0, 1), (0, -1), (-1, 0), (1, 0), (0, 0))


@dataclass
class MastConfig:
    """MAST: n agents must all stand on one randomly moving target's cell (docs/SPEC.md §2.1)."""

    name: str = param("mast", "environment name")
    n_agents: int = param(2, "number of agents", ge=1)
    grid: int = param(4, "grid side m (cells per row)", ge=2)
    agent_noise: float = prob(0.1, "probability that a move slips to one of its two perpendicular moves")
    flicker: float = prob(0.3, "probability, per agent, target and step, that a target is observed as (-1, -1)")
    wrap: bool = param(False, "torus grid instead of walls")
    target_avoids_agents: bool = param(False, "targets never step onto an agent's cell when they can avoid it")
    capture_before_target_moves: bool = param(True, "agents move and capture is checked before targets move "
                                                    "(off: everyone moves simultaneously)")
    one_hot: bool = param(False, "one-hot cell encodings instead of normalised (x, y)")
    horizon: int = param(50, "episode length before truncation (steps)", ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)

    @property
    def targets(self) -> int:
        return 1


@dataclass
class MamtConfig(MastConfig):
    """MAMT: every target cell must be occupied by at least one agent at the same step (docs/SPEC.md §2.2)."""

    name: str = param("mamt", "environment name")
    n_targets: int | None = param(None, "number of targets k (default: n_agents)", ge=1)

    @property
    def targets(self) -> int:
        return self.n_targets or self.n_agents


class CaptureEnv(BatchedDecPOMDP):
    """Batched MAST/MAMT. State: agent cells [B, n] and target cells [B, k] (int64, cell = x·m + y).

    Dynamics are table look-ups precomputed per grid (next cell per cell × action × slip outcome; observation
    features per cell), which keeps a step at a handful of gathers over the batch.
    """

    def __init__(self, config: MastConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        m = self.m = config.grid
        self.k = config.targets
        self.all_agents_on_target = config.name == "mast"
        cells = m * m
        obs_dim = (cells * (1 + self.k)) if config.one_hot else 2 * (1 + self.k)
        cardinality = cells * (cells + 1) ** self.k
        if cardinality >= 2**62:
            raise ConfigError(f"env.grid={m} with {self.k} targets has too many observations to index.")
        self._build_tables(device)
        self.agents = torch.zeros(num_envs, config.n_agents, dtype=torch.long, device=device)
        self.targets = torch.zeros(num_envs, self.k, dtype=torch.long, device=device)
        super().__init__(
            n_agents=config.n_agents,
            n_actions=(5,) * config.n_agents,
            obs_dim=obs_dim,
            obs_cardinality=cardinality,
            horizon=config.horizon,
            gamma=config.gamma,
            num_envs=num_envs,
            device=device,
            seed=seed,
        )

    def _build_tables(self, device) -> None:
        m, cells = self.m, self.m * self.m
        xy = torch.stack(torch.meshgrid(torch.arange(m), torch.arange(m), indexing="ij"), -1).reshape(cells, 2)
        moves = torch.tensor(MOVES)
        # outcome 0: intended move; 1 and 2: the two perpendicular slips (none for "stay")
        perpendicular = moves.flip(-1)
        outcomes = torch.stack([moves, perpendicular, -perpendicular], 1)  # [5 actions, 3 outcomes, 2]
        dest = xy.view(cells, 1, 1, 2) + outcomes  # [cells, 5, 3, 2]
        dest = dest.remainder(m) if self.config.wrap else dest.clamp(0, m - 1)
        self._next_cell = (dest[..., 0] * m + dest[..., 1]).reshape(-1).to(device)  # [cells·5·3]
        self.xy = xy.to(device)
        if self.config.one_hot:
            own, target = torch.eye(cells), torch.eye(cells + 1)[:, :cells]
        else:
            own = xy.float() / (m - 1)
            target = torch.cat([own, torch.full((1, 2), -1.0)])  # row ``cells`` = not seen
        self._own_features, self._target_features = own.to(device), target.to(device)

    @property
    def eval_metric_keys(self) -> tuple[str, ...]:
        return () if self.all_agents_on_target else ("eval_specialization",)

    def covered_targets(self) -> torch.Tensor:
        """[B, n] index of the (lowest-numbered) target each agent stood on after the last transition, −1 where
        none (read before any auto-reset: the cells are kept from ``_transition``)."""
        agents, targets = self._after_transition
        on = agents.unsqueeze(2) == targets.unsqueeze(1)  # [B, n, k]
        first = on.float().argmax(-1)
        return torch.where(on.any(-1), first, torch.full_like(first, -1))

    def positions(self) -> dict[str, torch.Tensor]:
        """Agent and target (x, y) coordinates, [B, n, 2] and [B, k, 2]."""
        return {"agents": self.xy[self.agents], "targets": self.xy[self.targets]}

    def state_tensors(self):
        return {"t": self.t, "agents": self.agents, "targets": self.targets}

    def _captured(self, agents: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        if self.all_agents_on_target:  # MAST: every agent on the (single) target
            return (agents == targets[:, :1]).all(-1)
        return (agents.unsqueeze(2) == targets.unsqueeze(1)).any(1).all(-1)

    def _init_state(self, idx):
        n, k, cells = self.n_agents, self.k, self.m * self.m
        if idx is None:
            idx = torch.arange(self.batch_size[0], device=self.device)
        # Rejection sampling: redraw the episodes whose initial state is already a capture.
        while idx.numel():
            agents = self.randint(cells, idx.numel(), n, rows=idx)
            targets = self.randint(cells, idx.numel(), k, rows=idx)
            self.agents[idx] = agents
            self.targets[idx] = targets
            idx = idx[self._captured(agents, targets)]

    def _transition(self, action):
        B, n, k = self.batch_size[0], self.n_agents, self.k
        u = self.rand(B, n + k)
        noise = self.config.agent_noise
        slip = (u[:, :n] < noise).long() + (u[:, :n] < 0.5 * noise).long()  # 0 none, 1 or 2 perpendicular
        self.agents = self._next_cell[(self.agents * 5 + action) * 3 + slip]
        caught_first = self._captured(self.agents, self.targets) if self.config.capture_before_target_moves else None
        before = self.targets
        if self.config.target_avoids_agents:
            dest = self._next_cell[(self.targets.unsqueeze(-1) * 5 + torch.arange(5, device=self.device)) * 3]
            occupied = (dest.unsqueeze(-1) == self.agents.view(B, 1, 1, n)).any(-1)  # [B, k, 5]
            score = self.rand(B, k, 5) + (~occupied).float()
            self.targets = dest.gather(-1, score.argmax(-1, keepdim=True)).squeeze(-1)
        else:
            target_move = (u[:, n:] * 5).long().clamp_(max=4)
            self.targets = self._next_cell[(self.targets * 5 + target_move) * 3]
        if caught_first is not None:  # a captured target stays where it was caught
            self.targets = torch.where(caught_first.unsqueeze(-1), before, self.targets)
            captured = caught_first | self._captured(self.agents, self.targets)
        else:
            captured = self._captured(self.agents, self.targets)
        if not self.all_agents_on_target:  # MAMT keeps the cells for covered_targets (resets write in place)
            self._after_transition = (self.agents.clone(), self.targets.clone())
        return captured.float(), captured, captured

    def _observe(self, idx=None):
        k, cells = self.k, self.m * self.m
        agents, targets = (self.agents, self.targets) if idx is None else (self.agents[idx], self.targets[idx])
        B, n = agents.shape
        seen = self.rand(B, n, k, rows=idx) >= self.config.flicker
        target_index = targets.unsqueeze(1).expand(B, n, k).masked_fill(~seen, cells)  # ``cells`` = not seen
        index = agents.clone()
        for j in range(k):  # k is small; a reduction over a size-1 dim is slower than this loop
            index += target_index[..., j] * (cells * (cells + 1) ** j)
        obs = torch.cat(
            [self._own_features[agents], self._target_features[target_index].reshape(B, n, -1)], -1
        )
        return obs, index
