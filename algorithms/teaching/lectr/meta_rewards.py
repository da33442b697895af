"""LeCTR's meta-rewards (docs/SPEC.md §3.5): how much one step's (possibly advised) experience taught the students.

Each meta-reward is a pair of measurements around the task-level learners' update on the step's experience —
``before(step)`` ahead of it, ``after(step, before)`` once it is done — and neither updates a learner (JVG keeps its
last estimate of the team's return to difference against):

* ``veg`` — value estimation gain, 1[V̂_S after − V̂_S before > τ] with V̂_S(o) = max_a Q_S(o, a) at the student's
  observation, summed over students;
* ``jvg`` — joint value gain: the change of the team's greedy discounted return over the step, estimated by greedy
  rollouts from initial states (``rollout()`` [B]);
* ``qtr`` — Q-teaching reward: I_T(o_S, â) of every executed advice, with the teachers' values before the update;
* ``tdg`` — TD gain: |δ| before − |δ| after the update on that transition, summed over students.

The communication cost is subtracted by the caller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from algorithms.tabular.learners import TaskLearner
from algorithms.teaching.advising import AdviceStep, importance


@dataclass
class StepExperience:
    """One step of a batch of B sessions, as the meta-rewards see it."""

    learners: list[TaskLearner]
    obs: torch.Tensor  # [B, n] observation indices before the step
    intended: torch.Tensor  # [B, n] the students' intended actions
    advice: AdviceStep
    transitions: list[tuple[torch.Tensor, ...]]  # per agent (obs, action, reward, next_obs, terminated), [B] each


def veg_reward(value_before: torch.Tensor, value_after: torch.Tensor, threshold: float) -> torch.Tensor:
    """VEG: 1[V̂_S after − V̂_S before > τ]."""
    return (value_after - value_before > threshold).float()


def tdg_reward(td_before: torch.Tensor, td_after: torch.Tensor) -> torch.Tensor:
    """TDG: the reduction of the student's |TD error| on the experience."""
    return td_before - td_after


def qtr_reward(q_teacher: torch.Tensor, intended: torch.Tensor, advised: torch.Tensor) -> torch.Tensor:
    """QTR: I_T(o_S, â) where the teacher advised (â the student's intended action; the worst action if the
    teacher lacks it), 0 elsewhere."""
    common = q_teacher.shape[-1]
    imp = torch.where(intended < common, importance(q_teacher, intended.clamp(max=common - 1)),
                      importance(q_teacher))
    return imp * advised


def _values(step: StepExperience) -> list[torch.Tensor]:
    return [lrn.q_values(step.obs[:, i]).max(-1).values for i, lrn in enumerate(step.learners)]


class ValueEstimationGain:
    def __init__(self, threshold: float):
        self.threshold = threshold

    def before(self, step: StepExperience) -> list[torch.Tensor]:
        return _values(step)

    def after(self, step: StepExperience, before: list[torch.Tensor]) -> torch.Tensor:
        return sum(veg_reward(b, a, self.threshold) for b, a in zip(before, _values(step), strict=True))


class TDGain:
    @staticmethod
    def _td(step: StepExperience) -> list[torch.Tensor]:
        return [lrn.td_error(*t).abs() for lrn, t in zip(step.learners, step.transitions, strict=True)]

    def before(self, step: StepExperience) -> list[torch.Tensor]:
        return self._td(step)

    def after(self, step: StepExperience, before: list[torch.Tensor]) -> torch.Tensor:
        return sum(tdg_reward(b, a) for b, a in zip(before, self._td(step), strict=True))


class QTeachingReward:
    def before(self, step: StepExperience) -> torch.Tensor:
        learners, obs = step.learners, step.obs
        reward = torch.zeros(obs.shape[0], device=obs.device)
        for i, student in enumerate(learners):
            for j, teacher in enumerate(learners):
                if i != j:
                    common = min(student.n_actions, teacher.n_actions)
                    q_t = teacher.q_values(obs[:, i])[:, :common]
                    reward += qtr_reward(q_t, step.intended[:, i], step.advice.teacher[:, i] == j)
        return reward

    def after(self, step: StepExperience, before: torch.Tensor) -> torch.Tensor:
        return before


class JointValueGain:
    """Keeps the last estimate of the team's greedy return; ``rollout()`` [B] makes a new one."""

    def __init__(self, rollout: Callable[[], torch.Tensor]):
        self.rollout = rollout
        self.value = rollout()

    def before(self, step: StepExperience) -> None:
        return None

    def after(self, step: StepExperience, before: None) -> torch.Tensor:
        value = self.rollout()
        gain, self.value = value - self.value, value
        return gain
