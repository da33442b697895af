"""Action advising between learning agents (docs/SPEC.md §3.4): the protocol and the heuristic advisers.

Every agent can be a student and a teacher. At each step, for each student i:

1. the student's adviser decides whether i *requests* advice (``Adviser.request``) and whether i is *open* to advice
   at all (teacher-initiated advisers keep every student open without a request);
2. i's teammates j, in priority order (default i+1, i+2, … cyclically; ``priority`` gives a fixed order), each with
   budget left, are asked in turn; teacher j answers with an action of the student's action space or with nothing
   (``Adviser.advise``), and the first answer is used;
3. the advised action replaces i's intended action in the environment, and i's experience is flagged ``advised``.

A teacher evaluates its own values at the student's observation: Q_T(o_S), the team's ``values(teacher, student,
·)`` (``algorithms/learners/team.py``; a recurrent teacher: at the student's observation history). Observations of teammates must therefore be in one
space — or ``obs_map`` maps a student's observation index into the teacher's. Actions are identified by
index across agents; a teacher only advises actions that both it and the student have (indices below both counts).

Accounting, per session: advice requested (student asks), given (teacher answers), used (the advised action differs
from the intended one), the teacher's budget left (advice it may still give this session; ``None`` = unlimited), and
the communication cost paid, c per advice given.

Importance (docs/SPEC.md §3.4): I_p(s, â) = max_a Q_p(s, a) − Q_p(s, â), with â the student's intended action when it is
known to p, else the worst action (then I_p(s) = max − min).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from algorithms.learners.task_learner import TaskLearner
from algorithms.learners.team import Team
from algorithms.teaching.draws import Draws
from dectl.schema import ConfigError


def importance(q: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
    """I(s, â) = max_a Q(s, a) − Q(s, â) for [B, A] values; ``action`` None means the worst action."""
    best = q.max(-1).values
    if action is None:
        return best - q.min(-1).values
    return best - q.gather(-1, action.unsqueeze(-1)).squeeze(-1)


@dataclass
class StudentView:
    """What student i's adviser sees about i at this step (all [B])."""

    student: int
    obs: torch.Tensor
    q: torch.Tensor  # [B, A_S] the student's own values at its observation
    intended: torch.Tensor
    learner: TaskLearner


@dataclass
class PairView:
    """What teacher j's adviser sees when student i's request (or openness) reaches it (all [B])."""

    student: StudentView
    teacher: int
    obs: torch.Tensor  # the student's observation, in the teacher's observation space
    q: torch.Tensor  # [B, A_common] the teacher's values at that observation, actions both agents have
    learner: TaskLearner
    budget_left: torch.Tensor
    reachable: torch.Tensor  # [B] bool: sessions where an answer would be carried out (open, unanswered, budget)
    share_intended: bool

    @property
    def intended(self) -> torch.Tensor | None:
        """The student's intended action as the teacher knows it (None when not shared or the teacher lacks it)."""
        if not self.share_intended:
            return None
        return self.student.intended

    def teacher_importance(self) -> torch.Tensor:
        """I_T(s, â): â the student's intended action when shared and the teacher has it, else the worst action."""
        worst = importance(self.q)
        intended = self.intended
        if intended is None:
            return worst
        has = intended < self.q.shape[-1]
        return torch.where(has, importance(self.q, intended.clamp(max=self.q.shape[-1] - 1)), worst)


class Adviser:
    """Decides requests and advice; the heuristics below and LeCTR's learned policies implement it."""

    teacher_initiated = False
    """Students are open to advice without requesting it (the teacher watches the student's state)."""

    def request(self, view: StudentView) -> torch.Tensor:
        """[B] bool: the student asks for advice."""
        return torch.zeros_like(view.intended, dtype=torch.bool)

    def advise(self, view: PairView) -> tuple[torch.Tensor, torch.Tensor]:
        """([B] bool give, [B] action in the student's space): the teacher's answer."""
        return torch.zeros_like(view.student.intended, dtype=torch.bool), view.student.intended

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


@dataclass
class AdviceStep:
    """One step of the protocol: executed actions and flags, [B, n]."""

    action: torch.Tensor
    intended: torch.Tensor
    advised: torch.Tensor
    requested: torch.Tensor
    teacher: torch.Tensor  # which teammate advised (−1: none)


