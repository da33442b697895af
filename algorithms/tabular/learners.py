"""The task-level learners' interface and the tabular learners (docs/SPEC.md §3.4–3.5): ``algo=iql``'s team, and
what advising reads from and feeds into.

A :class:`TaskLearner` is one agent's learner, batched over ``sessions`` independent instances (episode b of a batch
of B belongs to session b // (B / sessions)), each with its own table: a learner of shape [sessions, states, actions]
is still one tensor. Every learner answers

* ``q_values(obs_index [B], of=i) -> [B, A]``: its action values at agent i's current observation (its own, or a
  *teammate's*, which is how a teacher evaluates a student's state; a tabular learner reads the index alone, a
  recurrent one its state over agent i's observations so far);
* ``act(obs_index, explore) -> [B]``: its own action;
* ``update(obs, action, reward, next_obs, terminated) -> |δ| [B]``: one learning step on one transition per episode
  (``td_error`` gives δ of a transition without learning);
* ``reset()``: a fresh learner in every session (LeCTR's sessions); ``state_dict`` / ``load_state_dict``.

It also keeps, per session and observation, the visit count and an exponential moving average of |δ| — the
confidence the AdHoc advisers (Silva et al. 2017) read. Learners of different kinds and action counts can be teamed:
``make_learner`` builds each agent's from ``kind``.

Exploration schedules count the frames each session has seen (``frames``: a batch of B episodes over G sessions adds
B / G per update). A recurrent learner (the DRQN of ``algorithms/recurrent/network.py``) would fit the same interface
through ``algorithms/recurrent/task_learners.py`` (kinds ``drqn`` and ``hdrqn``; built for the whole team by
``algorithms/teaching/team.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from algorithms.exploration import epsilon_greedy, greedy, linear_schedule
from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import GROUP

TABULAR_KINDS = ("q", "hysteretic_q", "actor_critic")
RECURRENT_KINDS = ("drqn", "hdrqn")
LEARNER_KINDS = TABULAR_KINDS + RECURRENT_KINDS


@dataclass
class DrqnConfig:
    """The deep recurrent learners' own options (the network and CERTs of Dec-HDRQN, docs/SPEC.md §3.1–3.2)."""

    lr: float = param(1e-3, "Adam learning rate", gt=0.0)
    trace_length: int = param(4, "τ: steps per sampled trace", ge=1)
    batch_size: int = param(16, "traces per minibatch (per session)", ge=1)
    buffer_episodes: int = param(200, "CERT capacity in episodes per session (FIFO)", ge=2)
    warmup_episodes: int = param(4, "finished episodes per session before learning starts", ge=1)
    updates_per_frame: float = param(0.25, "gradient updates per frame of a session", gt=0.0)
    target_update_every: int = param(100, "updates between hard target-network updates", ge=1)


@dataclass
class LearnerConfig:
    """Hyperparameters of the task-level learners (one block shared by the team; ``kind`` per agent)."""

    kind: str = param("q", "q (tabular Q-learning), hysteretic_q, actor_critic (softmax policy + state values), "
                           "drqn (deep recurrent Q-network, any observations) or hdrqn (hysteretic drqn)",
                      choices=LEARNER_KINDS)
    lr: float = param(0.1, "learning rate α of Q-learning (and of the actor-critic's critic)", gt=0.0, le=1.0)
    beta: float = param(0.2, "hysteretic_q: learning-rate factor for negative TD errors", gt=0.0, le=1.0)
    epsilon_start: float = prob(1.0, "initial ε of ε-greedy exploration (Q-learners)")
    epsilon_end: float = prob(0.05, "final ε")
    epsilon_frames: int = param(18_000, "frames (per session) over which ε decays linearly", ge=0)
    actor_lr: float = param(0.1, "actor_critic: step size of the softmax policy's preferences", gt=0.0)
    td_ema: float = param(0.1, "rate of the moving average of |TD error| per observation (AdHocTD's confidence)",
                          gt=0.0, le=1.0)
    init_q: float = param(0.0, "initial Q value of the Q-learners")
    drqn: DrqnConfig = param(help="drqn / hdrqn: network and replay options", factory=DrqnConfig)

    def check(self, prefix: str) -> None:
        check_ranges(self.drqn, f"{prefix}.drqn")


