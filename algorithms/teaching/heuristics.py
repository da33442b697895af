"""The heuristic teaching baselines of docs/SPEC.md §3.4, as :class:`~algorithms.teaching.advising.Adviser` rules.

k is each rule's ``threshold``; "advise" always means the teacher's greedy action at the student's observation,
π_T(s) (for AdHoc: the action the teacher would itself take there). The protocol enforces budgets.

=====================  ======================================================================
no_teaching            nobody requests, nobody advises
ask_important          student requests when I_S(s, â) > k (â its intended action); teacher answers
ask_uncertain          student requests when I_S(s, â) < k; teacher answers
early_advising         teacher advises at every step until its budget is spent
importance_advising    teacher advises when I_T(s, â) ≥ k
early_correcting       teacher advises when π_S(s) ≠ π_T(s) (π_S(s): the student's intended action)
correct_important      teacher advises when I_T(s) ≥ k and π_S(s) ≠ π_T(s)
q_teaching             teacher learns when to advise: per student state a value for {silent, advise}, ε-greedy,
                       rewarded I_T(s, â) − k when it advises and 0 when silent (a one-step, bandit form of
                       Q-teaching; k = 0 is docs/SPEC.md's reward)
adhoc_visit            student asks w.p. (1+υ_a)^(−ψ_S(s)), teacher gives w.p. 1 − (1+υ_b)^(−ψ_T(s)),
                       ψ(s) = √visits(s) of that agent's own learner
adhoc_td               as adhoc_visit with ψ(s) = √visits(s) / (recent mean |TD error| at s)
=====================  ======================================================================
"""

from __future__ import annotations

import torch

from algorithms.learners.task_learner import session_rows
from algorithms.teaching.advising import Adviser, PairView, StudentView, importance, teacher_action
from algorithms.teaching.draws import Draws


class NoTeaching(Adviser):
    pass


class AskImportant(Adviser):
    def __init__(self, threshold: float, draws: Draws):
        self.k, self.draws = threshold, draws

    def request(self, view: StudentView) -> torch.Tensor:
        return importance(view.q, view.intended) > self.k

    def advise(self, view: PairView):
        return torch.ones_like(view.student.intended, dtype=torch.bool), teacher_action(view, self.draws)


class AskUncertain(AskImportant):
    def request(self, view: StudentView) -> torch.Tensor:
        return importance(view.q, view.intended) < self.k


class EarlyAdvising(Adviser):
    teacher_initiated = True

    def __init__(self, draws: Draws):
        self.draws = draws

    def advise(self, view: PairView):
        return torch.ones_like(view.student.intended, dtype=torch.bool), teacher_action(view, self.draws)


class ImportanceAdvising(Adviser):
    teacher_initiated = True

    def __init__(self, threshold: float, draws: Draws):
        self.k, self.draws = threshold, draws

    def advise(self, view: PairView):
        return view.teacher_importance() >= self.k, teacher_action(view, self.draws)


class EarlyCorrecting(EarlyAdvising):
    def advise(self, view: PairView):
        advice = teacher_action(view, self.draws)
        return advice != view.student.intended, advice


class CorrectImportant(ImportanceAdvising):
    def advise(self, view: PairView):
        advice = teacher_action(view, self.draws)
        return (importance(view.q) >= self.k) & (advice != view.student.intended), advice


class QTeaching(Adviser):
    """Per (teacher, student) pair a table Q̃[session, s, {silent, advise}] over the student's observations."""

    teacher_initiated = True

    def __init__(self, threshold: float, lr: float, epsilon: float, sessions: int, n_agents: int, n_obs: int,
                 draws: Draws, device):
        self.k, self.lr, self.epsilon, self.draws = threshold, lr, epsilon, draws
        self.table = torch.zeros(sessions, n_agents, n_agents, n_obs, 2, device=device)

    def advise(self, view: PairView):
        B = view.obs.shape[0]
        session = session_rows(B, self.table.shape[0], view.obs.device)
        values = self.table[session, view.teacher, view.student.student, view.obs]  # [B, 2]
        best = (values == values.max(-1, keepdim=True).values).float()  # ε-greedy over {silent, advise}
        choice = self.draws.categorical((1 - self.epsilon) * best / best.sum(-1, keepdim=True) + self.epsilon / 2,
                                        "give")
        give = choice == 1
        reachable = view.reachable  # only decisions the protocol carries out are learned from
        reward = torch.where(give, view.teacher_importance() - self.k, torch.zeros_like(values[:, 0]))
        chosen = values.gather(-1, choice.unsqueeze(-1)).squeeze(-1)
        new = chosen + self.lr * (reward - chosen)
        self.table[session[reachable], view.teacher, view.student.student, view.obs[reachable],
                   choice[reachable]] = new[reachable]
        return give, teacher_action(view, self.draws)

    def state_dict(self):
        return {"table": self.table.clone()}

    def load_state_dict(self, state):
        self.table.copy_(state["table"])


class AdHoc(Adviser):
    """AdHocVisit (``use_td`` False) and AdHocTD (True), Silva et al. 2017."""

    def __init__(self, upsilon_ask: float, upsilon_give: float, use_td: bool, draws: Draws):
        self.va, self.vb, self.use_td, self.draws = upsilon_ask, upsilon_give, use_td, draws

    def ask_probability(self, view: StudentView) -> torch.Tensor:
        return (1 + self.va) ** (-view.learner.confidence(view.obs, self.use_td))

    def give_probability(self, view: PairView) -> torch.Tensor:
        return 1 - (1 + self.vb) ** (-view.learner.confidence(view.obs, self.use_td))

    def request(self, view: StudentView) -> torch.Tensor:
        return self.draws.bernoulli(self.ask_probability(view), "request", view.obs.shape, view.obs.device)

    def advise(self, view: PairView):
        give = self.draws.bernoulli(self.give_probability(view), "give", view.obs.shape, view.obs.device)
        return give, teacher_action(view, self.draws)
