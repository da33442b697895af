"""The team of task-level learners that a teaching algorithm trains (docs/SPEC.md §3.4–3.5), as the advising
protocol, the heuristic advisers, LeCTR's meta-observations and meta-rewards and the teaching algorithms see it.

Two kinds of team implement :class:`Team`: tabular learners, one per agent and each keyed by its own observation
index (``algorithms/tabular/team.py``), and one deep recurrent team whose values are read at recurrent states the
step's TensorDict carries (``algorithms/recurrent/task_learners.py``). A team trains ``sessions`` independent
instances at once: episode b of a batch belongs to session b // (B / sessions).

Per step, in order: ``act`` (once, before any value is read: a recurrent team observes the step there), the values
``values(agent, of, obs)``, the environment step, ``stage`` and ``td_errors`` around ``learn`` (what LeCTR's
meta-rewards measure), ``next_values`` at the step's next observations (or those the next step starts from).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite

from algorithms.learners.task_learner import TaskLearner
from envs.base import GROUP


def observation_index(td: TensorDictBase) -> torch.Tensor:
    """[B, n] the agents' observation indices — what ``Team.values`` is keyed by — or zeros where the domain has none
    (continuous observations: a recurrent team reads its states instead)."""
    index = td.get((GROUP, "observation_index"), None)
    if index is not None:
        return index
    return torch.zeros(td.get((GROUP, "observation")).shape[:2], dtype=torch.long, device=td.device)


@runtime_checkable
class Team(Protocol):
    """The team's learners over its sessions; see the module docstring."""

    learners: list[TaskLearner]
    """Per agent: its observation and action counts, frames and the AdHoc advisers' confidence."""

    @property
    def epsilon(self) -> float:
        """The exploration rate of the team's acting (NaN where no learner explores by ε)."""

    def act(self, td: TensorDictBase, explore: bool) -> torch.Tensor:
        """[B, n] each agent's own action at this step (ε-greedy when ``explore``, else greedy)."""

    def values(self, agent: int, of: int, obs: torch.Tensor) -> torch.Tensor:
        """[B, A_agent] agent's values at agent ``of``'s current observation, ``obs`` [B] being its index in agent's
        observation space: a tabular learner reads the index, a recurrent one its state over ``of``'s observations
        so far. A teacher j's Q_T(o_S) of student i is ``values(j, i, ·)``."""

    def next_values(self, td: TensorDictBase, following: TensorDictBase | None = None
                    ) -> Callable[[int, int], torch.Tensor]:
        """``(agent, of) -> [B, A_agent]``: the values as ``values`` gives them, at the step's next observations
        (``td["next"]``, after the environment step) or, given ``following`` (the TensorDict the next step starts
        from), at its observations: where an episode ended, the reset's first observation of the next one."""

    def stage(self, td: TensorDictBase) -> None:
        """Keep the step's transition (after the environment step) for ``td_errors``."""

    def td_errors(self) -> torch.Tensor:
        """[B, n] δ of the staged transition of each agent's own stream under the current values (no update)."""

    def learn(self, td: TensorDictBase) -> float:
        """Every agent learns from its own transition of the step; the mean |δ| (before the update)."""

    def output_spec(self, spec: Composite, batch: int) -> Composite:
        """``spec`` with what ``act`` writes into the step besides actions (a recurrent team's states)."""

    def restart_episodes(self) -> None:
        """The environment starts new episodes in every slot: forget what was kept of the unfinished ones."""

    def state_dict(self) -> Any:
        """Everything resuming needs."""

    def load_state_dict(self, state: Any) -> None:
        """Continue from ``state_dict()``'s value."""