def session_rows(batch: int, sessions: int, device) -> torch.Tensor:
    """Session of each of ``batch`` episodes: [B] (episode b -> b // (B / sessions))."""
    if sessions == 1:
        return torch.zeros(batch, dtype=torch.long, device=device)
    return torch.arange(batch, device=device) // (batch // sessions)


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


class TaskLearner:
    """One agent's tabular learner over ``sessions`` instances; see the module docstring for the interface."""

    kind = ""

    def __init__(self, config: LearnerConfig, n_obs: int, n_actions: int, gamma: float, sessions: int = 1,
                 device="cpu", generator: torch.Generator | None = None, confidence: bool = True):
        self.config, self.n_obs, self.n_actions, self.gamma = config, n_obs, n_actions, gamma
        self.sessions, self.device = sessions, torch.device(device)
        self.rng = generator or torch.Generator(device=self.device)
        self.tracks_confidence = confidence  # visit counts and |δ| averages (what advisers read)
        self.visits = torch.zeros(sessions, n_obs, device=self.device)
        self.td_avg = torch.zeros(sessions, n_obs, device=self.device)
        self.frames = 0
        self._all_valid = torch.ones(n_actions, dtype=torch.bool, device=self.device)
        self._offsets: dict[int, torch.Tensor] = {}  # batch size -> first table row of each episode's session

    def _rows(self, obs_index: torch.Tensor) -> torch.Tensor:
        batch = obs_index.shape[0]
        if batch not in self._offsets:
            self._offsets[batch] = session_rows(batch, self.sessions, self.device) * self.n_obs
        return self._offsets[batch] + obs_index

    def _count(self, obs_index: torch.Tensor) -> None:
        self.frames += obs_index.shape[0] // self.sessions

    def _record(self, rows: torch.Tensor, delta: torch.Tensor) -> None:
        """Visit counts and the moving average of |δ| (set to |δ| on the first visit)."""
        if not self.tracks_confidence:
            return
        visits, avg = self.visits.view(-1), self.td_avg.view(-1)
        visits.index_add_(0, rows, torch.ones_like(delta))
        rate = torch.where(visits[rows] <= 1, 1.0, self.config.td_ema)
        avg.index_add_(0, rows, rate * (delta.abs() - avg[rows]))

    def q_values(self, obs_index: torch.Tensor, of: int | None = None) -> torch.Tensor:
        raise NotImplementedError

    def act(self, obs_index: torch.Tensor, explore: bool) -> torch.Tensor:
        raise NotImplementedError

    def td_error(self, obs, action, reward, next_obs, terminated) -> torch.Tensor:
        """δ [B] of one transition per episode under the current tables (no update)."""
        raise NotImplementedError

    def update(self, obs, action, reward, next_obs, terminated) -> torch.Tensor:
        raise NotImplementedError

    def confidence(self, obs_index: torch.Tensor, use_td: bool) -> torch.Tensor:
        """ψ(s) of the AdHoc advisers: √visits(s), divided by the recent mean |δ| at s when ``use_td``."""
        rows = self._rows(obs_index)
        psi = self.visits.view(-1)[rows].sqrt()
        if use_td:
            psi = psi / self.td_avg.view(-1)[rows].clamp(min=1e-6)
        return psi

    def reset(self) -> None:
        self.visits.zero_()
        self.td_avg.zero_()
        self.frames = 0

    def _tables(self) -> dict[str, torch.Tensor]:
        return {"visits": self.visits, "td_avg": self.td_avg}

    def transplant(self, state: dict, session: int = 0) -> None:
        """Start every session from session ``session`` of a learner trained elsewhere (``state_dict()`` of the
        same kind). A source with a different number of observations is mapped row by row, observation s reading
        row min(s, S_source − 1) — e.g. hallways of different lengths; this project's choice for transfer."""
        for key, table in self._tables().items():
            src = state[key][session]
            rows = torch.arange(self.n_obs, device=self.device).clamp(max=src.shape[0] - 1)
            table.copy_(src.to(self.device)[rows].expand_as(table))
        self.frames = int(state["frames"])

    def state_dict(self) -> dict:
        return {"frames": self.frames, **{k: v.clone() for k, v in self._tables().items()}}

    def load_state_dict(self, state: dict) -> None:
        self.frames = int(state["frames"])
        for key, table in self._tables().items():
            table.copy_(state[key])


