"""What an environment may offer beyond the :class:`~envs.base.BatchedDecPOMDP` contract, declared as protocols.

The runtime, the evaluators, the loggers and the teaching algorithms ask ``isinstance(env, Protocol)`` instead of
probing attribute names, so a domain learns here what implementing a method unlocks:

| protocol | methods | unlocks |
|---|---|---|
| :class:`HasOptimalActions` | ``optimal_actions()`` | LeCTR's ``fixed_advice`` control and the advice-agreement diagnostics |
| :class:`HasTaskFamily` | ``family``, ``assign_tasks(task)`` | a task drawn per teaching session (docs/SPEC.md §2.5) |
| :class:`StratifiesEvaluation` | ``stratify()``, ``task``, ``task_labels`` | per-task evaluation metrics (``env=multitask``) |
| :class:`TracksTargets` | ``k``, ``covered_targets()`` | the specialization index (``eval_specialization``) |
| :class:`HasGridPositions` | ``positions()`` | the rerun logger's replay of a grid |
| :class:`HasPhysicsReplay` | ``replay()`` | the rerun logger's replay of physics bodies |
| :class:`HasRoadScene` | ``road_scene(rows)`` | the rerun logger's replay of roads and cars |
| :class:`RendersFrames` | ``render_frame(episode)`` | ``experiments/evaluate.py --video`` |
| :class:`RestartsEpisodes` | ``restart_episodes(salt)`` | resume of a simulator whose episodes cannot be checkpointed |
| :class:`HasExplicitModel` | ``model()`` | exact evaluation of finite-state controllers (docs/SPEC.md §3.7) |
| :class:`BoundedObservations` | ``observation_bounds()`` | a grid over the observations (``envs/discretize.py``), the PettingZoo view's box |

Each check is structural (``runtime_checkable``: the names exist), as duck typing was; the protocol is the
documentation of the signature.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch


@runtime_checkable
class HasOptimalActions(Protocol):
    def optimal_actions(self) -> torch.Tensor:
        """[B, n, A] bool, by action label: the actions of a time-optimal joint policy in each slot's task."""


@runtime_checkable
class HasTaskFamily(Protocol):
    family: Any
    """The domain's :class:`~envs.task_family.TaskFamily` (``family.active``: tasks are drawn per slot)."""

    def assign_tasks(self, task: dict[str, torch.Tensor]) -> None:
        """Give the batch slots these tasks (a draw of ``family``)."""


@runtime_checkable
class StratifiesEvaluation(Protocol):
    task: torch.Tensor
    """[B] int64: the task each slot plays."""
    task_labels: list[str]

    def stratify(self) -> None:
        """Let every task play an equal share of the batch's next episodes."""


@runtime_checkable
class TracksTargets(Protocol):
    k: int

    def covered_targets(self) -> torch.Tensor:
        """[B, n] int64: the target each agent stands on (−1: none)."""


@runtime_checkable
class HasGridPositions(Protocol):
    def positions(self) -> dict[str, torch.Tensor]:
        """Named groups of [B, m, 2] cell coordinates (agents, targets, goals)."""


@runtime_checkable
class HasPhysicsReplay(Protocol):
    def replay(self) -> list[dict[str, np.ndarray]]:
        """Per world, the bodies' positions and orientations."""


@runtime_checkable
class HasRoadScene(Protocol):
    def road_scene(self, rows: list[int]) -> list[dict[str, np.ndarray]]:
        """Per listed episode, the road's lanes and the cars' poses."""


@runtime_checkable
class RendersFrames(Protocol):
    def render_frame(self, episode: int = 0) -> np.ndarray | None:
        """An RGB frame [H, W, 3] uint8 of one episode (None where rendering is unavailable)."""


@runtime_checkable
class RestartsEpisodes(Protocol):
    def restart_episodes(self, salt: int) -> None:
        """Start new episodes in every slot, seeded from the run's seed and ``salt``."""


@runtime_checkable
class HasExplicitModel(Protocol):
    def model(self) -> Any:
        """The domain's tensors (initial belief, transition, observation and reward functions)."""


@runtime_checkable
class BoundedObservations(Protocol):
    def observation_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low [obs_dim], high [obs_dim]): the box every observation lies in."""
