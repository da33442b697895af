"""The tabular task-level learners (docs/SPEC.md §3.4–3.5): ``algo=iql``'s team, and the tabular kinds of the
teaching algorithms' learners (``q``, ``hysteretic_q``, ``actor_critic``; registered in
``algorithms/learners/kinds.py``).

Each is one agent's :class:`~algorithms.learners.task_learner.TaskLearner` with a table per session, [sessions,
observations, actions], keyed by the agent's own discrete observation, and answers

* ``q_values(obs_index [B]) -> [B, A]``: its action values at an observation (its own, or a teammate's, which is how
  a teacher evaluates a student's state);
* ``act(obs_index, explore) -> [B]``: its own action;
* ``update(obs, action, reward, next_obs, terminated) -> |δ| [B]``: one learning step on one transition per
  episode; ``td_error(...)``: the same δ without learning;
* ``reset()``: fresh tables; ``transplant(state, session)``: start from another learner's tables.

:class:`~algorithms.tabular.team.TabularTeam` teams them (their kinds may differ between agents).
"""

from __future__ import annotations

import torch

from algorithms.exploration import epsilon_greedy, greedy, linear_schedule
from algorithms.learners.task_learner import TaskLearner, session_rows


def apply_tabular_update(table: torch.Tensor, flat: torch.Tensor, delta: torch.Tensor, rate: torch.Tensor) -> None:
    """Add rate·δ at flat indices of ``table``, samples hitting one entry applied as sequential updates would be.

    The c samples of one entry, with rates α_j, move it by (1 − Π_j(1 − α_j)) · Σ_j α_j δ_j / Σ_j α_j: with one
    sample this is the classic online update, so a frame is worth the same however many episodes share a table.
    """
    size = table.numel()
    weighted = torch.zeros(size, device=table.device).index_add_(0, flat, rate * delta)
    rates = torch.zeros(size, device=table.device).index_add_(0, flat, rate)
    keep = torch.zeros(size, device=table.device).index_add_(0, flat, torch.log1p(-rate))
    table.view(-1).add_((1 - keep.exp()) * weighted / rates.clamp(min=1e-12))


