"""The algorithm interface every DecTL learner implements (ARCHITECTURE.md, STYLE.md "capability flags").

An algorithm is a class with a config schema and capability flags. The training loop (``dectl.train``) talks to it
only through TensorDicts in the canonical layout:

* ``act(td, explore)`` reads ``("agents", "observation")`` / ``("agents", "observation_index")`` [B, n, ...] and
  writes ``("agents", "action")`` [B, n] (int64);
* ``learn(td)`` receives the transitions of one environment step, shape [B], with ``"next"`` filled as
  ``step_and_maybe_reset`` returns it, and returns a dict of scalar diagnostics;
* ``state_dict()`` / ``load_state_dict()`` hold everything resuming needs (tensors and plain Python values only, so
  checkpoints load with ``torch.load(weights_only=True)``).

Incompatible algorithm × environment pairs are refused by :meth:`Algorithm.check_env` before any work.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from tensordict import TensorDictBase

from dectl.schema import ConfigError
from envs.base import EnvInfo


class Algorithm:
    """Base class: capability flags, the start-up check and the state contract."""

    name: ClassVar[str] = ""
    Config: ClassVar[type]
    supports_discrete_actions: ClassVar[bool] = True
    supports_continuous_actions: ClassVar[bool] = False
    needs_discrete_observations: ClassVar[bool] = False
    metric_keys: ClassVar[tuple[str, ...]] = ()
    """Columns this algorithm adds to metrics.csv (means of ``learn`` outputs and ``diagnostics``)."""
    runner: ClassVar[type | None] = None
    """A run loop of its own, ``runner(exp, run_dir, name).run(resume)``, instead of ``dectl.train.Trainer``."""

    def __init__(self, config: Any, info: EnvInfo, device: torch.device, seed: int):
        self.config = config
        self.info = info
        self.device = torch.device(device)
        self.rng = torch.Generator(device=self.device)
        self.rng.manual_seed(int(seed))
        self.frames = 0

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        """Raise ConfigError with one sentence when this algorithm cannot run on the environment."""
        if info.discrete_actions and not cls.supports_discrete_actions:
            raise ConfigError(f"algo={cls.name} does not support the discrete actions of env={info.name}.")
        if not info.discrete_actions and not cls.supports_continuous_actions:
            raise ConfigError(
                f"algo={cls.name} needs discrete actions, but env={info.name} has a continuous action space."
            )
        if cls.needs_discrete_observations and info.obs_cardinality is None:
            raise ConfigError(
                f"algo={cls.name} is tabular and needs discrete observations, but env={info.name} has "
                f"continuous {info.obs_dim}-dimensional observations."
            )

    @classmethod
    def check_config(cls, config: Any, info: EnvInfo) -> None:
        """Raise ConfigError where the algorithm's options do not fit this environment (after ``check_env``)."""

    @property
    def num_envs(self) -> int:
        """How many episodes the training environment steps at once."""
        return int(self.config.num_envs)

    def valid_actions(self) -> torch.Tensor:
        """[n, max_actions] bool: which actions each agent has (agents may have fewer than the maximum)."""
        counts = torch.tensor(self.info.n_actions, device=self.device)
        return torch.arange(self.info.max_actions, device=self.device) < counts.unsqueeze(-1)

    def random_actions(self, batch: int) -> torch.Tensor:
        """[batch, n] uniformly random valid actions."""
        scores = torch.rand(batch, self.info.n_agents, self.info.max_actions, generator=self.rng, device=self.device)
        return scores.masked_fill(~self.valid_actions(), -1.0).argmax(-1)

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        raise NotImplementedError

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        self.frames += td.batch_size[0]
        return {}

    def diagnostics(self) -> dict[str, float]:
        """Scalars of the current state (e.g. the exploration rate), logged with every evaluation."""
        return {}

    def session_metrics(self) -> dict[str, list[float]]:
        """Per-session totals (one value per independent session) for the run's summary, e.g. advice given."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.get_state(), "frames": self.frames}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.set_state(state["rng"])
        self.frames = int(state["frames"])


def linear_schedule(start: float, end: float, duration: int, step: int) -> float:
    """Linear interpolation from ``start`` to ``end`` over ``duration`` steps, then constant."""
    if duration <= 0:
        return end
    return start + (end - start) * min(1.0, step / duration)


def greedy(q: torch.Tensor, valid: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Argmax over the last dim of ``q`` among ``valid`` actions, ties broken uniformly at random."""
    q = q.masked_fill(~valid, -torch.inf)
    best = q == q.max(-1, keepdim=True).values
    scores = torch.rand(q.shape, generator=generator, device=q.device) + best.float()
    return scores.argmax(-1)
