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
from envs.explicit_models import ExplicitModel, dectiger, recycling, strides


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
    """Cumulative sums [..., K] (float32) whose draws by ``searchsorted(right=True)`` never return an index of
    probability 0: every entry from the last positive one on is exactly 1."""
    cdf = probs.cumsum(-1)
    last = (probs > 0).cumsum(-1) == (probs > 0).sum(-1, keepdim=True)  # at or after the last positive entry
    return torch.where(last, torch.ones_like(cdf), cdf).float()


def draw(cdf_rows: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Categorical draws [B] from rows [B, K] of cumulative sums with uniforms u [B]."""
    return torch.searchsorted(cdf_rows, u.unsqueeze(-1), right=True).squeeze(-1).clamp_(max=cdf_rows.shape[-1] - 1)


class ExplicitDecPOMDP(BatchedDecPOMDP):
    """B copies of an explicit-model Dec-POMDP (module docstring)."""

    def __init__(self, config: ExplicitConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        model = config.model()
        model.check(f"env={config.name}")
        self._model = model
        self.n_obs = model.n_obs
        dev = torch.device(device)
        self.b0_cdf = inverse_cdf(model.b0).to(dev)
        self.T_cdf = inverse_cdf(model.T).to(dev)
        self.O_cdf = inverse_cdf(model.O).to(dev)
        self.R = model.R.float().to(dev)
        self.action_strides = torch.tensor(strides(model.n_actions), device=dev)
        self.last_action = torch.tensor(model.n_actions, device=dev) - 1
        self.obs_strides = torch.tensor(strides(model.n_obs), device=dev)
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
        s = draw(self.b0_cdf.expand(k, -1).contiguous(), self.rand(k, rows=rows))
        if idx is None:
            self.state.copy_(s)
            self.obs.copy_(self.obs_sizes.expand_as(self.obs))
        else:
            self.state[idx] = s
            self.obs[idx] = self.obs_sizes

    def _transition(self, action):
        B = self.batch_size[0]
        joint = (torch.minimum(action, self.last_action) * self.action_strides).sum(-1)
        reward = self.R[self.state, joint]
        self.state = draw(self.T_cdf[self.state, joint], self.rand(B))
        seen = draw(self.O_cdf[joint, self.state], self.rand(B))
        self.obs = torch.div(seen.unsqueeze(-1), self.obs_strides, rounding_mode="floor") % self.obs_sizes
        ended = torch.full_like(reward, self._model.finite, dtype=torch.bool) & (self.t + 1 >= self.horizon)
        return reward, ended, torch.zeros_like(ended)

    def _observe(self, idx=None):
        obs = self.obs.clone() if idx is None else self.obs[idx]  # the step's entries must not alias the state
        one_hot = torch.nn.functional.one_hot(obs, self.info.obs_dim).float()
        return one_hot, obs
