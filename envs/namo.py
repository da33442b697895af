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
the last epoch's reward cut to the steps left), so −horizon is the floor. γ = 1.

Each agent observes, after each epoch, where it is and — at H or L — whether that gap's obstacle is cleared, read
wrongly with probability ``obs_noise``: six observations (S, G, H-blocked, H-clear, L-blocked, L-clear), plus the
start symbol before the first epoch. The short route (both to H, both push, both to G: 6 steps) needs the agents to
coordinate; the light route (about 10 steps) does not, and is the trap an early-converging search falls into.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dectl.schema import param, prob
from envs.base import BatchedDecPOMDP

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


class NamoEnv(BatchedDecPOMDP):
    """B episodes of macro-action NAMO (module docstring)."""

    step_info = {"duration": torch.float32}
    discount_steps = "duration"

    def __init__(self, config: NamoConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        dev = torch.device(device)
        self.place = torch.zeros(num_envs, 2, dtype=torch.long, device=dev)
        self.heavy = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self.light = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self.elapsed = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.seen = torch.full((num_envs, 2), len(OBSERVATIONS), dtype=torch.long, device=dev)
        self.duration = torch.zeros(num_envs, device=dev)
        self.distance = torch.tensor(DISTANCE, device=dev)
        super().__init__(n_agents=2, n_actions=(4, 4), obs_dim=len(OBSERVATIONS) + 1,
                         obs_cardinality=len(OBSERVATIONS) + 1, horizon=config.horizon, gamma=1.0, num_envs=num_envs,
                         device=dev, seed=seed)

    def state_tensors(self):
        return {"t": self.t, "place": self.place, "heavy": self.heavy, "light": self.light, "elapsed": self.elapsed,
                "seen": self.seen, "duration": self.duration}

    def step_values(self, reset):
        return {"duration": torch.zeros_like(self.duration) if reset else self.duration}

    def _init_state(self, idx):
        rows = slice(None) if idx is None else idx
        self.place[rows] = S
        self.heavy[rows] = False
        self.light[rows] = False
        self.elapsed[rows] = 0
        self.seen[rows] = len(OBSERVATIONS)

    def _transition(self, action):
        c, B = self.config, self.batch_size[0]
        place, done_before = self.place, self.place == G
        slip = (self.rand(B, 2) < c.slip).long()
        # walks to H or L
        to = torch.where(action == GO_HEAVY, H, L)
        walk_there = self.distance[place.clamp(max=L), to]
        walking = (action == GO_HEAVY) | (action == GO_LIGHT)
        steps = torch.where(walking, torch.where(walk_there == 0, 1, walk_there + slip), 1)
        new_place = torch.where(walking, to, place)
        # walks to G through the nearest cleared gap (None cleared: one step, no move)
        via_heavy = self.distance[place.clamp(max=L), H] + THROUGH_HEAVY
        via_light = self.distance[place.clamp(max=L), L] + THROUGH_LIGHT
        big = torch.full_like(via_heavy, 10_000)
        route = torch.minimum(torch.where(self.heavy.unsqueeze(-1), via_heavy, big),
                              torch.where(self.light.unsqueeze(-1), via_light, big))
        reach = (action == GO_GOAL) & (route < 10_000)
        steps = torch.where(reach, route + slip, steps)
        new_place = torch.where(reach, G, new_place)
        # pushes from where the agents stand at the epoch's start
        pushing = action == PUSH
        both_heavy = (pushing & (place == H)).all(-1)
        light_pushes = pushing & (place == L)
        u = self.rand(B, 3)
        self.heavy = self.heavy | (both_heavy & (u[:, 0] < c.heavy_push))
        self.light = self.light | (light_pushes & (u[:, 1:] < c.light_push)).any(-1)
        # an agent at G stays and waits
        steps = torch.where(done_before, 0, steps)
        self.place = torch.where(done_before, G, new_place)
        epoch = steps.max(-1).values.clamp(min=1)
        left = c.horizon - self.elapsed
        spent = torch.minimum(epoch, left)
        self.elapsed = self.elapsed + spent
        self.duration = spent.float()
        arrived = (self.place == G).all(-1)
        out_of_time = (self.elapsed >= c.horizon) & ~arrived
        self._read(self.rand(B, 2) < c.obs_noise)
        return -spent.float(), arrived, arrived, out_of_time

    def _read(self, wrong: torch.Tensor) -> None:
        """Each agent's observation of where it is and, at a gap, of its obstacle (read wrongly where ``wrong``)."""
        place = self.place
        at_heavy = (self.heavy.unsqueeze(-1) ^ wrong).long()
        at_light = (self.light.unsqueeze(-1) ^ wrong).long()
        seen = torch.where(place == G, 1, 0)
        seen = torch.where(place == H, 2 + at_heavy, seen)
        self.seen = torch.where(place == L, 4 + at_light, seen)

    def _observe(self, idx=None):
        seen = self.seen.clone() if idx is None else self.seen[idx]
        return torch.nn.functional.one_hot(seen, self.info.obs_dim).float(), seen

    def positions(self) -> dict[str, torch.Tensor]:
        """The agents' places on a 6 × 6 sketch of the grid (S (0, 0), H (2, 2), L (2, 5), G (5, 5))."""
        cells = torch.tensor([[0, 0], [2, 2], [2, 5], [5, 5]], device=self.device)
        return {"agents": cells[self.place], "goals": cells[G].expand(self.batch_size[0], 1, 2)}
