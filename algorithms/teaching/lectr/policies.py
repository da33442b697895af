"""LeCTR's advising level (docs/SPEC.md §3.5): per-agent student and teacher actors and the centralized critic (the
options are ``config.py``'s).

Pairs p = (student i, teacher j), i ≠ j, in a fixed order. Meta-observations, for a batch B of sessions:

* student i: õ_S = [o_i, Q_i(o_i)] (d + A; Q padded with zeros to the largest action count A);
* pair p: õ_p = [o_i, Q_i(o_i), Q_j(o_i), onehot(i)] (teacher j evaluates its own values at the student's
  observation; the student's index tells a teacher of several students which one it answers).

Meta-actions: student i ∈ {no request, request}; teacher of pair p ∈ {advise action 0 … A−1, no advice (= A)},
restricted to the actions both agents have. Actors see only their own meta-observation; the critic
Q̃(õ_all, ã_all) sees every pair's meta-observation and every meta-action, and is trained by TD on the team's
meta-reward with discount γ̃ (:class:`CentralizedCriticTD`, a TorchRL ``LossModule`` whose target copy TorchRL's
``SoftUpdate`` moves by Polyak averaging).

Teacher heads (``teacher_head``): ``labels`` — an MLP from õ_p to one logit per action label and one for no advice;
``equivariant`` — one shared scorer per teacher gives action a the logit g(c, φ_a) from a permutation-invariant
context c = [o_i, max/mean/min of Q_i and Q_j] and action a's own features φ_a = [Q_i(a), Q_j(a), Q_i(a) − max Q_i,
Q_j(a) − max Q_j, 1[a = argmax Q_i], 1[a = argmax Q_j]], and no advice the logit h(c). Relabelling the actions then
relabels the advice the same way: a constant label or a per-cell answer key cannot be represented, only advice that
reads the values (this project's design, against memorizing; the thesis's actors take õ_p whole). Each actor follows the counterfactual advantage
(COMA): A_k = Q̃(õ, ã) − Σ_a π_k(a|õ_k) Q̃(õ, (a, ã_−k)), with an entropy bonus so that advising does not collapse
early.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torch import nn
from torch.nn import functional as F
from torchrl.objectives import LossModule, SoftUpdate

from algorithms.teaching.advising import Adviser
from algorithms.teaching.draws import Draws
from algorithms.teaching.lectr.config import LectrConfig
from envs.base import EnvInfo


def linear(start: float, end: float, rounds: int, r: int) -> float:
    """A schedule over meta-training rounds: ``start`` at round 0, ``end`` from round ``rounds`` on."""
    return end if r >= rounds else start + (end - start) * r / rounds


class MetaActions(Adviser):
    """Carries out meta-actions sampled beforehand: request[B, n], advice[B, P] (A = no advice)."""

    def __init__(self, request, advice, pairs, none: int):
        self.request_, self.advice_, self.none = request, advice, none
        self.pair_index = {pair: p for p, pair in enumerate(pairs)}

    def request(self, view):
        return self.request_[:, view.student] == 1

    def advise(self, view):
        a = self.advice_[:, self.pair_index[(view.student.student, view.teacher)]]
        return a != self.none, a.clamp(max=self.none - 1)




def mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, outputs))


ACTION_FEATURES = 6


class EquivariantTeacher(nn.Module):
    """A teacher's advice logits [B, A+1] from a pair meta-observation [B, d + 2A + n] (see the module docstring)."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: int):
        super().__init__()
        self.d, self.A = obs_dim, n_actions
        context = obs_dim + 6
        self.score = mlp(context + ACTION_FEATURES, hidden, 1)
        self.silent = mlp(context, hidden, 1)

    def forward(self, pair_obs: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """``valid`` [A]: the actions both agents have (the padded ones enter no statistic)."""
        d, A = self.d, self.A
        obs, q_s, q_t = pair_obs[:, :d], pair_obs[:, d : d + A], pair_obs[:, d + A : d + 2 * A]
        count = valid.sum()
        stats = []
        for q in (q_s, q_t):
            stats += [q.masked_fill(~valid, -torch.inf).max(-1).values, (q * valid).sum(-1) / count,
                      q.masked_fill(~valid, torch.inf).min(-1).values]
        context = torch.cat([obs, torch.stack(stats, -1)], -1)
        best_s, best_t = stats[0].unsqueeze(-1), stats[3].unsqueeze(-1)
        per_action = torch.stack([q_s, q_t, q_s - best_s, q_t - best_t, (q_s == best_s).float(),
                                  (q_t == best_t).float()], -1)  # [B, A, features]
        x = torch.cat([context.unsqueeze(1).expand(-1, A, -1), per_action], -1)
        return torch.cat([self.score(x).squeeze(-1), self.silent(context)], -1)


class CentralizedCriticTD(LossModule):
    """The centralized critic's TD loss, (Q̃(x) − (r̃ + γ̃ Q̄(x′)))², with TorchRL's target-parameter copy Q̄."""

    critic: nn.Module
    critic_params: TensorDictBase
    target_critic_params: TensorDictBase

    def __init__(self, critic: nn.Module, meta_gamma: float):
        super().__init__()
        self.convert_to_functional(critic, "critic", create_target_params=True)
        self.meta_gamma = meta_gamma

    def value(self, x: torch.Tensor, target: bool = False) -> torch.Tensor:
        if not target:
            return self.critic(x).squeeze(-1)
        with self.target_critic_params.to_module(self.critic):
            return self.critic(x).squeeze(-1)

    def forward(self, x: torch.Tensor, reward: torch.Tensor, next_x: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            target = reward + self.meta_gamma * self.value(next_x, target=True)
        return F.mse_loss(self.value(x), target)


class AdvisingPolicies(nn.Module):
    def __init__(self, n_agents: int, obs_dim: int, n_actions: tuple[int, ...], hidden: int = 64,
                 actor_lr: float = 3e-4, critic_lr: float = 1e-3, meta_gamma: float = 0.9, entropy: float = 0.01,
                 target_tau: float = 0.01, normalize_advantages: bool = True, actor_gradient: str = "expected",
                 entropy_dual_lr: float = 0.01, teacher_head: str = "labels"):
        super().__init__()
        self.normalize_advantages, self.actor_gradient = normalize_advantages, actor_gradient
        n, A = n_agents, max(n_actions)
        self.n, self.A, self.obs_dim = n, A, obs_dim
        self.pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
        P = len(self.pairs)
        self.entropy = entropy
        self.target_entropy = 0.0  # fraction of each actor group's largest entropy to keep (set per round)
        self.register_buffer("entropy_dual", torch.zeros(2))  # the adapted extra bonus of students, teachers
        self.dual_lr = entropy_dual_lr
        self.student_dim, self.pair_dim = obs_dim + A, obs_dim + 2 * A + n
        self.students = nn.ModuleList(mlp(self.student_dim, hidden, 2) for _ in range(n))
        self.teacher_head = teacher_head
        self.teachers = nn.ModuleList(  # one per teacher
            EquivariantTeacher(obs_dim, A, hidden) if teacher_head == "equivariant" else mlp(self.pair_dim, hidden, A + 1)
            for _ in range(n))
        critic_in = P * self.pair_dim + n * 2 + P * (A + 1)
        self.critic_td = CentralizedCriticTD(mlp(critic_in, 2 * hidden, 1), meta_gamma)
        self.target_updater = SoftUpdate(self.critic_td, tau=target_tau)
        valid = torch.zeros(P, A + 1, dtype=torch.bool)
        for p, (i, j) in enumerate(self.pairs):
            valid[p, : min(n_actions[i], n_actions[j])] = True
            valid[p, A] = True
        self.register_buffer("advice_valid", valid)
        # each actor group's largest entropy, the log of its meta-action count (students: 2)
        self.largest_entropy = (math.log(2), float(valid.float().sum(-1).log().mean()))
        actor_params = [*self.students.parameters(), *self.teachers.parameters()]
        self.actor_opt = torch.optim.Adam(actor_params, lr=actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic_td.critic.parameters(), lr=critic_lr, fused=True)

    # ---------------------------------------------------------------- meta-observations
    def meta_obs(self, obs: torch.Tensor, q_own: torch.Tensor, q_teacher: torch.Tensor):
        """obs [B, n, d], q_own [B, n, A], q_teacher [B, P, A] → student [B, n, d+A], pair [B, P, d+2A+n]."""
        student = torch.cat([obs, q_own], -1)
        i = torch.tensor([p[0] for p in self.pairs], device=obs.device)
        ident = F.one_hot(i, self.n).float().expand(obs.shape[0], -1, -1)
        pair = torch.cat([obs[:, i], q_own[:, i], q_teacher, ident], -1)
        return student, pair

    # ---------------------------------------------------------------- actors
    def logits(self, student_obs: torch.Tensor, pair_obs: torch.Tensor):
        """Student logits [B, n, 2] and teacher logits [B, P, A+1] (invalid advice masked)."""
        s = torch.stack([net(student_obs[:, i]) for i, net in enumerate(self.students)], 1)
        if self.teacher_head == "equivariant":
            t = torch.stack([self.teachers[j](pair_obs[:, p], self.advice_valid[p, : self.A])
                             for p, (_, j) in enumerate(self.pairs)], 1)
        else:
            t = torch.stack([self.teachers[j](pair_obs[:, p]) for p, (_, j) in enumerate(self.pairs)], 1)
        return s, t.masked_fill(~self.advice_valid, -1e9)

    @torch.no_grad()
    def sample(self, student_obs, pair_obs, draws: Draws, epsilon: float = 0.0):
        """Meta-actions from the actors, each drawn uniformly (among the valid ones) with probability ε; by inverse
        CDF from ``draws`` (shared: one uniform per session for the students, one for the teachers)."""
        s, t = self.logits(student_obs, pair_obs)
        p_s, p_t = torch.softmax(s, -1), torch.softmax(t, -1)
        if epsilon > 0:
            valid = self.advice_valid.float()
            p_s = (1 - epsilon) * p_s + epsilon / 2
            p_t = (1 - epsilon) * p_t + epsilon * valid / valid.sum(-1, keepdim=True)
        return draws.categorical(p_s, "request"), draws.categorical(p_t, "advice")

    # ---------------------------------------------------------------- critic
    def _critic_in(self, pair_obs, request, advice):
        B = pair_obs.shape[0]
        return torch.cat([pair_obs.reshape(B, -1), F.one_hot(request, 2).float().reshape(B, -1),
                          F.one_hot(advice, self.A + 1).float().reshape(B, -1)], -1)

    def q(self, pair_obs, request, advice, target: bool = False) -> torch.Tensor:
        return self.critic_td.value(self._critic_in(pair_obs, request, advice), target)

    def _counterfactual_q(self, pair_obs, request, advice):
        """Q̃ with each actor's action replaced by each alternative: students [B, n, 2], teachers [B, P, A+1]."""
        n, P, A1 = self.n, len(self.pairs), self.A + 1
        B = pair_obs.shape[0]
        variants_r, variants_a = [], []
        for i in range(n):
            for a in range(2):
                r = request.clone()
                r[:, i] = a
                variants_r.append(r)
                variants_a.append(advice)
        for p in range(P):
            for a in range(A1):
                d = advice.clone()
                d[:, p] = a
                variants_r.append(request)
                variants_a.append(d)
        V = len(variants_r)
        q = self.q(pair_obs.unsqueeze(0).expand(V, *pair_obs.shape).reshape(V * B, *pair_obs.shape[1:]),
                   torch.cat(variants_r), torch.cat(variants_a)).view(V, B)
        students = q[: 2 * n].view(n, 2, B).permute(2, 0, 1)
        teachers = q[2 * n:].view(P, A1, B).permute(2, 0, 1)
        return students, teachers

    def update(self, student_obs, pair_obs, request, advice, reward, next_student_obs, next_pair_obs,
               generator: torch.Generator | None = None) -> dict[str, float]:
        """One actor-critic step on a batch of meta-transitions (one per session)."""
        with torch.no_grad():
            next_request, next_advice = self.sample(next_student_obs, next_pair_obs, Draws(generator))
        critic_loss = self.critic_td(self._critic_in(pair_obs, request, advice), reward,
                                     self._critic_in(next_pair_obs, next_request, next_advice))
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        with torch.no_grad():
            q_students, q_teachers = self._counterfactual_q(pair_obs, request, advice)
        s_logits, t_logits = self.logits(student_obs, pair_obs)
        loss, entropies = 0.0, []
        valid_students = torch.ones(2, dtype=torch.bool, device=s_logits.device)
        for g, (logits, q_alt, taken, valid) in enumerate(((s_logits, q_students, request, valid_students),
                                                           (t_logits, q_teachers, advice, self.advice_valid))):
            logp = torch.log_softmax(logits, -1)
            probs = logp.exp()
            baseline = (probs.detach() * q_alt).sum(-1, keepdim=True)
            advantage = (q_alt - baseline).masked_fill(~valid, 0.0)  # [B, k, actions]: every alternative's
            if self.normalize_advantages:
                advantage = advantage / advantage[valid.expand_as(advantage)].std().clamp_min(1e-6)
            if self.actor_gradient == "expected":  # Σ_a π(a|õ_k) A_k(a): COMA's estimator in expectation
                objective = (probs * advantage).sum(-1)
            else:  # COMA's sampled estimator, log π(ã_k|õ_k) A_k(ã_k)
                objective = logp.gather(-1, taken.unsqueeze(-1)).squeeze(-1) * advantage.gather(
                    -1, taken.unsqueeze(-1)).squeeze(-1)
            h = -(probs * logp.masked_fill(~valid, 0.0)).sum(-1)
            loss = loss - objective.mean() - (self.entropy + self.entropy_dual[g]) * h.mean()
            entropies.append(float(h.mean().detach()))
            step = self.dual_lr * (self.target_entropy * self.largest_entropy[g] - entropies[-1])
            self.entropy_dual[g] = (self.entropy_dual[g] + step).clamp_min(0.0)  # grows while below the target
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        self.target_updater.step()
        return {"critic_loss": float(critic_loss.detach()), "actor_entropy": sum(entropies) / 2,
                "student_entropy": entropies[0], "teacher_entropy": entropies[1],
                "student_entropy_bonus": float(self.entropy + self.entropy_dual[0]),
                "teacher_entropy_bonus": float(self.entropy + self.entropy_dual[1])}

    def optim_state(self) -> dict:
        return {"actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}

    def load_optim_state(self, state: dict) -> None:
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])


def make_policies(cfg: LectrConfig, info: EnvInfo, device) -> AdvisingPolicies:
    return AdvisingPolicies(info.n_agents, info.obs_dim, info.n_actions, cfg.hidden, cfg.actor_lr, cfg.critic_lr,
                            cfg.meta_gamma, cfg.entropy, cfg.target_tau, cfg.normalize_advantages,
                            cfg.actor_gradient, cfg.entropy_dual_lr, cfg.teacher_head).to(device)
