"""Explicit Dec-POMDP models (docs/SPEC.md §2.8): a problem's tensors, and the published problems DecTL ships.

A model is its tensors — initial belief b₀[S], transition T[S, A, S′], observation O[A, S′, Ω] and reward R[S, A]
over *joint* actions A = Π|Aᵢ| and joint observations Ω = Π|Ωᵢ| (mixed radix, the first agent's index most
significant, as in the ``.dpomdp`` format) — with the discount, and whether the problem is finite-horizon or
infinite-horizon discounted. The problems are typed from their published definitions: Dec-Tiger (Nair et al.
2003) and the recycling robots (Amato, Bernstein & Zilberstein, UAI 2007).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dectl.schema import ConfigError

PROBABILITY_TOLERANCE = 1e-6
"""How far a distribution of a model may sum from 1."""


@dataclass
class ExplicitModel:
    """A Dec-POMDP's tensors (float64) over joint actions and joint observations (module docstring)."""

    b0: torch.Tensor
    """[S] initial state distribution."""
    T: torch.Tensor
    """[S, A, S′] P(s′ | s, a)."""
    O: torch.Tensor  # noqa: E741 - the thesis's name
    """[A, S′, Ω] P(o | a, s′)."""
    R: torch.Tensor
    """[S, A] expected immediate team reward."""
    n_actions: tuple[int, ...]
    n_obs: tuple[int, ...]
    gamma: float
    finite: bool
    """Finite-horizon (the episode ends after ``horizon`` steps) or infinite-horizon discounted."""
    horizon: int
    states: tuple[str, ...] = ()
    actions: tuple[tuple[str, ...], ...] = ()
    observations: tuple[tuple[str, ...], ...] = ()

    @property
    def n_agents(self) -> int:
        return len(self.n_actions)

    @property
    def n_states(self) -> int:
        return self.b0.shape[0]

    def joint_index(self, parts: torch.Tensor, sizes: tuple[int, ...]) -> torch.Tensor:
        """[..., n] per-agent indices → [...] joint index (the first agent most significant)."""
        return (parts * torch.tensor(strides(sizes), device=parts.device)).sum(-1)

    def check(self, where: str = "the model") -> None:
        """ConfigError where a distribution does not sum to 1 or a probability is negative."""
        S, A, W = self.n_states, math.prod(self.n_actions), math.prod(self.n_obs)
        shapes = {"b0": (S,), "T": (S, A, S), "O": (A, S, W), "R": (S, A)}
        for key, shape in shapes.items():
            if tuple(getattr(self, key).shape) != shape:
                raise ConfigError(f"{where}: {key} has shape {tuple(getattr(self, key).shape)}, expected {shape}.")
        for key, dist in (("start", self.b0), ("T", self.T), ("O", self.O)):
            if (dist < 0).any():
                raise ConfigError(f"{where}: {key} holds a negative probability.")
            sums = dist.sum(-1)
            bad = ((sums - 1).abs() > PROBABILITY_TOLERANCE).nonzero()
            if len(bad):
                raise ConfigError(f"{where}: the {key} distribution at index {tuple(bad[0].tolist())} sums to "
                                  f"{float(sums[tuple(bad[0])]):.6g}, not 1.")


def strides(sizes: tuple[int, ...]) -> list[int]:
    """Mixed-radix place values, the first position most significant."""
    out = [1] * len(sizes)
    for i in range(len(sizes) - 2, -1, -1):
        out[i] = out[i + 1] * sizes[i + 1]
    return out


def joint_parts(index: torch.Tensor, sizes: tuple[int, ...]) -> torch.Tensor:
    """[...] joint index → [..., n] per-agent indices."""
    parts = []
    for stride, size in zip(strides(sizes), sizes, strict=True):
        parts.append(torch.div(index, stride, rounding_mode="floor") % size)
    return torch.stack(parts, -1)


