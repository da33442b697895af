"""Independent (optionally hysteretic) tabular Q-learning: ``algo=iql`` (docs/SPEC.md §1's independent learners,
§3.4's task-level learner).

Each agent i has its own table Q⁽ⁱ⁾[s, a] over its own discrete observation s (``("agents", "observation_index")``)
and learns from its own action and the team reward only — a :class:`~algorithms.tabular.team.TabularTeam` of the
:class:`~algorithms.tabular.learners.TabularQLearner` that the teaching algorithms use:

    δ = r + γ(1 − terminated) max_a' Q⁽ⁱ⁾[s', a'] − Q⁽ⁱ⁾[s, a],   Q⁽ⁱ⁾[s, a] += α·w(δ)·δ,   w = 1 if δ ≥ 0 else β

β = 1 is plain Q-learning; β < 1 is hysteretic Q-learning (Matignon et al. 2007). With B parallel episodes, the
samples of one step that hit the same (s, a) are applied as sequential updates against the same targets would be
(``apply_tabular_update``), so a frame is worth the same whatever B. ``sessions`` > 1 splits the batch into
independent learner instances — episode b belonging to session b // (B / sessions) — so many learners train in one
call; ε decays over the frames each session has seen.
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDictBase

from algorithms.base import Algorithm
from algorithms.learners.kinds import LearnerConfig
from algorithms.tabular.learners import TabularQLearner
from algorithms.tabular.team import TabularTeam
from dectl.schema import ConfigError, param, prob
from envs.base import GROUP, EnvInfo


@dataclass
class TabularQConfig:
    """Independent tabular Q-learning."""

    name: str = param("iql", "algorithm name")
    num_envs: int = param(1, "episodes stepped in parallel (B); B > 1 shares each table across episodes", ge=1)
    sessions: int = param(1, "independent learner instances sharing the batch (must divide num_envs)", ge=1)
    lr: float = param(0.1, "learning rate α", gt=0.0, le=1.0)
    beta: float = param(1.0, "hysteresis: learning-rate factor for negative TD errors (1 = plain Q-learning)",
                        gt=0.0, le=1.0)
    epsilon_start: float = prob(1.0, "initial exploration rate")
    epsilon_end: float = prob(0.05, "final exploration rate")
    epsilon_frames: int = param(18_000, "frames (per session) over which ε decays linearly", ge=0)
    init_q: float = param(0.0, "initial Q value")

    def check(self, prefix: str) -> None:
        if self.num_envs % self.sessions:
            raise ConfigError(f"{prefix}.sessions ({self.sessions}) must divide {prefix}.num_envs ({self.num_envs}).")

    def learner(self) -> LearnerConfig:
        return LearnerConfig(kind="q" if self.beta == 1.0 else "hysteretic_q", lr=self.lr, beta=self.beta,
                             epsilon_start=self.epsilon_start, epsilon_end=self.epsilon_end,
                             epsilon_frames=self.epsilon_frames, init_q=self.init_q)


class TabularQ(Algorithm):
    name = "iql"
    Config = TabularQConfig
    needs_discrete_observations = True
    metric_keys = ("td_error", "epsilon")

    def __init__(self, config: TabularQConfig, info: EnvInfo, device, seed: int):
        super().__init__(config, info, device, seed)
        self.team = TabularTeam([
            TabularQLearner(config.learner(), info.obs_cardinality, info.n_actions[i], info.gamma, config.sessions,
                            self.device, self.rng, beta=config.beta, confidence=False)
            for i in range(info.n_agents)
        ])

    @property
    def epsilon(self) -> float:
        return self.team.learners[0].epsilon

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        td.set((GROUP, "action"), self.team.act(td, explore))
        return td

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        super().learn(td)
        return {"td_error": self.team.learn(td)}

    def diagnostics(self) -> dict[str, float]:
        return {"epsilon": self.epsilon}

    def state_dict(self):
        return {**super().state_dict(), "learners": self.team.state_dict()}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.team.load_state_dict(state["learners"])
