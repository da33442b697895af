"""Teaching algorithms: task-level learners + the advising protocol + one adviser (docs/SPEC.md §3.4).

``algo=<heuristic>`` for each baseline of ``algorithms/teaching/heuristics.py``. A run trains ``sessions`` independent teams
at once (one episode stream per session; a batch slot per session), each team of task-level learners from scratch
with advising on; evaluations are greedy task-level policies with advising off, episode b of the evaluation batch
being played by session b // (M / sessions). Every evaluation row also carries the advising accounting (per session,
summed over agents, since the start): advice requested / given / used, budget left and communication cost paid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical

from algorithms.base import Algorithm
from algorithms.learners.kinds import (
    RECURRENT_KINDS,
    LearnerConfig,
    check_team,
    check_team_env,
    make_team,
    team_kinds,
)
from algorithms.learners.team import observation_index
from algorithms.teaching.advising import Adviser, AdvisingProtocol
from algorithms.teaching.draws import Draws
from algorithms.teaching.heuristics import (
    AdHoc,
    AskImportant,
    AskUncertain,
    CorrectImportant,
    EarlyAdvising,
    EarlyCorrecting,
    ImportanceAdvising,
    NoTeaching,
    QTeaching,
)
from dectl.loading import load_object
from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import GROUP, EnvInfo


@dataclass
class TeachingConfig:
    """Independent task-level learners that may advise each other (no_teaching: they do not)."""

    name: str = param("no_teaching", "algorithm name")
    sessions: int = param(1, "independent sessions (teams) trained at once, one batch slot each", ge=1)
    learner: LearnerConfig = param(help="the task-level learners' hyperparameters", factory=LearnerConfig)
    team: list[str] = param(help="per-agent learner kinds (q, hysteretic_q, actor_critic; drqn or hdrqn for the "
                                 "whole team); [] = learner.kind for every agent", factory=list)
    budget: int | None = param(1000, "advice each agent may give per session (null = unlimited)", ge=0)
    cost: float = param(0.0, "communication cost c per advice exchanged (accounted in the metrics)", ge=0.0)
    priority: list[int] | None = param(None, "fixed order in which teammates answer a student (null: i+1, i+2, …)")
    share_intended: bool = param(True, "students announce their intended action to teachers (for I_T(s, â))")
    obs_map: str | None = param(None, "module:callable (student, teacher, obs_index) -> teacher's obs_index")

    def check(self, prefix: str) -> None:
        check_ranges(self.learner, f"{prefix}.learner")
        check_team(self.team, prefix)


@dataclass
class ThresholdConfig(TeachingConfig):
    threshold: float = param(0.05, "importance threshold k of the rule")


@dataclass
class QTeachingConfig(ThresholdConfig):
    threshold: float = param(0.0, "k: the teacher is rewarded I_T(s, â) − k when it advises")
    teach_lr: float = param(0.1, "step size of the teacher's advise/silent values", gt=0.0, le=1.0)
    teach_epsilon: float = prob(0.1, "the teacher's exploration rate over advise/silent")


@dataclass
class AdHocConfig(TeachingConfig):
    upsilon_ask: float = param(0.5, "υ_a: the student asks with probability (1 + υ_a)^(−ψ(s))", gt=0.0)
    upsilon_give: float = param(1.5, "υ_b: the teacher gives with probability 1 − (1 + υ_b)^(−ψ(s))", gt=0.0)


class TeachingAlgorithm(Algorithm):
    """Base of the ``algo=<heuristic>`` classes; subclasses set ``name``, ``Config`` and ``make_adviser``."""

    Config: ClassVar[type] = TeachingConfig
    min_agents = 2
    reads_observation_index: ClassVar[bool] = False
    """The adviser keeps statistics per observation index (visit counts, tables): no continuous observations."""
    metric_keys = ("td_error", "epsilon", "advice_requested", "advice_given", "advice_used", "budget_left",
                   "comm_cost")

    def __init__(self, config: TeachingConfig, info: EnvInfo, device, seed: int):
        super().__init__(config, info, device, seed)
        kinds = team_kinds(config.team, config.learner.kind, info.n_agents, info.name)
        self.team = make_team(kinds, config.learner, info, config.sessions, self.device, self.rng, seed)
        obs_map = load_object(config.obs_map, "algo.obs_map") if config.obs_map else None
        self.protocol = AdvisingProtocol(self.team, config.sessions, config.budget, config.cost,
                                         config.priority, config.share_intended, obs_map, self.device)
        self.adviser = self.make_adviser()

    @classmethod
    def check_config(cls, config: TeachingConfig, info: EnvInfo) -> None:
        kinds = team_kinds(config.team, config.learner.kind, info.n_agents, info.name)
        check_team_env(kinds, info, cls.name, cls.reads_observation_index)
        if config.obs_map and kinds[0] in RECURRENT_KINDS:
            raise ConfigError("algo.obs_map maps observation indices for tabular teachers; recurrent teachers read "
                              "the student's observations themselves.")

    def make_adviser(self) -> Adviser:
        return make_heuristic(self.name, self.config, self.info, self.config.sessions, Draws(self.rng), self.device)

    @property
    def num_envs(self) -> int:
        return int(self.config.sessions)

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        intended = self.team.act(td, explore)
        if not explore:  # greedy evaluation of the task-level policies, no advising
            td.set((GROUP, "action"), intended)
            return td
        step = self.protocol.step(self.adviser, observation_index(td), intended)
        td.set((GROUP, "action"), step.action)
        td.set((GROUP, "intended_action"), step.intended)
        td.set((GROUP, "advised"), step.advised)
        return td

    def output_spec(self, batch: int):
        spec = super().output_spec(batch)
        shape = (batch, self.info.n_agents)
        spec[GROUP, "intended_action"] = Categorical(self.info.max_actions, shape=shape, device=self.device)
        spec[GROUP, "advised"] = Categorical(2, shape=shape, dtype=torch.bool, device=self.device)
        return self.team.output_spec(spec, batch)

    def restart_episodes(self) -> None:
        self.team.restart_episodes()

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        super().learn(td)
        return {"td_error": self.team.learn(td)}

    def diagnostics(self) -> dict[str, float]:
        return {"epsilon": self.team.epsilon, **self.protocol.metrics()}

    def session_metrics(self) -> dict[str, list[float]]:
        return {"advice_given": self.protocol.counts["given"].sum(1).tolist()}

    def state_dict(self):
        return {**super().state_dict(), "learners": self.team.state_dict(),
                "protocol": self.protocol.state_dict(), "adviser": self.adviser.state_dict()}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.team.load_state_dict(state["learners"])
        self.protocol.load_state_dict(state["protocol"])
        self.adviser.load_state_dict(state["adviser"])


HEURISTICS: dict[str, tuple[type, object, str]] = {  # name: (config schema, adviser builder, summary)
    "no_teaching": (TeachingConfig, lambda c, info, g, draws, dev: NoTeaching(), "Independent learners, no advising."),
    "ask_important": (ThresholdConfig, lambda c, info, g, draws, dev: AskImportant(c.threshold, draws),
                      "Student asks when I_S(s, â) > k."),
    "ask_uncertain": (ThresholdConfig, lambda c, info, g, draws, dev: AskUncertain(c.threshold, draws),
                      "Student asks when I_S(s, â) < k."),
    "early_advising": (TeachingConfig, lambda c, info, g, draws, dev: EarlyAdvising(draws),
                       "Teacher advises until its budget is spent."),
    "importance_advising": (ThresholdConfig, lambda c, info, g, draws, dev: ImportanceAdvising(c.threshold, draws),
                            "Teacher advises when I_T ≥ k."),
    "early_correcting": (TeachingConfig, lambda c, info, g, draws, dev: EarlyCorrecting(draws),
                         "Teacher advises when π_S(s) ≠ π_T(s)."),
    "correct_important": (ThresholdConfig, lambda c, info, g, draws, dev: CorrectImportant(c.threshold, draws),
                          "Teacher advises when I_T(s) ≥ k and π_S(s) ≠ π_T(s)."),
    "q_teaching": (QTeachingConfig,
                   lambda c, info, g, draws, dev: QTeaching(c.threshold, c.teach_lr, c.teach_epsilon, g, info.n_agents,
                                                          info.obs_cardinality, draws, dev),
                   "Teacher learns when to advise, rewarded I_T(s, â) − k."),
    "adhoc_visit": (AdHocConfig, lambda c, info, g, draws, dev: AdHoc(c.upsilon_ask, c.upsilon_give, False, draws),
                    "AdHocVisit: confidence from visit counts."),
    "adhoc_td": (AdHocConfig, lambda c, info, g, draws, dev: AdHoc(c.upsilon_ask, c.upsilon_give, True, draws),
                 "AdHocTD: confidence from visit counts and TD errors."),
}


def make_heuristic(name: str, config, info: EnvInfo, sessions: int, draws: Draws, device) -> Adviser:
    """The adviser of heuristic ``name``, its random choices from ``draws``; ``config`` None takes that heuristic's
    defaults."""
    schema, build_adviser, _ = HEURISTICS[name]
    return build_adviser(config if config is not None else schema(name=name), info, sessions, draws, device)


INDEXED = ("q_teaching", "adhoc_visit", "adhoc_td")
"""Heuristics whose statistics are per observation index (Q-teaching's table, the AdHoc visit counts)."""

TEACHING_ALGORITHMS = [
    type(name, (TeachingAlgorithm,), {"name": name, "Config": schema, "__doc__": doc,
                                      "reads_observation_index": name in INDEXED})
    for name, (schema, _, doc) in HEURISTICS.items()
]
