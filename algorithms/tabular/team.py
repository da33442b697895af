"""A team of tabular learners, one per agent (docs/SPEC.md §3.4–3.5): the :class:`~algorithms.learners.team.Team`
of ``algo=iql`` and of the teaching algorithms with tabular kinds (which may differ between agents).

Each agent acts, is valued and learns at its own observation index; a teacher's values at a student's observation
are its own table's row for that index (``values(agent, of, obs)`` reads ``obs`` alone).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite

from algorithms.learners.team import observation_index
from algorithms.tabular.learners import TabularLearner
from envs.base import GROUP


def transitions(td: TensorDictBase, n_agents: int) -> list[tuple[torch.Tensor, ...]]:
    """Each agent's (obs, action, reward, next_obs, terminated) of one step of the batch, [B] each."""
    obs, action = td.get((GROUP, "observation_index")), td.get((GROUP, "action"))
    nxt = td.get("next")
    next_obs = nxt.get((GROUP, "observation_index"))
    reward, terminated = nxt.get((GROUP, "reward"))[..., 0], nxt.get((GROUP, "terminated"))[..., 0]
    return [(obs[:, i], action[:, i], reward[:, i], next_obs[:, i], terminated[:, i]) for i in range(n_agents)]


class TabularTeam:
    """The agents' tabular ``learners``, in agent order."""

    def __init__(self, learners: list[TabularLearner]):
        self.learners = learners
        self._staged: list[tuple[torch.Tensor, ...]] = []

    @property
    def epsilon(self) -> float:
        eps = [lrn.epsilon for lrn in self.learners if hasattr(lrn, "epsilon")]  # an actor-critic has none
        return eps[0] if eps else float("nan")

    def act(self, td: TensorDictBase, explore: bool) -> torch.Tensor:
        index = observation_index(td)
        return torch.stack([lrn.act(index[:, i], explore) for i, lrn in enumerate(self.learners)], 1)

    def values(self, agent: int, of: int, obs: torch.Tensor) -> torch.Tensor:
        return self.learners[agent].q_values(obs)

    def next_values(self, td: TensorDictBase, following: TensorDictBase | None = None
                    ) -> Callable[[int, int], torch.Tensor]:
        index = observation_index(td.get("next") if following is None else following)
        return lambda agent, of: self.learners[agent].q_values(index[:, of])

    def stage(self, td: TensorDictBase) -> None:
        self._staged = transitions(td, len(self.learners))

    def td_errors(self) -> torch.Tensor:
        return torch.stack([lrn.td_error(*t) for lrn, t in zip(self.learners, self._staged, strict=True)], 1)

    def learn(self, td: TensorDictBase) -> float:
        deltas = [lrn.update(*t) for lrn, t in zip(self.learners, transitions(td, len(self.learners)), strict=True)]
        return float(torch.stack(deltas).mean())

    def output_spec(self, spec: Composite, batch: int) -> Composite:
        return spec

    def restart_episodes(self) -> None:
        pass  # a step's transition is all a tabular learner keeps

    def state_dict(self) -> list[dict]:
        return [lrn.state_dict() for lrn in self.learners]

    def load_state_dict(self, state: list[dict]) -> None:
        for lrn, s in zip(self.learners, state, strict=True):
            lrn.load_state_dict(s)