# ---------------------------------------------------------------------------------------------- published problems
def dectiger(listen_accuracy: float = 0.85) -> tuple[torch.Tensor, ...]:
    """Dec-Tiger: the tiger behind the left (state 0) or right (1) door; actions listen, open-left, open-right.
    Both listening keeps the state and each agent hears the tiger's side with ``listen_accuracy``, independently;
    any opening resets the tiger uniformly and both hear uniform noise. Rewards: both listen −2; both open the
    tiger's door −50, both the other door +20; different doors −100; one opens the tiger's door while the other
    listens −101, the other door while the other listens +9."""
    S, A, W = 2, 9, 4
    b0 = torch.full((S,), 0.5, dtype=torch.float64)
    T = torch.full((S, A, S), 0.5, dtype=torch.float64)
    O = torch.full((A, S, W), 0.25, dtype=torch.float64)  # noqa: E741
    T[:, 0] = torch.eye(S, dtype=torch.float64)
    p = listen_accuracy
    for tiger in range(S):
        for o1 in range(2):
            for o2 in range(2):
                O[0, tiger, o1 * 2 + o2] = (p if o1 == tiger else 1 - p) * (p if o2 == tiger else 1 - p)
    R = torch.zeros(S, A, dtype=torch.float64)
    for tiger in range(S):
        door = 1 + tiger  # opening the tiger's door
        for a1 in range(3):
            for a2 in range(3):
                opened = [a for a in (a1, a2) if a != 0]
                if not opened:
                    r = -2.0
                elif len(opened) == 2 and a1 != a2:
                    r = -100.0
                elif len(opened) == 2:
                    r = -50.0 if a1 == door else 20.0
                else:
                    r = -101.0 if opened[0] == door else 9.0
                R[tiger, a1 * 3 + a2] = r
    return b0, T, O, R


RECYCLING_BATTERY = (((1.0, 0.0), (0.7, 0.3), (0.5, 0.5)),  # from high: recharge, search small, search big
                     ((1.0, 0.0), (0.2, 0.8), (0.3, 0.7)))  # from low
"""P(high, low next | own battery, own action) of one robot of the recycling problem."""
RECYCLING_REWARD = (  # R[s][a1][a2]; s = 2·(robot 1 low) + (robot 2 low)
    ((0.0, 2.0, 0.0), (2.0, 4.0, 2.0), (0.0, 2.0, 5.0)),
    ((0.0, -0.4, -3.0), (2.0, 1.2, -1.6), (0.0, -0.4, 0.5)),
    ((0.0, 2.0, 0.0), (-0.4, 1.2, -0.4), (-3.0, -1.6, 0.5)),
    ((0.0, -0.4, -3.0), (-0.4, -1.44, -3.88), (-3.0, -3.88, -3.55)),
)


def recycling() -> tuple[torch.Tensor, ...]:
    """The recycling robots: two robots, each with a high or low battery (state 2·low₁ + low₂, both high at start),
    observe their own battery; actions recharge, search for a small can, search for the big can (worth most when
    both search for it together). The batteries move independently given the robots' own actions
    (:data:`RECYCLING_BATTERY`); the team reward is :data:`RECYCLING_REWARD`."""
    S, A, W = 4, 9, 4
    b0 = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    battery = torch.tensor(RECYCLING_BATTERY, dtype=torch.float64)  # [level, action, next level]
    T = torch.zeros(S, A, S, dtype=torch.float64)
    O = torch.zeros(A, S, W, dtype=torch.float64)  # noqa: E741
    R = torch.tensor(RECYCLING_REWARD, dtype=torch.float64).reshape(S, A)
    for s in range(S):
        l1, l2 = divmod(s, 2)
        for a1 in range(3):
            for a2 in range(3):
                T[s, a1 * 3 + a2] = torch.outer(battery[l1, a1], battery[l2, a2]).reshape(-1)
    for s2 in range(S):
        O[:, s2, s2] = 1.0  # each robot observes its own battery: joint observation (low₁, low₂) = s′
    return b0, T, O, R
