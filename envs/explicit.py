"""Explicit-model Dec-POMDPs as batched domains (docs/SPEC.md §2.8): ``env=dectiger``, ``env=recycling``, ``env=dpomdp``.

The model (``envs/explicit_models.py``) is a problem's tensors over joint actions and observations, with the
discount and whether it is finite-horizon (the episode ends after ``horizon`` steps: terminated) or
infinite-horizon discounted (truncated at ``horizon`` for sampling; solved exactly by a linear system).

The environment samples every copy's initial state, next state and joint observation by inverse CDF from its own
generator (per seed block, so seed-batched runs are exact). Agent i observes only its own observation: one-hot in
``observation`` and its index in ``observation_index``; before the first step it observes a *start* symbol (index
|Ωᵢ|), so ``obs_cardinality`` is max |Ωᵢ| + 1. ``model()`` hands the float64 tensors to the exact evaluators of
``algorithms/fsc/`` (``envs.capabilities.HasExplicitModel``). The problems: Dec-Tiger (Nair et al. 2003), the
recycling robots (Amato, Bernstein & Zilberstein, UAI 2007) and any ``.dpomdp`` file (``envs/dpomdp.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from dectl.schema import ConfigError, param, prob
from envs.base import BatchedDecPOMDP
from envs.dpomdp import read_dpomdp
from envs.explicit_models import ExplicitModel, dectiger, joint_parts, recycling, strides


@dataclass
class ExplicitConfig:
    """Options every explicit-model domain has."""

    horizon: int = param(3, "steps per episode: the problem's horizon when finite, else the sampling cut-off", ge=1)

    def model(self) -> ExplicitModel:
        raise NotImplementedError


@dataclass
class DecTigerConfig(ExplicitConfig):
    """Dec-Tiger (docs/SPEC.md §2.8)."""

    name: str = param("dectiger", "environment name")
    listen_accuracy: float = prob(0.85, "probability that a listening agent hears the tiger's side")
    gamma: float = param(1.0, "discount factor", gt=0.0, le=1.0)
    finite: bool = param(True, "finite horizon (the value of horizon steps); false: infinite-horizon discounted "
                               "(needs gamma < 1)")

    def check(self, prefix: str) -> None:
        if not self.finite and self.gamma >= 1.0:
            raise ConfigError(f"{prefix}.gamma must be < 1 for an infinite-horizon problem (got {self.gamma}).")

    def model(self) -> ExplicitModel:
        b0, T, O, R = dectiger(self.listen_accuracy)  # noqa: E741
        return ExplicitModel(b0, T, O, R, (3, 3), (2, 2), self.gamma, self.finite, self.horizon,
                             ("tiger-left", "tiger-right"), (("listen", "open-left", "open-right"),) * 2,
                             (("hear-left", "hear-right"),) * 2)


@dataclass
class RecyclingConfig(ExplicitConfig):
    """The recycling robots (docs/SPEC.md §2.8): infinite-horizon, γ = 0.9."""

    name: str = param("recycling", "environment name")
    horizon: int = param(100, "sampling cut-off of an episode (γ^100 ≈ 3·10⁻⁵)", ge=1)
    gamma: float = param(0.9, "discount factor", gt=0.0, lt=1.0)

    def model(self) -> ExplicitModel:
        b0, T, O, R = recycling()  # noqa: E741
        return ExplicitModel(b0, T, O, R, (3, 3), (2, 2), self.gamma, False, self.horizon, ("high-high", "high-low",
                             "low-high", "low-low"), (("recharge", "search-small", "search-big"),) * 2,
                             (("high", "low"),) * 2)


@dataclass
class DpomdpConfig(ExplicitConfig):
    """A problem in the ``.dpomdp`` text format (docs/SPEC.md §2.8; ``envs/dpomdp.py``)."""

    name: str = param("dpomdp", "environment name")
    path: str | None = param(None, "the .dpomdp file")
    gamma: float | None = param(None, "discount factor (null: the file's discount)", gt=0.0, le=1.0)
    finite: bool = param(True, "finite horizon (the value of horizon steps); false: infinite-horizon discounted")

    def check(self, prefix: str) -> None:
        if not self.path:
            raise ConfigError(f"{prefix}.path must name a .dpomdp file.")
        if not Path(self.path).is_file():
            raise ConfigError(f"{prefix}.path={self.path} is not a file.")

    def model(self) -> ExplicitModel:
        return read_dpomdp(self.path, horizon=self.horizon, finite=self.finite, gamma=self.gamma)


def inverse_cdf(probs: torch.Tensor) -> torch.Tensor:
    """Cumulative sums [..., K] (float32) whose draws by :func:`draw` never return an index of probability 0: every
    entry from the last positive one on is exactly 1."""
    cdf = probs.cumsum(-1)
    last = (probs > 0).cumsum(-1) == (probs > 0).sum(-1, keepdim=True)  # at or after the last positive entry
    return torch.where(last, torch.ones_like(cdf), cdf).float()


def draw(cdf_rows: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Categorical draws [B] from rows [B, K] of :func:`inverse_cdf` with uniforms u [B]: the number of entries at
    most u (never an index of probability 0)."""
    return (u.unsqueeze(-1) >= cdf_rows).sum(-1).clamp_(max=cdf_rows.shape[-1] - 1)


