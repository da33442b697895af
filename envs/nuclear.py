"""Nuclear contamination with asynchronous macro-actions (``env=nuclear``, docs/SPEC.md §2.10) — a Dec-POSMDP with
continuous observations, stepped per primitive time step.

From the thesis (ch. 4) and its ICRA 2017 paper: n = 3 robots; four macro-actions, ``navigate_base``,
``navigate_waste``, ``correct_position``, ``collect``; after each macro-action a robot observes a noisy (x, y) of
itself; durations are random with means between 1 and 4 time steps; every macro-action fails with probability 0.3;
robots start at the base B; ``navigate_base`` ends at a random point of B, ``navigate_waste`` at a random point of two
large waste regions L, which hold the small regions S where collection is possible (elsewhere it wastes time);
``correct_position`` re-samples the position inside S; a robot carrying waste must deposit it at the base before it
collects again; +1 per collection, γ = 0.9, horizon 40. The geometry is read off the paper's figure (observation
square [0, 5]²; B the disc of radius 0.4 at (0.5, 0.5); L the discs of radius 1.5 at (1.5, 3.5) and (3.5, 1.5); S
the discs of radius 0.55 with the same centres).

DecTL's where the paper is silent: ``navigate_base`` lands uniformly in B's area and deposits (carrying ← false);
``navigate_waste`` lands uniformly in one of the two L discs, each with probability ½; ``correct_position`` lands
uniformly in the S of the L disc the robot is in (the nearer centre's where the two L discs overlap) and does nothing
outside L; ``collect`` succeeds when the robot is inside an S disc and carries nothing (carrying ← true, the team
gets +1 at the step it completes). A failed macro-action spends its time and changes nothing. A macro-action of mean
m lasts 1 + Binomial(k, (m − 1)/k) steps, k = ⌈2(m − 1)⌉ (mean m, between 1 and 1 + k; for a half-integer m the
binomial's p is ½); ``fixed_durations`` makes it last round(m). Duration and failure are drawn when the macro-action
starts, the landing point and the observation noise when it ends. An observation is the true position plus
N(0, σ²) per coordinate, clipped to the square, held between the robot's decisions.

Stepping: one step is one primitive time step. The robots whose macro-action ended at the last step (all of them
after a reset) are the ones :meth:`NuclearEnv.decisions` flags; a step starts the given macro-action for them and
ignores the others' actions, whose macro-actions go on. The team reward of a step is the number of collections that
completed at it, so the standard per-step discount γᵗ is the Dec-POSMDP's; episodes are cut at the horizon (no
termination). ``success`` marks a step with a collection.

``discretize`` = d ≥ 1 gives the observation index of a uniform d × d grid over the square (``envs/discretize.py``)
for the discrete-observation methods; the float observation stays the continuous (x, y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dectl.schema import param, prob
from envs.base import BatchedDecPOMDP
from envs.discretize import grid_index
from envs.durations import Durations

NAVIGATE_BASE, NAVIGATE_WASTE, CORRECT_POSITION, COLLECT = range(4)
ACTIONS = ("navigate_base", "navigate_waste", "correct_position", "collect")
SIZE = 5.0
"""The observation square is [0, SIZE]²."""
BASE, BASE_RADIUS = (0.5, 0.5), 0.4
WASTE = ((1.5, 3.5), (3.5, 1.5))
"""Centres of the two waste regions (L and S discs)."""
LARGE_RADIUS, SMALL_RADIUS = 1.5, 0.55

_FAIL, _SITE, _RADIUS, _ANGLE, _NOISE_R, _NOISE_A, _DURATION = range(7)
"""The uniform draws of a step, [B, 7, n]: one of each per robot."""


@dataclass
class NuclearConfig:
    """Nuclear contamination with asynchronous macro-actions (docs/SPEC.md §2.10)."""

    name: str = param("nuclear", "environment name")
    agents: int = param(3, "number of robots", ge=1)
    horizon: int = param(40, "primitive time steps before the episode is cut", ge=1)
    gamma: float = param(0.9, "discount per primitive time step", gt=0.0, le=1.0)
    failure: float = prob(0.3, "probability that a macro-action fails (spends its time, changes nothing)")
    obs_noise: float = param(0.15, "standard deviation of each observed coordinate (DecTL's; the paper is silent)",
                             ge=0.0)
    navigate_base_time: float = param(3.0, "mean steps of navigate_base", ge=1.0, le=20.0)
    navigate_waste_time: float = param(3.0, "mean steps of navigate_waste", ge=1.0, le=20.0)
    correct_time: float = param(1.0, "mean steps of correct_position", ge=1.0, le=20.0)
    collect_time: float = param(2.0, "mean steps of collect", ge=1.0, le=20.0)
    fixed_durations: bool = param(False, "every macro-action lasts round(mean) steps (a deterministic control)")
    discretize: int = param(0, "observation index of a uniform d × d grid over the square (0: continuous, index 0)",
                            ge=0)


class NuclearEnv(BatchedDecPOMDP):
    """B episodes of the nuclear contamination domain (module docstring). Coordinates are held as separate [B, n]
    tensors (x, y; the observed ones likewise): elementwise work on them is several times faster than on [B, n, 2]."""

    asynchronous = True
    action_names = ACTIONS

    def __init__(self, config: NuclearConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        dev = torch.device(device)
        B, n = num_envs, config.agents
        means = torch.tensor([config.navigate_base_time, config.navigate_waste_time, config.correct_time,
                              config.collect_time], dtype=torch.float64)
        self.durations = Durations(means, config.fixed_durations, dev)
        self.radii = torch.tensor([BASE_RADIUS, LARGE_RADIUS, SMALL_RADIUS, 0.0], device=dev)  # by macro-action
        self.low, self.high = torch.zeros(2, device=dev), torch.full((2,), SIZE, device=dev)
        self.x, self.y = torch.zeros(B, n, device=dev), torch.zeros(B, n, device=dev)
        self.carrying = torch.zeros(B, n, dtype=torch.bool, device=dev)
        self.macro_action = torch.zeros(B, n, dtype=torch.long, device=dev)
        self.remaining = torch.zeros(B, n, dtype=torch.long, device=dev)
        self.fails = torch.zeros(B, n, dtype=torch.bool, device=dev)
        self.seen_x, self.seen_y = torch.zeros(B, n, device=dev), torch.zeros(B, n, device=dev)
        self.decide = torch.ones(B, n, dtype=torch.bool, device=dev)
        d = config.discretize
        super().__init__(n_agents=n, n_actions=(4,) * n, obs_dim=2, obs_cardinality=d * d if d else None,
                         horizon=config.horizon, gamma=config.gamma, num_envs=num_envs, device=dev, seed=seed)

    @property
    def position(self) -> torch.Tensor:
        """[B, n, 2] the robots' true positions (a copy)."""
        return torch.stack([self.x, self.y], -1)

    def place(self, position) -> None:
        """Put the robots at ``position`` (broadcast to [B, n, 2]; scripted tests and replays)."""
        position = torch.as_tensor(position, dtype=self.x.dtype, device=self.device).expand(*self.x.shape, 2)
        self.x.copy_(position[..., 0])
        self.y.copy_(position[..., 1])

    def state_tensors(self):
        return {"t": self.t, "x": self.x, "y": self.y, "carrying": self.carrying, "macro_action": self.macro_action,
                "remaining": self.remaining, "fails": self.fails, "seen_x": self.seen_x, "seen_y": self.seen_y,
                "decide": self.decide}

    def observation_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.low.clone(), self.high.clone()

    def decisions(self) -> torch.Tensor:
        return self.decide.clone()

    @staticmethod
    def _disc_points(cx, cy, radius, u_r, u_a):
        """Uniform points of discs (centre, radius) from two uniforms each."""
        r, a = radius * u_r.sqrt(), (2 * math.pi) * u_a
        return cx + r * a.cos(), cy + r * a.sin()

    def _noisy(self, x, y, u_r, u_a):
        """The observed position: Gaussian noise (Box–Muller from two uniforms), clipped to the square."""
        r, a = self.config.obs_noise * (-2 * torch.log1p(-u_r)).sqrt(), (2 * math.pi) * u_a
        return (x + r * a.cos()).clamp_(0.0, SIZE), (y + r * a.sin()).clamp_(0.0, SIZE)

    def _init_state(self, idx):
        rows = slice(None) if idx is None else idx
        k = self.batch_size[0] if idx is None else idx.numel()
        u = self.rand(k, 4, self.n_agents, rows=idx)
        x, y = self._disc_points(BASE[0], BASE[1], BASE_RADIUS, u[:, 0], u[:, 1])
        self.x[rows], self.y[rows] = x, y
        self.seen_x[rows], self.seen_y[rows] = self._noisy(x, y, u[:, 2], u[:, 3])
        self.carrying[rows] = False
        self.macro_action[rows] = NAVIGATE_BASE
        self.remaining[rows] = 0
        self.fails[rows] = False
        self.decide[rows] = True

    def _transition(self, action):
        B, n = self.batch_size[0], self.n_agents
        u = self.rand(B, _DURATION + 1, n).transpose(0, 1).contiguous()  # per column a contiguous [B, n]
        start = self.decide
        chosen = action.to(torch.long)
        steps = self.durations.draw(chosen, u[_DURATION])
        self.macro_action = ma = torch.where(start, chosen, self.macro_action)
        self.remaining = torch.where(start, steps, self.remaining) - 1
        self.fails = torch.where(start, u[_FAIL] < self.config.failure, self.fails)
        ends = self.remaining == 0
        works = ends & ~self.fails
        x, y = self.x, self.y
        (ax, ay), (bx, by) = WASTE
        to_a, to_b = (x - ax) ** 2 + (y - ay) ** 2, (x - bx) ** 2 + (y - by) ** 2
        near_b = to_b < to_a  # the nearer waste site (L and S discs)
        nearest = torch.minimum(to_a, to_b)
        in_large, in_small = nearest <= LARGE_RADIUS**2, nearest <= SMALL_RADIUS**2
        base = ma == NAVIGATE_BASE
        site_b = torch.where(ma == NAVIGATE_WASTE, u[_SITE] < 0.5, near_b)
        cx = torch.where(base, BASE[0], torch.where(site_b, bx, ax))
        cy = torch.where(base, BASE[1], torch.where(site_b, by, ay))
        lx, ly = self._disc_points(cx, cy, self.radii[ma], u[_RADIUS], u[_ANGLE])
        moves = works & ((ma <= NAVIGATE_WASTE) | ((ma == CORRECT_POSITION) & in_large))
        self.x, self.y = torch.where(moves, lx, x), torch.where(moves, ly, y)
        collected = works & (ma == COLLECT) & in_small & ~self.carrying
        self.carrying = (self.carrying | collected) & ~(works & base)
        sx, sy = self._noisy(self.x, self.y, u[_NOISE_R], u[_NOISE_A])
        self.seen_x, self.seen_y = torch.where(ends, sx, self.seen_x), torch.where(ends, sy, self.seen_y)
        self.decide = ends
        count = collected.sum(-1)
        return count.float(), torch.zeros(B, dtype=torch.bool, device=self.device), count > 0

    def observation(self):
        return torch.stack([self.seen_x, self.seen_y], -1)

    def observation_index(self):
        d = self.config.discretize
        if d == 0:
            return torch.zeros(self.seen_x.shape, dtype=torch.long, device=self.device)
        return grid_index(self.observation(), self.low, self.high, d)

    def _observe(self, idx=None):
        obs = self.observation()
        index = torch.zeros(obs.shape[:2], dtype=torch.long, device=self.device) if self.config.discretize == 0 \
            else grid_index(obs, self.low, self.high, self.config.discretize)
        return (obs, index) if idx is None else (obs[idx], index[idx])
