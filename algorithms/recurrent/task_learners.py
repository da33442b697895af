"""Deep recurrent task-level learners for advising and LeCTR (docs/SPEC.md §3.4–3.5): learner kinds ``drqn`` and
``hdrqn`` (hysteretic, β = ``learner.beta``), a :class:`~algorithms.learners.team.Team` of one kind for all agents.

One :class:`RecurrentTeam` trains the n agents' recurrent Q-networks of S independent sessions at once: it holds
Dec-HDRQN's stacked networks (``stacked_q.py``, one block of rows per session) and its learning (``dec_hdrqn.py``'s
``CertTraining``: a CERT buffer per session and its gradient steps). Its ``learners`` are one
:class:`RecurrentLearner` per agent, which keeps that agent's frames and the AdHoc advisers' statistics. Episode b of
a batch belongs to session b // (B / S).

Values at a recurrent state. ``act(td)`` observes the step once, before any value is read: every agent's network
takes every agent's current observation, each from a recurrent state of its own — agent j over its own observations
(its Q-values; the state Dec-HDRQN carries) and over each teammate i's (a *shadow* state per pair (j, i): what j's
network makes of i's observations so far). ``values(j, i, ·)`` reads the latter, Q_j(h_i), which is the protocol's
Q_T(o_S) for a recurrent teacher j of student i. The states travel in the batch's TensorDict (``("agents", "rnn_h"
| "rnn_c" | "shadow_h" | "shadow_c")``, zeroed where ``is_init``), so training, evaluation and rollout batches each
keep their own. Values read after a gradient step are recomputed with the new parameters at the same observation and
entering state (VEG's "after").

Learning is Dec-HDRQN's on the executed (possibly advised) actions, with one batched gradient step for all sessions
that have warmed up every 1 / ``updates_per_frame`` steps (``per_run.py``'s ``UpdateCredit`` in phase: a batch of S
sessions costs one update, not one per session whose warm-up ended on another step). The visit counts and |δ|
averages the AdHoc advisers read are kept per observation index where the domain has one; δ_t = r_t + γ(1 − d_t)
max_a Q(o_{t+1}, h_t) − Q(o_t, h_{t−1})[a_t] of the agent's own stream, with the parameters before the step's update.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from algorithms.base import BatchedRun
from algorithms.exploration import epsilon_greedy, linear_schedule
from algorithms.learners.task_learner import TaskLearner
from algorithms.recurrent.dec_hdrqn import CertTraining, DecHDRQNConfig
from algorithms.recurrent.per_run import UpdateCredit
from algorithms.recurrent.stacked_q import StackedRecurrentQ, State
from envs.base import GROUP, EnvInfo

STATE_KEYS = ("rnn_h", "rnn_c", "shadow_h", "shadow_c")
MAX_CONFIDENCE_ROWS = 1_000_000
"""Largest observation count for which visit counts (the AdHoc advisers' confidence) are kept per session."""


class RecurrentTeam:
    """The team's recurrent learners (``kind=drqn``: β = 1) over ``sessions`` sessions; see the module docstring.
    ``config`` is the team's ``LearnerConfig`` (``algorithms/learners/kinds.py``)."""

    kind = "drqn"
    summary = "deep recurrent Q-network, any observations"
    hysteretic = False

    def __init__(self, config, info: EnvInfo, sessions: int, device, generator: torch.Generator, seed: int):
        d = config.drqn
        self.config = drqn = DecHDRQNConfig(
            num_envs=1, lr=d.lr, beta=config.beta if self.hysteretic else 1.0, epsilon_start=config.epsilon_start,
            epsilon_end=config.epsilon_end, epsilon_frames=config.epsilon_frames, trace_length=d.trace_length,
            batch_size=d.batch_size, buffer_episodes=d.buffer_episodes, warmup_episodes=d.warmup_episodes,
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
        self.learners = [RecurrentLearner(self, config, info.obs_cardinality if confidence else 1, info.n_actions[i],
                                          info.gamma, sessions, device, generator, confidence)
                         for i in range(self.n)]

    @property
    def hidden(self) -> int:
        return self.core.hidden

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    # ------------------------------------------------------------------ recurrent states and values
    def _states_in(self, td: TensorDictBase) -> list[State]:
        """The states entering this step, per shift d = 0 … n−1 (d: agent j's network over agent (j + d) mod n's
        observations), each [B, n, H]."""
        B, n, H = td.batch_size[0], self.n, self.hidden
        own = td.get((GROUP, "rnn_h"), None), td.get((GROUP, "rnn_c"), None)
        if own[0] is None:
            zero = torch.zeros(B, n, H, device=self.device)
            return [(zero, zero)] * n
        shadow = [td.get((GROUP, k)).view(B, n, n - 1, H) for k in ("shadow_h", "shadow_c")]
        return [own] + [(shadow[0][:, :, d - 1], shadow[1][:, :, d - 1]) for d in range(1, n)]

    @torch.no_grad()
    def observe(self, td: TensorDictBase) -> None:
        """Every network at every agent's observation of this step; writes the next states into ``td``."""
        obs = td.get((GROUP, "observation")).float()
        B, n = obs.shape[:2]
        reset = td.get("is_init").view(B, 1).expand(B, n)
        states = self._states_in(td)
        values, after = [], []
        for d in range(n):
            q, state = self.core.step(obs.roll(-d, 1), states[d], reset)
            values.append(q)
            after.append(state)
        self._step, self._values = (obs, reset, states), (self.version, values)
        td.set((GROUP, "rnn_h"), after[0][0])
        td.set((GROUP, "rnn_c"), after[0][1])
        for k, key in enumerate(("shadow_h", "shadow_c")):
            shadow = [after[d][k] for d in range(1, n)]
            td.set((GROUP, key), torch.stack(shadow, 2).view(B, n, -1))

    @torch.no_grad()
    def _shifted(self) -> list[torch.Tensor]:
        """Per shift d, [B, n, A]: the observed step's values under the current parameters."""
        if self._step is None:
            raise RuntimeError("a recurrent team's values were read before act(td) observed the step")
        version, values = self._values
        if version != self.version:
            obs, reset, states = self._step
            values = [self.core.step(obs.roll(-d, 1), states[d], reset)[0] for d in range(self.n)]
            self._values = (self.version, values)
        return values

    def _pick(self, values: list[torch.Tensor], agent: int, of: int) -> torch.Tensor:
        """[B, A_agent] agent's values at agent ``of``'s history, from per-shift ``values`` [B, n, A]."""
        return values[(of - agent) % self.n][:, agent, : self.info.n_actions[agent]]

    def values(self, agent: int, of: int, obs: torch.Tensor | None = None) -> torch.Tensor:
        """[B, A_agent] agent's values at agent ``of``'s current observation history (``obs`` is not read)."""
        return self._pick(self._shifted(), agent, of)

    @torch.no_grad()
    def _next_shifted(self, td: TensorDictBase, own_only: bool = False, following: TensorDictBase | None = None
                      ) -> list[torch.Tensor]:
        """Per shift, [B, n, A]: values at the step's next observations (``td["next"]``), continuing the states that
        ``observe`` wrote into ``td`` (no episode start: the terminal observation of an ending episode);
        ``own_only``: shift 0 alone (each agent at its own history). Given ``following`` (the TensorDict the next
        step starts from), at its observations instead, from a fresh state where it starts an episode."""
        source = td.get("next") if following is None else following
        obs = source.get((GROUP, "observation")).float()
        B, n = obs.shape[:2]
        states = self._states_in(td)
        reset = torch.zeros(B, n, dtype=torch.bool, device=self.device)
        if following is not None:
            reset = following.get("is_init").view(B, 1).expand(B, n)
        return [self.core.step(obs.roll(-d, 1), states[d], reset)[0] for d in range(1 if own_only else n)]

    def next_values(self, td: TensorDictBase, following: TensorDictBase | None = None
                    ) -> Callable[[int, int], torch.Tensor]:
        shifted = self._next_shifted(td, following=following)
        return lambda agent, of: self._pick(shifted, agent, of)

    # ------------------------------------------------------------------ acting and learning
    @torch.no_grad()
    def act(self, td: TensorDictBase, explore: bool) -> torch.Tensor:
        """[B, n] each agent's ε-greedy (greedy unless ``explore``) action; observes the step first."""
        self.observe(td)
        q = self._shifted()[0]
        return epsilon_greedy(q, self.core.valid, self.epsilon if explore else 0.0, self.rng)

    def stage(self, td: TensorDictBase) -> None:
        self._staged = td

    @torch.no_grad()
    def td_errors(self) -> torch.Tensor:
        td = self._staged
        nxt = td.get("next")
        reward, terminated = nxt.get((GROUP, "reward"))[..., 0], nxt.get((GROUP, "terminated"))[..., 0]
        valid = self.core.valid
        target = self._next_shifted(td, own_only=True)[0].masked_fill(~valid, -torch.inf).max(-1).values
        taken = self._shifted()[0].gather(-1, td.get((GROUP, "action")).unsqueeze(-1)).squeeze(-1)
        return reward + self.info.gamma * target * (~terminated).float() - taken

    def learn(self, td: TensorDictBase) -> float:
        """Record the step's confidence statistics, store it in the CERT buffers, train; the mean |δ| of the step
        (before the update)."""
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

    def output_spec(self, spec: Composite, batch: int) -> Composite:
        n, H = self.n, self.hidden
        for key in STATE_KEYS:
            width = H if key.startswith("rnn") else (n - 1) * H
            spec[GROUP, key] = Unbounded(shape=(batch, n, width), device=self.device)
        return spec

    def restart_episodes(self) -> None:
        self.training.restart_episodes()

    def state_dict(self) -> dict:
        core = {"frames": self.frames, **self.core.state_dict(), **self.training.state_dict()}
        return {"core": core, "version": self.version, "credit": self.credit.state_dict(),
                "learners": [lrn.state_dict() for lrn in self.learners]}

    def load_state_dict(self, state: dict) -> None:
        self.frames = int(state["core"]["frames"])
        self.core.load_state_dict(state["core"])
        self.training.load_state_dict(state["core"])
        self.version = int(state["version"])
        self.credit.load_state_dict(state["credit"])
        for lrn, s in zip(self.learners, state["learners"], strict=True):
            lrn.load_state_dict(s)


class HystereticRecurrentTeam(RecurrentTeam):
    """``kind=hdrqn``: the recurrent team with hysteresis β = ``learner.beta``."""

    kind = "hdrqn"
    summary = "hysteretic drqn"
    hysteretic = True


class RecurrentLearner(TaskLearner):
    """One agent of a :class:`RecurrentTeam`: its counts and confidence statistics (the team acts and learns)."""

    def __init__(self, team: RecurrentTeam, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.team, self.kind = team, team.kind

    @property
    def epsilon(self) -> float:
        return self.team.epsilon
