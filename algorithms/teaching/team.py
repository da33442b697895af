"""The team of task-level learners that the teaching algorithms train (docs/SPEC.md §3.4–3.5), whatever its kind:
tabular learners, one object per agent (``algorithms/tabular/learners.py``), or deep recurrent ones, one
:class:`~algorithms.recurrent.task_learners.RecurrentTeam` with a view per agent. The advising code holds the
per-agent list and reaches the team through the functions here, which read a step's TensorDict.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from algorithms.base import MAX_TABLE_ENTRIES
from algorithms.recurrent.task_learners import (
    MAX_CONFIDENCE_ROWS,
    RecurrentLearner,
    RecurrentTeam,
    observation_index,
)
from algorithms.tabular.learners import (
    RECURRENT_KINDS,
    LearnerConfig,
    TaskLearner,
    make_learner,
    team_act,
    team_update,
    transitions,
)
from dectl.schema import ConfigError
from envs.base import EnvInfo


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
              generator: torch.Generator, seed: int) -> list[TaskLearner]:
    """One learner per agent (kinds from ``team_kinds``); recurrent kinds share one RecurrentTeam."""
    if kinds[0] in RECURRENT_KINDS:
        beta = config.beta if kinds[0] == "hdrqn" else 1.0
        return RecurrentTeam(config, beta, info, sessions, device, generator, seed).learners
    return [make_learner(kind, config, info.obs_cardinality, info.n_actions[i], info.gamma, sessions, device,
                         generator) for i, kind in enumerate(kinds)]


def recurrent_team(learners: list[TaskLearner]) -> RecurrentTeam | None:
    first = learners[0]
    return first.team if isinstance(first, RecurrentLearner) else None


def team_obs(td: TensorDictBase) -> torch.Tensor:
    """[B, n] what the learners' ``q_values`` are keyed by (observation indices; zeros on continuous observations)."""
    return observation_index(td)


def team_actions(learners: list[TaskLearner], td: TensorDictBase, explore: bool) -> torch.Tensor:
    """[B, n] each agent's own action at this step (ε-greedy when ``explore``). Call it once per step and before
    reading any value: a recurrent team observes the step here (and advances the states ``td`` carries)."""
    team = recurrent_team(learners)
    if team is not None:
        return team.act(td, explore)
    return team_act(learners, observation_index(td), explore)


def team_transitions(learners: list[TaskLearner], td: TensorDictBase) -> list[tuple[torch.Tensor, ...]]:
    """Each agent's (obs, action, reward, next_obs, terminated) of the step, [B] each (indices as ``team_obs``);
    a recurrent team keeps the step for its ``td_error``."""
    team = recurrent_team(learners)
    if team is None:
        return transitions(td, len(learners))
    team.stage(td)
    return [(torch.zeros(0),) * 5 for _ in learners]


def team_learn(learners: list[TaskLearner], td: TensorDictBase) -> float:
    """Every agent learns from its own transition of the step; the mean |δ|."""
    team = recurrent_team(learners)
    return team.learn(td) if team is not None else team_update(learners, td)


def team_epsilon(learners: list[TaskLearner]) -> float:
    eps = [lrn.epsilon for lrn in learners if hasattr(lrn, "epsilon")]
    return eps[0] if eps else float("nan")


def team_output_spec(learners: list[TaskLearner], spec, batch: int) -> None:
    team = recurrent_team(learners)
    if team is not None:
        team.output_spec(spec, batch)


def restart_team_episodes(learners: list[TaskLearner]) -> None:
    team = recurrent_team(learners)
    if team is not None:
        team.restart_episodes()


def team_state_dict(learners: list[TaskLearner]) -> list[dict] | dict:
    team = recurrent_team(learners)
    return team.state_dict() if team is not None else [lrn.state_dict() for lrn in learners]


def load_team_state(learners: list[TaskLearner], state) -> None:
    team = recurrent_team(learners)
    if team is not None:
        team.load_state_dict(state)
        return
    for lrn, s in zip(learners, state, strict=True):
        lrn.load_state_dict(s)
