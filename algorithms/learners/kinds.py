"""The kinds of task-level learners and their options (docs/SPEC.md §3.4–3.5): ``algo.learner.kind`` for every
agent, or ``algo.team`` with one kind per agent.

``LEARNERS`` maps a kind to its class. A per-agent kind is a
:class:`~algorithms.learners.task_learner.TaskLearner` (the tabular ones, teamed by
:class:`~algorithms.tabular.team.TabularTeam`; agents may differ in kind); any other class is a whole
:class:`~algorithms.learners.team.Team` of one kind for every agent (the deep recurrent learners). A new kind is one
class and its entry here: ``LearnerConfig.kind``'s choices and help, :func:`check_team` and :func:`make_team` follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from algorithms.base import MAX_TABLE_ENTRIES
from algorithms.learners.task_learner import TaskLearner
from algorithms.learners.team import Team
from algorithms.recurrent.task_learners import MAX_CONFIDENCE_ROWS, HystereticRecurrentTeam, RecurrentTeam
from algorithms.tabular.learners import HystereticQLearner, TabularActorCritic, TabularQLearner
from algorithms.tabular.team import TabularTeam
from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import EnvInfo

LEARNERS: dict[str, type] = {cls.kind: cls for cls in (
    TabularQLearner, HystereticQLearner, TabularActorCritic, RecurrentTeam, HystereticRecurrentTeam)}
LEARNER_KINDS = tuple(LEARNERS)
RECURRENT_KINDS = tuple(kind for kind, cls in LEARNERS.items() if not issubclass(cls, TaskLearner))
"""The kinds that form a whole team (one kind for every agent): the deep recurrent learners."""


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

    kind: str = param("q", ", ".join(f"{k} ({cls.summary})" for k, cls in LEARNERS.items()), choices=LEARNER_KINDS)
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


def check_team(team: list[str], prefix: str) -> None:
    """ConfigError for a learner kind that does not exist (``team`` lists one kind per agent)."""
    bad = [k for k in team if k not in LEARNERS]
    if bad:
        raise ConfigError(f"{prefix}.team has unknown learner kinds {bad} (known: {', '.join(LEARNERS)}).")


def team_kinds(team: list[str], default: str, n_agents: int, env_name: str) -> list[str]:
    """Each agent's learner kind: ``team`` if given (one per agent), else ``default`` for everyone."""
    if team and len(team) != n_agents:
        raise ConfigError(f"algo.team lists {len(team)} learners for the {n_agents} agents of env={env_name}.")
    return list(team) or [default] * n_agents


def check_team_env(kinds: list[str], info: EnvInfo, algo: str, needs_index: bool = False) -> None:
    """ConfigError where the team cannot run on the environment: a tabular learner without discrete observations
    (or with too many), tabular and recurrent learners mixed, or an adviser reading observation indices
    (``needs_index``) on continuous observations."""
    recurrent = [k in RECURRENT_KINDS for k in kinds]
    if any(recurrent) and len(set(kinds)) > 1:
        raise ConfigError(f"algo={algo}: a team of recurrent learners has one kind for every agent (got {kinds}).")
    if not any(recurrent):
        if info.obs_cardinality is None:
            raise ConfigError(f"algo={algo} with tabular learners needs discrete observations, but env={info.name} "
                              f"has continuous {info.obs_dim}-dimensional ones; set algo.learner.kind=drqn.")
        if info.obs_cardinality * info.max_actions > MAX_TABLE_ENTRIES:
            raise ConfigError(f"algo={algo}: env={info.name} has {info.obs_cardinality:,} observations per agent, "
                              "too many for a Q table; set algo.learner.kind=drqn.")
    elif needs_index and (info.obs_cardinality or math.inf) > MAX_CONFIDENCE_ROWS:
        observations = ("continuous observations" if info.obs_cardinality is None else
                        f"{info.obs_cardinality:,} observations per agent (at most {MAX_CONFIDENCE_ROWS:,})")
        raise ConfigError(f"algo={algo} keeps its statistics per observation, but env={info.name} has "
                          f"{observations}.")


def make_team(kinds: list[str], config: LearnerConfig, info: EnvInfo, sessions: int, device,
              generator: torch.Generator, seed: int) -> Team:
    """The team of ``kinds`` (``team_kinds``; checked by ``check_team_env``) over ``sessions`` sessions."""
    first = LEARNERS[kinds[0]]
    if not issubclass(first, TaskLearner):  # a whole team of one kind
        return first(config, info, sessions, device, generator, seed)
    return TabularTeam([LEARNERS[kind](config, info.obs_cardinality, info.n_actions[i], info.gamma,
                                       sessions=sessions, device=device, generator=generator)
                        for i, kind in enumerate(kinds)])