class TabularLearner(TaskLearner):
    """The interface of a tabular learner (see the module docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._all_valid = torch.ones(self.n_actions, dtype=torch.bool, device=self.device)
        self.head_start = torch.zeros(self.sessions, dtype=torch.long, device=self.device)
        """Frames each session's exploration schedule starts ahead (an informed learner: ε at its end value)."""

    def q_values(self, obs_index: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def act(self, obs_index: torch.Tensor, explore: bool) -> torch.Tensor:
        raise NotImplementedError

    def td_error(self, obs, action, reward, next_obs, terminated) -> torch.Tensor:
        """δ [B] of one transition per episode under the current tables (no update)."""
        raise NotImplementedError

    def update(self, obs, action, reward, next_obs, terminated) -> torch.Tensor:
        raise NotImplementedError

    def reset(self) -> None:
        self.visits.zero_()
        self.td_avg.zero_()
        self.head_start.zero_()
        self.frames = 0

    def transplant(self, state: dict, session: int = 0) -> None:
        """Start every session from session ``session`` of a learner trained elsewhere (``state_dict()`` of the
        same kind). A source with a different number of observations is mapped row by row, observation s reading
        row min(s, S_source − 1) — e.g. hallways of different lengths; this project's choice for transfer."""
        for key, table in self._tables().items():
            src = state[key][session]
            rows = torch.arange(self.n_obs, device=self.device).clamp(max=src.shape[0] - 1)
            table.copy_(src.to(self.device)[rows].expand_as(table))
        self.frames = int(state["frames"])

    def transplant_rows(self, source: TabularLearner, keep: torch.Tensor) -> None:
        """Per session, take ``source``'s tables (same kind and shape) at the observations ``keep`` [sessions,
        observations] marks; the other rows stay as they are."""
        for key, table in self._tables().items():
            src = source._tables()[key]
            mask = keep.view(*keep.shape, *([1] * (table.dim() - 2)))
            table.copy_(torch.where(mask, src, table))


class TabularQLearner(TabularLearner):
    """Tabular Q-learning with ε-greedy exploration; β < 1 makes it hysteretic (:class:`HystereticQLearner`)."""

    kind = "q"
    summary = "tabular Q-learning"

    def __init__(self, config, *args, beta: float = 1.0, **kwargs):
        super().__init__(config, *args, **kwargs)
        self.beta = beta
        self.q = torch.full((self.sessions, self.n_obs, self.n_actions), float(config.init_q), device=self.device)

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    def session_epsilon(self, batch: int) -> float | torch.Tensor:
        """ε of each of ``batch`` episodes [batch] where some session starts ahead (``head_start``), else one float."""
        if not bool(self.head_start.any()):
            return self.epsilon
        c = self.config
        progress = ((self.frames + self.head_start) / max(c.epsilon_frames, 1)).clamp(max=1.0)
        if c.epsilon_frames <= 0:
            progress = torch.ones_like(progress)
        eps = c.epsilon_start + (c.epsilon_end - c.epsilon_start) * progress
        return eps[session_rows(batch, self.sessions, self.device)]

    def q_values(self, obs_index):
        return self.q.view(-1, self.n_actions)[self._rows(obs_index)]

    def act(self, obs_index, explore):
        epsilon = self.session_epsilon(obs_index.shape[0]) if explore else 0.0
        return epsilon_greedy(self.q_values(obs_index), self._all_valid, epsilon, self.rng)

    def td_error(self, obs, action, reward, next_obs, terminated):
        return self._td_error(self._rows(obs) * self.n_actions + action, reward, next_obs, terminated)

    def _td_error(self, flat, reward, next_obs, terminated):
        table = self.q.view(-1, self.n_actions)
        target = reward + self.gamma * table[self._rows(next_obs)].max(-1).values * (~terminated).float()
        return target - self.q.view(-1)[flat]

    def update(self, obs, action, reward, next_obs, terminated):
        self._count(obs)
        rows = self._rows(obs)
        flat = rows * self.n_actions + action
        delta = self._td_error(flat, reward, next_obs, terminated)
        rate = torch.where(delta < 0, self.config.lr * self.beta, self.config.lr)
        apply_tabular_update(self.q, flat, delta, rate)
        self._record(rows, delta)
        return delta.abs()

    def reset(self):
        super().reset()
        self.q.fill_(float(self.config.init_q))

    def _tables(self):
        return {**super()._tables(), "q": self.q}


class HystereticQLearner(TabularQLearner):
    """Hysteretic Q-learning: the learning rate times β = ``learner.beta`` for negative TD errors."""

    kind = "hysteretic_q"
    summary = "tabular hysteretic Q-learning, β = learner.beta"

    def __init__(self, config, *args, **kwargs):
        super().__init__(config, *args, beta=config.beta, **kwargs)


class TabularActorCritic(TabularLearner):
    """Softmax policy over action preferences θ(s, ·) with a state-value critic V(s) (one-step TD actor-critic).

    δ = r + γ(1 − d)V(s') − V(s); V(s) += α δ; θ(s, ·) += α_actor δ (1[· = a] − π(·|s)). Its ``q_values`` are the
    preferences θ(s, ·): the softmax policy ranks actions by them, so they play the Q-values' role in importance and
    advice (this project's choice; the thesis does not define Q for its actor-critic learners).
    """

    kind = "actor_critic"
    summary = "softmax policy + state values"

    def __init__(self, config, *args, **kwargs):
        super().__init__(config, *args, **kwargs)
        self.theta = torch.zeros(self.sessions, self.n_obs, self.n_actions, device=self.device)
        self.v = torch.zeros(self.sessions, self.n_obs, device=self.device)

    def q_values(self, obs_index):
        return self.theta.view(-1, self.n_actions)[self._rows(obs_index)]

    def act(self, obs_index, explore):
        prefs = self.q_values(obs_index)
        if not explore:
            return greedy(prefs, self._all_valid, self.rng)
        return torch.multinomial(torch.softmax(prefs, -1), 1, generator=self.rng).squeeze(-1)

    def td_error(self, obs, action, reward, next_obs, terminated):
        v = self.v.view(-1)
        return reward + self.gamma * v[self._rows(next_obs)] * (~terminated).float() - v[self._rows(obs)]

    def update(self, obs, action, reward, next_obs, terminated):
        self._count(obs)
        rows, v = self._rows(obs), self.v.view(-1)
        delta = self.td_error(obs, action, reward, next_obs, terminated)
        pi = torch.softmax(self.theta.view(-1, self.n_actions)[rows], -1)
        grad = torch.nn.functional.one_hot(action, self.n_actions).float() - pi
        self.theta.view(-1, self.n_actions).index_add_(0, rows, self.config.actor_lr * delta.unsqueeze(-1) * grad)
        v.index_add_(0, rows, self.config.lr * delta)
        self._record(rows, delta)
        return delta.abs()

    def reset(self):
        super().reset()
        self.theta.zero_()
        self.v.zero_()

    def _tables(self):
        return {**super()._tables(), "theta": self.theta, "v": self.v}
