"""Independent (optionally hysteretic) tabular Q-learning, batched over episodes: ``algo=iql`` (SPEC.md §3.5's
task-level learner, §1's independent learners).

Each agent i has its own table Q⁽ⁱ⁾[s, a] over its own discrete observation s (``("agents", "observation_index")``)
and learns from its own action and the team reward only:

    δ = r + γ(1 − terminated) max_a' Q⁽ⁱ⁾[s', a'] − Q⁽ⁱ⁾[s, a],   Q⁽ⁱ⁾[s, a] += α·w(δ)·δ,   w = 1 if δ ≥ 0 else β

β = 1 is plain Q-learning; β < 1 is hysteretic Q-learning (Matignon et al. 2007). With B parallel episodes, the c
samples of one step that hit the same (s, a), with rates α_j ∈ {α, βα}, are applied as one update that c sequential
updates would make against the same targets: Q += (1 − Π_j(1 − α_j)) · Σ_j α_j δ_j / Σ_j α_j (with B = 1 this is
the classic online update), so a frame is worth the same whatever B. ``sessions`` > 1 splits the batch into independent learner instances — a table of
shape [sessions, n, S, A], episode b belonging to session b // (B / sessions) — so many learners train in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from algorithms.base import Algorithm
from algorithms.exploration import epsilon_greedy, linear_schedule
from algorithms.tabular.learners import apply_tabular_update
from dectl.schema import ConfigError, param, prob
from envs.base import GROUP, EnvInfo

MAX_TABLE_ENTRIES = 200_000_000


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
    epsilon_frames: int = param(18_000, "frames over which ε decays linearly", ge=0)
    init_q: float = param(0.0, "initial Q value")

    def check(self, prefix: str) -> None:
        if self.num_envs % self.sessions:
            raise ConfigError(f"{prefix}.sessions ({self.sessions}) must divide {prefix}.num_envs ({self.num_envs}).")


class TabularQ(Algorithm):
    name = "iql"
    Config = TabularQConfig
    needs_discrete_observations = True
    metric_keys = ("td_error", "epsilon")

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        super().check_env(info)
        if info.obs_cardinality * info.n_agents * info.max_actions > MAX_TABLE_ENTRIES:
            raise ConfigError(
                f"algo={cls.name}: env={info.name} has {info.obs_cardinality:,} observations per agent, too many "
                "for a Q table; use a recurrent Q-network instead."
            )

    def __init__(self, config: TabularQConfig, info: EnvInfo, device, seed: int):
        super().__init__(config, info, device, seed)
        G, n, S, A = config.sessions, info.n_agents, info.obs_cardinality, info.max_actions
        self.q = torch.full((G, n, S, A), float(config.init_q), device=self.device)
        self._valid = self.valid_actions()
        self.per_session = config.num_envs // G

    @property
    def epsilon(self) -> float:
        c = self.config
        return linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_frames, self.frames)

    def _rows(self, obs_index: torch.Tensor) -> torch.Tensor:
        """Row of Q.view(-1, A) for each (episode, agent): [B, n]."""
        B, n = obs_index.shape
        G, _, S, _ = self.q.shape
        session = torch.arange(B, device=self.device) // (B // G) if G > 1 else torch.zeros(B, dtype=torch.long,
                                                                                         device=self.device)
        agent = torch.arange(n, device=self.device)
        return (session.unsqueeze(1) * n + agent) * S + obs_index

    def q_values(self, obs_index: torch.Tensor) -> torch.Tensor:
        """Q⁽ⁱ⁾(o⁽ⁱ⁾, ·) for each episode and agent: [B, n, A] (invalid actions −inf)."""
        q = self.q.view(-1, self.q.shape[-1])[self._rows(obs_index)]
        return q.masked_fill(~self._valid, -torch.inf)

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        q = self.q_values(td.get((GROUP, "observation_index")))
        action = epsilon_greedy(q, self._valid, self.epsilon if explore else 0.0, self.rng)
        td.set((GROUP, "action"), action)
        return td

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        super().learn(td)
        c, A = self.config, self.q.shape[-1]
        rows = self._rows(td.get((GROUP, "observation_index")))
        next_rows = self._rows(td.get(("next", GROUP, "observation_index")))
        action = td.get((GROUP, "action"))
        reward = td.get(("next", GROUP, "reward")).squeeze(-1)
        terminated = td.get(("next", GROUP, "terminated")).squeeze(-1)
        table = self.q.view(-1, A)
        next_value = table[next_rows].masked_fill(~self._valid, -torch.inf).max(-1).values
        target = reward + self.info.gamma * next_value * (~terminated).float()
        flat = (rows * A + action).reshape(-1)
        delta = (target - table.view(-1)[flat].view_as(target)).reshape(-1)
        rate = torch.where(delta < 0, c.lr * c.beta, c.lr)
        apply_tabular_update(self.q, flat, delta, rate)
        return {"td_error": float(delta.abs().mean())}

    def diagnostics(self) -> dict[str, float]:
        return {"epsilon": self.epsilon}

    def state_dict(self):
        return {**super().state_dict(), "q": self.q.clone()}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.q.copy_(state["q"])
