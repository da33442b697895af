"""Deep recurrent task-level learners for advising and LeCTR (docs/SPEC.md §3.4–3.5): learner kinds ``drqn`` and
``hdrqn`` (hysteretic, β = ``learner.beta``).

One :class:`RecurrentTeam` trains the n agents' recurrent Q-networks of S independent sessions at once — Dec-HDRQN's
stacked networks, a CERT buffer per session and its gradient steps (``dec_hdrqn.py``) — and hands the advising code
one :class:`RecurrentLearner` per agent with the tabular learners' interface (``algorithms/tabular/learners.py``).
Episode b of a batch belongs to session b // (B / S), as there.

Values at a recurrent state. ``observe(td)`` runs once per step of a batch, before any value is read: every agent's
network takes every agent's current observation, each from a recurrent state of its own — agent j over its own
observations (its Q-values; the state Dec-HDRQN carries) and over each teammate i's (a *shadow* state per pair
(j, i): what j's network makes of i's observations so far). ``q_values(·, of=i)`` of agent j reads the latter,
Q_j(h_i), which is the protocol's Q_T(o_S) for a recurrent teacher j of student i. The states travel in the batch's
TensorDict (``("agents", "rnn_h" | "rnn_c" | "shadow_h" | "shadow_c")``, zeroed where ``is_init``), so training,
evaluation and rollout batches each keep their own. Values read after a gradient step are recomputed with the new
parameters at the same observation and entering state (VEG's "after").

Learning is Dec-HDRQN's on the executed (possibly advised) actions, with one batched gradient step for all sessions
that have warmed up every 1 / ``updates_per_frame`` steps (the sessions' steps kept in phase, so that a batch of S
sessions costs one update, not one per session whose warm-up ended on another step). The visit counts and |δ| averages the AdHoc
advisers read are kept per observation index where the domain has one; δ_t = r_t + γ(1 − d_t) max_a Q(o_{t+1},
h_t) − Q(o_t, h_{t−1})[a_t] of the agent's own stream, with the parameters before the step's update.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded

from algorithms.base import BatchedRun
from algorithms.exploration import epsilon_greedy, linear_schedule
from algorithms.recurrent.dec_hdrqn import CertTraining, DecHDRQNConfig
from algorithms.recurrent.per_run import UpdateCredit
from algorithms.recurrent.stacked_q import StackedRecurrentQ
from algorithms.tabular.learners import LearnerConfig, TaskLearner
from envs.base import GROUP, EnvInfo

STATE_KEYS = ("rnn_h", "rnn_c", "shadow_h", "shadow_c")
MAX_CONFIDENCE_ROWS = 1_000_000
"""Largest observation count for which visit counts (the AdHoc advisers' confidence) are kept per session."""


def observation_index(td: TensorDictBase) -> torch.Tensor:
    """[B, n] the agents' observation indices, zeros where the domain has none (continuous observations)."""
    index = td.get((GROUP, "observation_index"), None)
    if index is not None:
        return index
    return torch.zeros(td.get((GROUP, "observation")).shape[:2], dtype=torch.long, device=td.device)


class RecurrentTeam:
    """The team's recurrent learners over ``sessions`` sessions; see the module docstring."""

    def __init__(self, config: LearnerConfig, beta: float, info: EnvInfo, sessions: int, device,
                 generator: torch.Generator, seed: int):
        d = config.drqn
        self.config = drqn = DecHDRQNConfig(
            num_envs=1, lr=d.lr, beta=beta, epsilon_start=config.epsilon_start, epsilon_end=config.epsilon_end,
            epsilon_frames=config.epsilon_frames, trace_length=d.trace_length, batch_size=d.batch_size,
            buffer_episodes=d.buffer_episodes, warmup_episodes=d.warmup_episodes,
            updates_per_frame=d.updates_per_frame, target_update_every=d.target_update_every)
        self.info, self.n, self.S, self.device = info, info.n_agents, sessions, torch.device(device)
        runs = [BatchedRun(f"session={k}", seed * sessions + k, drqn)  # distinct over consecutive seeds
                for k in range(sessions)]
        with torch.random.fork_rng(devices=[]):  # the sessions' network initialisation seeds the global generator
            self.core = StackedRecurrentQ(runs, info, self.device, torch.Generator(device=self.device))
            self.training = CertTraining(self.core, drqn, [drqn] * sessions)
        self.credit = UpdateCredit(sessions, per_run=False)
        self.rng = generator
        self.frames = 0  # frames each session has seen (the ε schedule's clock)
        self.version = 0  # gradient steps so far (values cached at an older version are recomputed)
        self._step: tuple | None = None  # (observations, reset, entering states) of the last observed batch
        self._values: tuple[int, list[torch.Tensor]] | None = None
        self._staged: TensorDictBase | None = None
        confidence = info.obs_cardinality is not None and info.obs_cardinality <= MAX_CONFIDENCE_ROWS
        self.learners = [RecurrentLearner(self, i, config, info.obs_cardinality if confidence else 1,
                                          info.n_actions[i], info.gamma, sessions, device, generator, confidence)
                         for i in range(self.n)]

    @property
    def hidden(self) -> int:
        return self.core.hidden

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    # ------------------------------------------------------------------ recurrent states and values
    def _states_in(self, td: TensorDictBase) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """The states entering this step, per shift d = 0 … n−1 (d: agent j's network over agent (j + d) mod n's
        observations), each [B, n, H]."""
        B, n, H = td.batch_size[0], self.n, self.hidden
        own = td.get((GROUP, "rnn_h"), None), td.get((GROUP, "rnn_c"), None)
        if own[0] is None:
            zero = torch.zeros(B, n, H, device=self.device)
            return [(zero, zero)] * n
        shadow = [td.get((GROUP, k)).view(B, n, n - 1, H) for k in ("shadow_h", "shadow_c")]
        return [own] + [(shadow[0][:, :, d - 1], shadow[1][:, :, d - 1]) for d in range(1, n)]

    def _forward(self, obs, reset, state) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """One step of every agent's network: obs [B, n, d] (row j: what agent j's network sees), reset [B, n]."""
        return self.core.step(obs, state, reset)

    @torch.no_grad()
    def observe(self, td: TensorDictBase) -> None:
        """Every network at every agent's observation of this step; writes the next states into ``td``."""
        obs = td.get((GROUP, "observation")).float()
        B, n = obs.shape[:2]
        reset = td.get("is_init").view(B, 1).expand(B, n)
        states = self._states_in(td)
        values, after = [], []
        for d in range(n):
            q, state = self._forward(obs.roll(-d, 1), reset, states[d])
            values.append(q)
            after.append(state)
        self._step, self._values = (obs, reset, states), (self.version, values)
        td.set((GROUP, "rnn_h"), after[0][0])
        td.set((GROUP, "rnn_c"), after[0][1])
        for k, key in enumerate(("shadow_h", "shadow_c")):
            shadow = [after[d][k] for d in range(1, n)]
            td.set((GROUP, key), torch.stack(shadow, 2).view(B, n, -1))

    @torch.no_grad()
    def values(self) -> list[torch.Tensor]:
        """Per shift d, [B, n, A]: the observed step's values under the current parameters."""
        if self._step is None:
            raise RuntimeError("a recurrent learner's values were read before observe(td) saw the step")
        version, values = self._values
        if version != self.version:
            obs, reset, states = self._step
            values = [self._forward(obs.roll(-d, 1), reset, states[d])[0] for d in range(self.n)]
            self._values = (self.version, values)
        return values

    def pick(self, values: list[torch.Tensor], agent: int, of: int) -> torch.Tensor:
        """[B, A_agent] agent's values at agent ``of``'s history, from per-shift ``values`` [B, n, A]."""
        return values[(of - agent) % self.n][:, agent, : self.info.n_actions[agent]]

    def q(self, agent: int, of: int) -> torch.Tensor:
        """[B, A_agent] agent's values at agent ``of``'s current observation history."""
        return self.pick(self.values(), agent, of)

    @torch.no_grad()
    def next_values(self, td: TensorDictBase, own_only: bool = False) -> list[torch.Tensor]:
        """Per shift, [B, n, A]: values at the step's next observations (``td["next"]``), continuing the states that
        ``observe`` wrote into ``td`` (no episode start: the terminal observation of an ending episode);
        ``own_only``: shift 0 alone (each agent at its own history)."""
        obs = td.get(("next", GROUP, "observation")).float()
        B, n = obs.shape[:2]
        states = self._states_in(td)
        no_reset = torch.zeros(B, n, dtype=torch.bool, device=self.device)
        return [self._forward(obs.roll(-d, 1), no_reset, states[d])[0] for d in range(1 if own_only else n)]

    # ------------------------------------------------------------------ acting and learning
    @torch.no_grad()
    def act(self, td: TensorDictBase, explore: bool) -> torch.Tensor:
        """[B, n] each agent's ε-greedy (greedy unless ``explore``) action; observes the step first."""
        self.observe(td)
        q = self.values()[0]
        return epsilon_greedy(q, self.core.valid, self.epsilon if explore else 0.0, self.rng)

    def stage(self, td: TensorDictBase) -> None:
        """The step's transition (after the environment step), for ``td_error`` before and after the update."""
        self._staged = td

    @torch.no_grad()
    def td_errors(self) -> torch.Tensor:
        """[B, n] δ of the staged transition of each agent's own stream under the current parameters."""
        td = self._staged
        nxt = td.get("next")
        reward, terminated = nxt.get((GROUP, "reward"))[..., 0], nxt.get((GROUP, "terminated"))[..., 0]
        valid = self.core.valid
        target = self.next_values(td, own_only=True)[0].masked_fill(~valid, -torch.inf).max(-1).values
        taken = self.values()[0].gather(-1, td.get((GROUP, "action")).unsqueeze(-1)).squeeze(-1)
        return reward + self.info.gamma * target * (~terminated).float() - taken

    def learn(self, td: TensorDictBase) -> float:
        """Store the step in the CERT buffers, train; returns the mean |δ| of the step (before the update)."""
        self.stage(td)
        delta = self.td_errors()
        index = td.get((GROUP, "observation_index"), None)
        for i, lrn in enumerate(self.learners):
            if index is not None and lrn.tracks_confidence:
                lrn._record(lrn._rows(index[:, i]), delta[:, i])
        frames = td.batch_size[0] // self.S
        self.frames += frames
        self.training.store(td)
        betas = [self.config.beta] * self.S
        for active in self.credit.updates(frames, [self.config.updates_per_frame], self.training.ready()):
            self.training.update(active, betas)  # one batched step for every session that has warmed up
            self.version += 1
        for lrn in self.learners:
            lrn.frames = self.frames
        return float(delta.abs().mean())

    def output_spec(self, spec, batch: int) -> None:
        """Declare the recurrent states in an algorithm's output spec."""
        n, H = self.n, self.hidden
        for key in STATE_KEYS:
            width = H if key.startswith("rnn") else (n - 1) * H
            spec[GROUP, key] = Unbounded(shape=(batch, n, width), device=self.device)

    def restart_episodes(self) -> None:
        self.training.restart_episodes()

    def state_dict(self) -> dict:
        core = {"frames": self.frames, **self.core.state_dict(), **self.training.state_dict()}
        return {"core": core, "version": self.version, "credit": self.credit.state_dict(),
                "learners": [TaskLearner.state_dict(lrn) for lrn in self.learners]}

    def load_state_dict(self, state: dict) -> None:
        self.frames = int(state["core"]["frames"])
        self.core.load_state_dict(state["core"])
        self.training.load_state_dict(state["core"])
        self.version = int(state["version"])
        self.credit.load_state_dict(state["credit"])
        for lrn, s in zip(self.learners, state["learners"], strict=True):
            TaskLearner.load_state_dict(lrn, s)


class RecurrentLearner(TaskLearner):
    """Agent ``index``'s view of a :class:`RecurrentTeam` (the team acts, learns and holds the state)."""

    def __init__(self, team: RecurrentTeam, index: int, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.team, self.index = team, index
        self.kind = "hdrqn" if team.config.beta < 1 else "drqn"

    @property
    def epsilon(self) -> float:
        return self.team.epsilon

    def q_values(self, obs_index, of=None):
        return self.team.q(self.index, self.index if of is None else of)

    def act(self, obs_index, explore):
        raise RuntimeError("recurrent learners act as a team: algorithms.teaching.team.team_actions(learners, td, …)")

    def td_error(self, obs, action, reward, next_obs, terminated):
        return self.team.td_errors()[:, self.index]

    def update(self, obs, action, reward, next_obs, terminated):
        raise RuntimeError("recurrent learners learn as a team: algorithms.teaching.team.team_learn(learners, td)")

    def reset(self):
        raise RuntimeError("a recurrent team is rebuilt, not reset")

    def transplant(self, state, session=0):
        raise RuntimeError("recurrent learners cannot start from another learner's tables")