class AdvisingProtocol:
    """Batched advising over B sessions (one episode each) and the n agents of ``team``; holds the per-session
    accounting."""

    COUNTERS = ("requested", "given", "used")

    def __init__(self, team: Team, sessions: int, budget: int | None, cost: float,
                 priority: list[int] | None = None, share_intended: bool = True,
                 obs_map: Callable[[int, int, torch.Tensor], torch.Tensor] | None = None, device="cpu"):
        learners = team.learners
        n = len(learners)
        if budget is not None and budget < 0:
            raise ConfigError(f"algo.budget must be ≥ 0 or null for unlimited (got {budget}).")
        if cost < 0:
            raise ConfigError(f"algo.cost must be ≥ 0 (got {cost}).")
        if priority and sorted(priority) != list(range(n)):
            raise ConfigError(f"algo.priority must order the agents 0..{n - 1} once each (got {priority}).")
        if obs_map is None:
            for i, student in enumerate(learners):
                for j, teacher in enumerate(learners):
                    if i != j and student.n_obs != teacher.n_obs:
                        raise ConfigError(
                            f"agent {j}'s learner cannot evaluate agent {i}'s observations ({teacher.n_obs} vs "
                            f"{student.n_obs} observations); configure algo.obs_map to map them."
                        )
        self.team, self.n, self.sessions = team, n, sessions
        self.budget, self.cost, self.share_intended, self.obs_map = budget, cost, share_intended, obs_map
        self.device = torch.device(device)
        self.order = [[j for j in (priority or self._cyclic(i)) if j != i] for i in range(n)]
        self.counts = {k: torch.zeros(sessions, n, device=self.device) for k in self.COUNTERS}
        self.budget_left = torch.full((sessions, n), math.inf if budget is None else float(budget),
                                      device=self.device)

    def _cyclic(self, i: int) -> list[int]:
        return [(i + d) % self.n for d in range(1, self.n)]

    def reset(self) -> None:
        """A new session in every slot: counters back to zero, budgets full."""
        for value in self.counts.values():
            value.zero_()
        self.budget_left.fill_(math.inf if self.budget is None else float(self.budget))

    def step(self, adviser: Adviser, obs: torch.Tensor, intended: torch.Tensor) -> AdviceStep:
        """Run the protocol for one step: ``obs`` [B, n] observation indices (what the team's values are keyed
        by: ``algorithms/learners/team.py``'s ``observation_index``), ``intended`` [B, n] actions."""
        B, n = intended.shape
        action, advised = intended.clone(), torch.zeros(B, n, dtype=torch.bool, device=self.device)
        requested = torch.zeros_like(advised)
        teacher_of = torch.full((B, n), -1, dtype=torch.long, device=self.device)
        team = self.team
        for i, student in enumerate(team.learners):
            view = StudentView(i, obs[:, i], team.values(i, i, obs[:, i]), intended[:, i], student)
            asks = adviser.request(view)
            requested[:, i] = asks
            open_ = torch.ones_like(asks) if adviser.teacher_initiated else asks
            if not bool(open_.any()):
                continue
            answered = torch.zeros_like(asks)
            for j in self.order[i]:
                teacher = team.learners[j]
                reachable = open_ & ~answered & (self.budget_left[:, j] >= 1)
                if not bool(reachable.any()):
                    continue
                t_obs = obs[:, i] if self.obs_map is None else self.obs_map(i, j, obs[:, i])
                common = min(student.n_actions, teacher.n_actions)
                pair = PairView(view, j, t_obs, team.values(j, i, t_obs)[:, :common], teacher,
                                self.budget_left[:, j], reachable, self.share_intended)
                give, advice = adviser.advise(pair)
                give = give & reachable
                action[:, i] = torch.where(give, advice, action[:, i])
                teacher_of[:, i] = torch.where(give, j, teacher_of[:, i])
                answered |= give
                self.budget_left[:, j] -= give.float()
                self.counts["given"][:, j] += give.float()
            advised[:, i] = answered
        self.counts["requested"] += requested.float()
        self.counts["used"] += (advised & (action != intended)).float()
        return AdviceStep(action, intended, advised, requested, teacher_of)

    def metrics(self) -> dict[str, float]:
        """Per-session means (summed over agents) of the accounting since the sessions began."""
        given = float(self.counts["given"].sum(1).mean())
        left = float(self.budget_left.sum(1).mean()) if self.budget is not None else math.nan
        return {
            "advice_requested": float(self.counts["requested"].sum(1).mean()),
            "advice_given": given,
            "advice_used": float(self.counts["used"].sum(1).mean()),
            "budget_left": left,
            "comm_cost": self.cost * given,
        }

    def state_dict(self) -> dict:
        return {"budget_left": self.budget_left.clone(), **{k: v.clone() for k, v in self.counts.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.budget_left.copy_(state["budget_left"])
        for k, v in self.counts.items():
            v.copy_(state[k])


def teacher_action(view: PairView, draws: Draws) -> torch.Tensor:
    """π_T(s): the teacher's greedy action at the student's observation, among the actions both have (ties broken
    by ``draws``)."""
    return draws.greedy(view.q, torch.ones(view.q.shape[-1], dtype=torch.bool, device=view.q.device))
