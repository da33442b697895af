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


def macro_action_table() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per (place, action, heavy cleared, light cleared), flattened in that order: the macro-action's steps without
    a slip, the place it ends at, and whether it is a walk (which may slip) — the module docstring's rules."""
    steps, destination, walks = [], [], []
    for place in (S, H, L, G):
        for action in range(4):
            for heavy in (0, 1):
                for light in (0, 1):
                    if place == G:  # arrived: stays and waits
                        step, where, walk = 0, G, 0
                    elif action in (GO_HEAVY, GO_LIGHT):
                        target = H if action == GO_HEAVY else L
                        distance = DISTANCE[place][target]
                        step, where, walk = (1, place, 0) if distance == 0 else (distance, target, 1)
                    elif action == GO_GOAL and (heavy or light):
                        routes = ([DISTANCE[place][H] + THROUGH_HEAVY] if heavy else []) + \
                                 ([DISTANCE[place][L] + THROUGH_LIGHT] if light else [])
                        step, where, walk = min(routes), G, 1
                    else:  # a push, or no cleared gap to walk through
                        step, where, walk = 1, place, 0
                    steps.append(step)
                    destination.append(where)
                    walks.append(walk)
    return torch.tensor(steps), torch.tensor(destination), torch.tensor(walks)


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
        self.base_steps, self.destination, self.walks = (t.to(dev) for t in macro_action_table())
        self.first_seen = torch.tensor([0, 2, 4, 1], device=dev)  # S, H (blocked), L (blocked), G
        self.reads_gap = torch.tensor([0, 1, 1, 0], device=dev)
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
        place = self.place
        key = ((place * 4 + action) * 2 + self.heavy.long().unsqueeze(-1)) * 2 + self.light.long().unsqueeze(-1)
        u = self.rand(B, 5)  # two slips, the heavy push, two light pushes
        steps = self.base_steps[key] + (u[:, :2] < c.slip).long() * self.walks[key]
        pushing_here = action == PUSH
        self.heavy = self.heavy | ((pushing_here & (place == H)).all(-1) & (u[:, 2] < c.heavy_push))
        self.light = self.light | (pushing_here & (place == L) & (u[:, 3:] < c.light_push)).any(-1)
        self.place = self.destination[key]
        spent = torch.minimum(steps.max(-1).values.clamp(min=1), c.horizon - self.elapsed)
        self.elapsed = self.elapsed + spent
        self.duration = spent.float()
        arrived = (self.place == G).all(-1)
        wrong = (self.rand(B, 2) < c.obs_noise).long()
        gap = torch.where(self.place == H, self.heavy.long().unsqueeze(-1), self.light.long().unsqueeze(-1))
        self.seen = self.first_seen[self.place] + self.reads_gap[self.place] * (gap ^ wrong)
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
