"""Navigation among movable obstacles with macro-actions (``env=namo``, docs/SPEC.md §2.9) — DecTL's own definition.

The thesis evaluates entropy injection on a macro-action NAMO benchmark whose definition is not public; this domain
keeps what is known (2 agents, a 6 × 6 grid, horizon 25, one obstacle that needs both agents, −25 the floor) and
is DecTL's otherwise. A wall splits the grid; two gaps lead to the goal: a short one blocked by a *heavy* obstacle
that moves only when both agents push it together, and a long one blocked by a *light* obstacle that one agent can
push. The places an agent can be are start S, before the heavy gap H, before the light gap L, and the goal G; the
navigation times between them are cells on the grid (:data:`DISTANCE`: S→H 2, S→L 4, H↔L 3, through the heavy gap
to G 3, through the light gap 4).

Macro-actions (each agent): ``go_heavy``, ``go_light`` (walk to H or L; 1 step where already there), ``push`` (1
step; the heavy obstacle clears with probability ``heavy_push`` when both agents stand at H and push in the same
epoch, the light one with probability ``light_push`` per agent pushing at L), ``go_goal`` (walk to G through the
nearest cleared gap from where the agent is; 1 step and no move when none is cleared). Every walk takes one more
step with probability ``slip``. An agent at G stays there. Epochs are synchronous: an epoch lasts as long as the
longer of the two macro-actions (the other agent waits), its ``duration`` (steps) is a step entry, and the team is
rewarded −1 per step; the episode ends (success) when both agents are at G, or after ``horizon`` steps (truncated,
the last epoch's reward cut to the steps left), so −horizon is the floor. γ = 1 by default; a γ < 1 discounts per
step, at the epochs (γ^(steps before the epoch)).

Each agent observes, after each epoch, where it is and — at H or L — whether that gap's obstacle is cleared, read
wrongly with probability ``obs_noise``: six observations (S, G, H-blocked, H-clear, L-blocked, L-clear), plus the
start symbol before the first epoch. The short route (both to H, both push, both to G: 6 steps) needs the agents to
coordinate; the light route (about 10 steps) does not, and is the trap an early-converging search falls into.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch

from dectl.schema import param, prob
from envs.base import BatchedDecPOMDP
from envs.explicit import alias_tables

S, H, L, G = range(4)
GO_HEAVY, GO_LIGHT, PUSH, GO_GOAL = range(4)
ACTIONS = ("go_heavy", "go_light", "push", "go_goal")
OBSERVATIONS = ("start", "goal", "heavy_blocked", "heavy_clear", "light_blocked", "light_clear")
DISTANCE = ((0, 2, 4), (2, 0, 3), (4, 3, 0))
"""Steps between S, H and L."""
THROUGH_HEAVY, THROUGH_LIGHT = 3, 4
"""Steps from H (L) through the heavy (light) gap to G."""


@dataclass
class NamoConfig:
    """Macro-action NAMO (docs/SPEC.md §2.9; DecTL's definition)."""

    name: str = param("namo", "environment name")
    horizon: int = param(25, "steps (not epochs) before the episode is cut", ge=1)
    heavy_push: float = prob(0.9, "probability that both agents pushing at H clear the heavy obstacle")
    light_push: float = prob(0.7, "probability that one agent pushing at L clears the light obstacle")
    slip: float = prob(0.2, "probability that a walk takes one step more")
    obs_noise: float = prob(0.1, "probability that an agent at H or L reads the obstacle's state wrongly")
    gamma: float = param(1.0, "discount per step (applied at the epochs: γ^(steps elapsed))", gt=0.0, le=1.0)


def macro_action(place: int, action: int, heavy: bool, light: bool) -> tuple[int, int, bool]:
    """One agent's macro-action by the module docstring's rules: (steps without a slip, the place it ends at,
    whether it is a walk, which may slip)."""
    if place == G:  # arrived: stays and waits
        return 0, G, False
    if action in (GO_HEAVY, GO_LIGHT):
        target = H if action == GO_HEAVY else L
        distance = DISTANCE[place][target]
        return (1, place, False) if distance == 0 else (distance, target, True)
    if action == GO_GOAL and (heavy or light):
        routes = ([DISTANCE[place][H] + THROUGH_HEAVY] if heavy else []) + \
                 ([DISTANCE[place][L] + THROUGH_LIGHT] if light else [])
        return min(routes), G, True
    return 1, place, False  # a push, or no cleared gap to walk through


def encode(places: tuple[int, int], heavy: bool, light: bool) -> int:
    """The episode's state as one number: both places and both obstacles."""
    return ((places[0] * 4 + places[1]) * 2 + int(heavy)) * 2 + int(light)


def compiled_dynamics(config: NamoConfig) -> dict[str, torch.Tensor]:
    """The rules compiled into tables over the 64 states × 16 joint actions (rows) and their 32 outcomes (two slips,
    the heavy push, two light pushes): each outcome's probability, next state and epoch length (steps, ≥ 1), and
    per state and pair of misreadings the agents' observations — so a step is a few table lookups. Compiled once per
    set of probabilities."""
    return _compiled(config.slip, config.heavy_push, config.light_push)


@functools.lru_cache(maxsize=8)
def _compiled(slip: float, heavy_push: float, light_push: float) -> dict[str, torch.Tensor]:
    chance = (slip, slip, heavy_push, light_push, light_push)  # slip₀, slip₁, the heavy push, light push₀, ₁
    bits = [[(outcome >> k) & 1 for k in range(5)] for outcome in range(32)]
    odds = [math.prod(c if b else 1 - c for b, c in zip(row, chance, strict=True)) for row in bits]
    probs, following, epoch = [], [], []
    for code in range(64):
        p0, p1, heavy, light = code // 16, (code // 4) % 4, bool((code // 2) % 2), bool(code % 2)
        for a0 in range(4):
            for a1 in range(4):
                moves = [macro_action(p, a, heavy, light) for p, a in ((p0, a0), (p1, a1))]
                for outcome in range(32):
                    bit = bits[outcome]
                    steps = [m[0] + (bit[i] if m[2] else 0) for i, m in enumerate(moves)]
                    cleared_heavy = heavy or (a0 == a1 == PUSH and p0 == p1 == H and bit[2] == 1)
                    cleared_light = light or (a0 == PUSH and p0 == L and bit[3] == 1) or \
                        (a1 == PUSH and p1 == L and bit[4] == 1)
                    probs.append(odds[outcome])
                    following.append(encode((moves[0][1], moves[1][1]), cleared_heavy, cleared_light))
                    epoch.append(max(max(steps), 1))
    seen = torch.zeros(64 * 4, 2, dtype=torch.long)
    for code in range(64):
        places, heavy, light = (code // 16, (code // 4) % 4), (code // 2) % 2, code % 2
        for wrong in range(4):
            for i, place in enumerate(places):
                flip = (wrong >> (1 - i)) & 1
                seen[code * 4 + wrong, i] = {S: 0, G: 1, H: 2 + (heavy ^ flip), L: 4 + (light ^ flip)}[place]
    keep, alias = alias_tables(torch.tensor(probs, dtype=torch.float64).view(64 * 16, 32))
    arrived = torch.tensor([code // 16 == G and (code // 4) % 4 == G for code in range(64)])
    return {"keep": keep.reshape(-1), "alias": alias.reshape(-1), "following": torch.tensor(following),
            "epoch": torch.tensor(epoch), "seen": seen, "arrived": arrived}


class NamoEnv(BatchedDecPOMDP):
    """B episodes of macro-action NAMO (module docstring)."""

    step_info = {"duration": torch.float32}
    discount_steps = "duration"

    def __init__(self, config: NamoConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        dev = torch.device(device)
        self.tables = {k: v.to(dev) for k, v in compiled_dynamics(config).items()}
        self.keep = self.tables["keep"].float()
        self.code = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.elapsed = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.seen = torch.full((num_envs, 2), len(OBSERVATIONS), dtype=torch.long, device=dev)
        self.duration = torch.zeros(num_envs, device=dev)
        super().__init__(n_agents=2, n_actions=(4, 4), obs_dim=len(OBSERVATIONS) + 1,
                         obs_cardinality=len(OBSERVATIONS) + 1, horizon=config.horizon, gamma=config.gamma, num_envs=num_envs,
                         device=dev, seed=seed)

    @property
    def place(self) -> torch.Tensor:
        """[B, 2] where each agent is (S, H, L, G = 0..3)."""
        return torch.stack([self.code // 16, (self.code // 4) % 4], -1)

    @property
    def heavy(self) -> torch.Tensor:
        return (self.code // 2) % 2 == 1

    @property
    def light(self) -> torch.Tensor:
        return self.code % 2 == 1

    def state_tensors(self):
        return {"t": self.t, "code": self.code, "elapsed": self.elapsed, "seen": self.seen, "duration": self.duration}

    def step_values(self, reset):
        return {"duration": torch.zeros_like(self.duration) if reset else self.duration}

    def _init_state(self, idx):
        rows = slice(None) if idx is None else idx
        self.code[rows] = encode((S, S), False, False)
        self.elapsed[rows] = 0
        self.seen[rows] = len(OBSERVATIONS)

    def _transition(self, action):
        c, B, tables = self.config, self.batch_size[0], self.tables
        row = self.code * 16 + action[:, 0] * 4 + action[:, 1]
        u = self.rand(B) * 32
        column = u.long().clamp_(max=31)
        slot = row * 32 + column
        outcome = row * 32 + torch.where(u - column < self.keep[slot], column, tables["alias"][slot])
        self.code = tables["following"][outcome]
        spent = torch.minimum(tables["epoch"][outcome], c.horizon - self.elapsed)
        self.elapsed = self.elapsed + spent
        self.duration = spent.float()
        wrong = (self.rand(B, 2) < c.obs_noise).long()
        self.seen = tables["seen"][self.code * 4 + wrong[:, 0] * 2 + wrong[:, 1]]
        arrived = tables["arrived"][self.code]
        return -self.duration, arrived, arrived, (self.elapsed >= c.horizon) & ~arrived

    def observation_index(self):
        return self.seen.clone()

    def _observe(self, idx=None):
        seen = self.seen.clone() if idx is None else self.seen[idx]
        return torch.nn.functional.one_hot(seen, self.info.obs_dim).float(), seen

    def positions(self) -> dict[str, torch.Tensor]:
        """The agents' places on a 6 × 6 sketch of the grid (S (0, 0), H (2, 2), L (2, 5), G (5, 5))."""
        cells = torch.tensor([[0, 0], [2, 2], [2, 5], [5, 5]], device=self.device)
        return {"agents": cells[self.place], "goals": cells[G].expand(self.batch_size[0], 1, 2)}
