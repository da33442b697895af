"""LeCTR's meta-rewards (docs/SPEC.md §3.5): how much one step's (possibly advised) experience taught the students.

Each meta-reward is a pair of measurements around the task-level learners' update on the step's experience —
``before(step)`` ahead of it, ``after(step, before)`` once it is done — and neither updates a learner (JVG keeps its
last estimate of the team's return to difference against). The teachers are credited only with the progress the
advised experience caused: a student's term counts only when it was advised at that step (d_i = 1), and a step
without any advice earns no progress credit. Per session, with students i:

* ``veg`` — value estimation gain, Σ_i d_i · 1[V̂_i after − V̂_i before > τ] with V̂_i(o) = max_a Q_i(o, a) at the
  student's observation (a recurrent student: at its history, the state entering the step);
* ``jvg`` — joint value gain over the update, 1[Σ_i d_i > 0] · (Ĵ after − Ĵ before), Ĵ the team's greedy
  discounted return estimated by greedy rollouts from initial states (``rollout()`` [B]);
* ``qtr`` — Q-teaching reward when it advises: Σ_i d_i · I_T(o_i, â_i), with the teachers' values before the update;
* ``tdg`` — TD gain on the advised transition: Σ_i d_i · (|δ_i| before − |δ_i| after);
* ``svg`` — signed value gain: Σ_i d_i · (V̂_i after − V̂_i before) / α, VEG without its indicator (α the learners'
  learning rate, so that one update's change is on the scale of its TD error). It is negative where advice lowers a
  student's value, so silence (0) is worth more than advice that undoes what a student knew; and over a session it
  pays the net change of the advised values, so values pushed down and up again (churn) earn nothing.

The communication cost c per advice is subtracted by the caller: r̃ = (meta-reward) − c · Σ_i d_i.

``META_REWARDS`` maps ``algo.meta_reward`` to its class (a :class:`MetaReward`): a new meta-reward is one class here,
its entry, and its definition in docs/SPEC.md §3.5.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import torch

from algorithms.learners.team import Team
from algorithms.teaching.advising import AdviceStep, importance


@dataclass
class StepExperience:
    """One step of a batch of B sessions, as the meta-rewards see it: the team has staged the step's transition
    (``Team.stage``), so its ``td_errors`` are those of this step."""

    team: Team
    obs: torch.Tensor  # [B, n] observation indices before the step
    intended: torch.Tensor  # [B, n] the students' intended actions
    advice: AdviceStep


class MetaReward(Protocol):
    """A pair of measurements around the learners' update on one step; neither updates a learner."""

    @classmethod
    def from_config(cls, cfg, rollout: Callable[[int], Callable[[], torch.Tensor]]) -> MetaReward:
        """The meta-reward of LeCTR's options ``cfg``; ``rollout(episodes)`` gives an estimator of each session's
        greedy discounted return [B] over that many fresh episodes per session (JVG's Ĵ)."""

    def before(self, step: StepExperience) -> Any:
        """What to keep of the step before the update."""

    def after(self, step: StepExperience, before: Any) -> torch.Tensor:
        """[B] the step's meta-reward per session (before the communication cost)."""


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


def _advised_sum(step: StepExperience, per_student: list[torch.Tensor]) -> torch.Tensor:
    """Σ_i d_i · x_i: each student's progress counted where it was advised."""
    advised = step.advice.advised.float()
    return sum(x * advised[:, i] for i, x in enumerate(per_student))


def _values(step: StepExperience) -> list[torch.Tensor]:
    """V̂_i(o_i) = max_a Q_i(o_i, a) of every student at its own observation (history)."""
    return [step.team.values(i, i, step.obs[:, i]).max(-1).values for i in range(len(step.team.learners))]


class ValueEstimationGain:
    def __init__(self, threshold: float):
        self.threshold = threshold

    @classmethod
    def from_config(cls, cfg, rollout) -> ValueEstimationGain:
        return cls(cfg.veg_threshold)

    def before(self, step: StepExperience) -> list[torch.Tensor]:
        return _values(step)

    def after(self, step: StepExperience, before: list[torch.Tensor]) -> torch.Tensor:
        gains = [veg_reward(b, a, self.threshold) for b, a in zip(before, _values(step), strict=True)]
        return _advised_sum(step, gains)


class SignedValueGain(ValueEstimationGain):
    def __init__(self, lr: float):
        self.lr = lr

    @classmethod
    def from_config(cls, cfg, rollout) -> SignedValueGain:
        return cls(cfg.learner.lr)

    def after(self, step: StepExperience, before: list[torch.Tensor]) -> torch.Tensor:
        gains = [(a - b) / self.lr for b, a in zip(before, _values(step), strict=True)]
        return _advised_sum(step, gains)


class TDGain:
    @classmethod
    def from_config(cls, cfg, rollout) -> TDGain:
        return cls()

    @staticmethod
    def _td(step: StepExperience) -> list[torch.Tensor]:
        delta = step.team.td_errors().abs()
        return [delta[:, i] for i in range(delta.shape[1])]

    def before(self, step: StepExperience) -> list[torch.Tensor]:
        return self._td(step)

    def after(self, step: StepExperience, before: list[torch.Tensor]) -> torch.Tensor:
        return _advised_sum(step, [tdg_reward(b, a) for b, a in zip(before, self._td(step), strict=True)])


class QTeachingReward:
    @classmethod
    def from_config(cls, cfg, rollout) -> QTeachingReward:
        return cls()

    def before(self, step: StepExperience) -> torch.Tensor:
        team, obs = step.team, step.obs
        reward = torch.zeros(obs.shape[0], device=obs.device)
        for i, student in enumerate(team.learners):
            for j, teacher in enumerate(team.learners):
                if i != j:
                    common = min(student.n_actions, teacher.n_actions)
                    q_t = team.values(j, i, obs[:, i])[:, :common]
                    reward += qtr_reward(q_t, step.intended[:, i], step.advice.teacher[:, i] == j)
        return reward

    def after(self, step: StepExperience, before: torch.Tensor) -> torch.Tensor:
        return before


class JointValueGain:
    """Keeps the last estimate of the team's greedy return; ``rollout()`` [B] makes a new one."""

    def __init__(self, rollout: Callable[[], torch.Tensor]):
        self.rollout = rollout
        self.value = rollout()

    @classmethod
    def from_config(cls, cfg, rollout) -> JointValueGain:
        return cls(rollout(cfg.jvg_episodes))

    def before(self, step: StepExperience) -> None:
        return None

    def after(self, step: StepExperience, before: None) -> torch.Tensor:
        value = self.rollout()
        gain, self.value = value - self.value, value
        return gain * step.advice.advised.any(1).float()


META_REWARDS: dict[str, type[MetaReward]] = {
    "veg": ValueEstimationGain, "jvg": JointValueGain, "qtr": QTeachingReward, "tdg": TDGain,
    "svg": SignedValueGain}