def alias_tables(probs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Walker's alias tables (Vose's construction) of every row of ``probs`` [R, K]: ``keep`` [R, K] (float64) and
    ``alias`` [R, K] (int64). A draw picks a column j uniformly and keeps it with probability keep[j], else takes
    alias[j] — each outcome with its probability, a column of probability 0 never (its keep is 0)."""
    R, K = probs.shape
    keep = torch.zeros(R, K, dtype=torch.float64)
    alias = torch.arange(K).repeat(R, 1)
    for r in range(R):
        scaled = (probs[r].double() * K / probs[r].sum()).tolist()
        small = [j for j, q in enumerate(scaled) if q < 1.0]
        large = [j for j, q in enumerate(scaled) if q >= 1.0]
        while small and large:
            j, big = small.pop(), large[-1]
            keep[r, j], alias[r, j] = scaled[j], big
            scaled[big] -= 1.0 - scaled[j]
            if scaled[big] < 1.0:
                small.append(large.pop())
        for j in large + small:  # what is left is 1 up to rounding
            keep[r, j] = 1.0 if probs[r, j] > 0 else 0.0
            if probs[r, j] <= 0:
                alias[r, j] = int(torch.argmax(probs[r]))
    return keep, alias


class ExplicitDecPOMDP(BatchedDecPOMDP):
    """B copies of an explicit-model Dec-POMDP (module docstring)."""

    def __init__(self, config: ExplicitConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        model = config.model()
        model.check(f"env={config.name}")
        self._model = model
        self.n_obs = model.n_obs
        dev = torch.device(device)
        S, A = model.n_states, model.T.shape[1]
        self.b0_cdf = inverse_cdf(model.b0).to(dev)
        # the next state and the joint observation in one draw: P(s′, o | s, a) = T(s′ | s, a)·O(o | a, s′)
        outcome = model.T.unsqueeze(-1) * model.O.unsqueeze(0)  # [S, A, S′, W]
        W = outcome.shape[-1]
        keep, alias = alias_tables(outcome.reshape(S * A, S * W))
        self.outcomes = S * W
        self.keep, self.alias = keep.reshape(-1).to(dev), alias.reshape(-1).to(dev)
        self.next_state = (torch.arange(S * W, device=dev) // W)
        self.joint_obs = joint_parts(torch.arange(S * W, device=dev) % W, model.n_obs)  # [S′·W, n]
        self.R = model.R.float().reshape(-1).to(dev)  # [S·A]
        self.n_joint = A
        self.action_strides = torch.tensor(strides(model.n_actions), device=dev)
        self.last_action = torch.tensor(model.n_actions, device=dev) - 1
        self.unequal_actions = len(set(model.n_actions)) > 1
        self.obs_sizes = torch.tensor(model.n_obs, device=dev)
        self.state = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.obs = self.obs_sizes.expand(num_envs, -1).clone()  # the start symbol
        width = max(model.n_obs) + 1
        super().__init__(n_agents=model.n_agents, n_actions=model.n_actions, obs_dim=width, obs_cardinality=width,
                         horizon=model.horizon, gamma=model.gamma, num_envs=num_envs, device=dev, seed=seed)

    def model(self) -> ExplicitModel:
        return self._model

    def state_tensors(self):
        return {"t": self.t, "state": self.state, "obs": self.obs}

    def _init_state(self, idx):
        rows = idx if idx is not None else None
        k = self.batch_size[0] if idx is None else idx.numel()
        s = draw(self.b0_cdf.expand(k, -1), self.rand(k, rows=rows))
        if idx is None:
            self.state.copy_(s)
            self.obs.copy_(self.obs_sizes.expand_as(self.obs))
        else:
            self.state[idx] = s
            self.obs[idx] = self.obs_sizes

    def _transition(self, action):
        B = self.batch_size[0]
        if self.unequal_actions:  # an agent's labels beyond its own count mean its last action
            action = torch.minimum(action, self.last_action)
        joint = action[:, 0] * self.action_strides[0]
        for i in range(1, self.n_agents):
            joint = joint + action[:, i] * self.action_strides[i]
        row = self.state * self.n_joint + joint
        reward = self.R[row]
        u = self.rand(B) * self.outcomes
        column = u.long().clamp_(max=self.outcomes - 1)
        slot = row * self.outcomes + column
        drawn = torch.where(u - column < self.keep[slot], column, self.alias[slot])
        self.state, self.obs = self.next_state[drawn], self.joint_obs[drawn]
        ended = torch.full_like(reward, self._model.finite, dtype=torch.bool) & (self.t + 1 >= self.horizon)
        return reward, ended, torch.zeros_like(ended)

    def observation_index(self):
        return self.obs.clone()

    def _observe(self, idx=None):
        obs = self.obs.clone() if idx is None else self.obs[idx]  # the step's entries must not alias the state
        one_hot = torch.nn.functional.one_hot(obs, self.info.obs_dim).float()
        return one_hot, obs