class TabularQLearner(TaskLearner):
    """Tabular Q-learning with ε-greedy exploration; β < 1 makes it hysteretic (``kind=hysteretic_q``)."""

    kind = "q"

    def __init__(self, config: LearnerConfig, *args, beta: float = 1.0, **kwargs):
        super().__init__(config, *args, **kwargs)
        self.beta = beta
        self.q = torch.full((self.sessions, self.n_obs, self.n_actions), float(config.init_q), device=self.device)

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    def q_values(self, obs_index, of=None):
        return self.q.view(-1, self.n_actions)[self._rows(obs_index)]

    def act(self, obs_index, explore):
        return epsilon_greedy(self.q_values(obs_index), self._all_valid, self.epsilon if explore else 0.0, self.rng)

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


class TabularActorCritic(TaskLearner):
    """Softmax policy over action preferences θ(s, ·) with a state-value critic V(s) (one-step TD actor-critic).

    δ = r + γ(1 − d)V(s') − V(s); V(s) += α δ; θ(s, ·) += α_actor δ (1[· = a] − π(·|s)). Its ``q_values`` are the
    preferences θ(s, ·): the softmax policy ranks actions by them, so they play the Q-values' role in importance and
    advice (this project's choice; the thesis does not define Q for its actor-critic learners).
    """

    kind = "actor_critic"

    def __init__(self, config: LearnerConfig, *args, **kwargs):
        super().__init__(config, *args, **kwargs)
        self.theta = torch.zeros(self.sessions, self.n_obs, self.n_actions, device=self.device)
        self.v = torch.zeros(self.sessions, self.n_obs, device=self.device)

    def q_values(self, obs_index, of=None):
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


def check_team(team: list[str], prefix: str) -> None:
    """ConfigError for a learner kind that does not exist (``team`` lists one kind per agent)."""
    bad = [k for k in team if k not in LEARNER_KINDS]
    if bad:
        raise ConfigError(f"{prefix}.team has unknown learner kinds {bad} (known: {', '.join(LEARNER_KINDS)}).")


def team_kinds(team: list[str], default: str, n_agents: int, env_name: str) -> list[str]:
    """Each agent's learner kind: ``team`` if given (one per agent), else ``default`` for everyone."""
    if team and len(team) != n_agents:
        raise ConfigError(f"algo.team lists {len(team)} learners for the {n_agents} agents of env={env_name}.")
    return list(team) or [default] * n_agents


def make_learner(kind: str, config: LearnerConfig, n_obs: int, n_actions: int, gamma: float, sessions: int,
                 device, generator: torch.Generator) -> TaskLearner:
    """A learner of ``kind`` (one of LEARNER_KINDS) for one agent."""
    args = (config, n_obs, n_actions, gamma)
    kwargs = {"sessions": sessions, "device": device, "generator": generator}
    if kind == "q":
        return TabularQLearner(*args, beta=1.0, **kwargs)
    if kind == "hysteretic_q":
        return TabularQLearner(*args, beta=config.beta, **kwargs)
    if kind == "actor_critic":
        return TabularActorCritic(*args, **kwargs)
    raise ValueError(f"unknown learner kind {kind!r} (known: {', '.join(LEARNER_KINDS)})")


def transitions(td: TensorDictBase, n_agents: int) -> list[tuple[torch.Tensor, ...]]:
    """Each agent's (obs, action, reward, next_obs, terminated) of one step of the batch, [B] each."""
    obs, action = td.get((GROUP, "observation_index")), td.get((GROUP, "action"))
    nxt = td.get("next")
    next_obs = nxt.get((GROUP, "observation_index"))
    reward, terminated = nxt.get((GROUP, "reward"))[..., 0], nxt.get((GROUP, "terminated"))[..., 0]
    return [(obs[:, i], action[:, i], reward[:, i], next_obs[:, i], terminated[:, i]) for i in range(n_agents)]


def team_act(learners: list[TaskLearner], obs_index: torch.Tensor, explore: bool) -> torch.Tensor:
    """[B, n] each agent's own action at its own observation."""
    return torch.stack([lrn.act(obs_index[:, i], explore) for i, lrn in enumerate(learners)], 1)


def team_update(learners: list[TaskLearner], td: TensorDictBase) -> float:
    """Every agent's update on its own transition of the step; the mean |δ|."""
    deltas = [lrn.update(*t) for lrn, t in zip(learners, transitions(td, len(learners)), strict=True)]
    return float(torch.stack(deltas).mean())
