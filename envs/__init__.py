"""DecTL environments: batched Dec-POMDP domains (docs/SPEC.md §2) and their registry.

``ENVS[name]`` is an :class:`EnvSpec`, the one record of everything DecTL knows about an environment before it builds
one: its config schema, its class and factory, whether it is DecTL's own batched domain or an adapter around an
external simulator, whether a batch may hold several seeds' runs, whether it may be a task of ``env=multitask``
and whether it has a PettingZoo view. What a built environment can do beyond the contract is declared by the
protocols of ``envs/capabilities.py``.

``make_env(config, num_envs, device, seed)`` builds a TorchRL environment in the canonical multi-agent layout from an
env config (a mapping with ``name`` and the options of that environment's schema); ``pettingzoo_env(name, **options)``
gives the same environment as a PettingZoo ``ParallelEnv``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from dectl.schema import ConfigError, build
from envs.base import GROUP, BatchedDecPOMDP, EnvInfo
from envs.capture import CaptureEnv, MamtConfig, MastConfig
from envs.classifier_streams import ClassifierStreamsConfig, ClassifierStreamsEnv
from envs.explicit import DecTigerConfig, DpomdpConfig, ExplicitDecPOMDP, RecyclingConfig
from envs.external import PettingZooBatch, PettingZooConfig, external_info, make_external
from envs.goal_games import GoalGameEnv, HallwayConfig, RoomConfig
from envs.highway import DrivingBatch, HighwayConfig, IntersectionConfig
from envs.multitask import MultitaskConfig, MultitaskEnv, check_multitask
from envs.namo import NamoConfig, NamoEnv
from envs.nuclear import NuclearConfig, NuclearEnv
from envs.pettingzoo_view import DecPOMDPParallelEnv
from envs.quadrotor import QuadrotorConfig, QuadrotorEnv
from envs.relief import ReliefConfig, ReliefEnv
from envs.repeated_game import RepeatedGameConfig, RepeatedGameEnv


@dataclass(frozen=True)
class EnvSpec:
    """One environment of the registry."""

    name: str
    schema: type
    """The config dataclass (``conf/env/<name>.yaml`` names it)."""
    env_class: type[BatchedDecPOMDP]
    factory: Callable[..., Any] | None = None
    """``factory(config, num_envs, device, seed)``; None: the class itself."""
    native: bool = True
    """DecTL's own batched domain, stepped as tensors in this process (False: an adapter around an external
    simulator's copies)."""
    family: bool = False
    """May be a task of ``env=multitask`` (every draw per episode, so seed batching stays exact)."""
    pettingzoo_view: bool = True
    """``pettingzoo_env(name)`` gives it as a PettingZoo ``ParallelEnv``."""
    info: Callable[[Any], EnvInfo] | None = None
    """The ``EnvInfo`` from the config alone (None: read off a one-episode environment)."""

    @property
    def batches_runs(self) -> bool:
        """Whether one batch may hold several seeds' runs (seed-batched training)."""
        return bool(self.env_class.supports_runs)

    def make(self, config, num_envs: int, device, seed):
        return (self.factory or self.env_class)(config, num_envs=num_envs, device=device, seed=seed)


def family_env(config, num_envs: int = 1, device="cpu", seed=None) -> MultitaskEnv:
    """A task family (``env=multitask``), its tasks built by this registry."""
    return MultitaskEnv(config, task_configs(config), make_env, num_envs=num_envs, device=device, seed=seed)


ENVS: dict[str, EnvSpec] = {spec.name: spec for spec in (
    EnvSpec("mast", MastConfig, CaptureEnv, family=True),
    EnvSpec("mamt", MamtConfig, CaptureEnv, family=True),
    EnvSpec("repeated_game", RepeatedGameConfig, RepeatedGameEnv, family=True),
    EnvSpec("hallway", HallwayConfig, GoalGameEnv, family=True),
    EnvSpec("room", RoomConfig, GoalGameEnv, family=True),
    EnvSpec("quadrotor", QuadrotorConfig, QuadrotorEnv),
    EnvSpec("dectiger", DecTigerConfig, ExplicitDecPOMDP),
    EnvSpec("recycling", RecyclingConfig, ExplicitDecPOMDP),
    EnvSpec("dpomdp", DpomdpConfig, ExplicitDecPOMDP),
    EnvSpec("namo", NamoConfig, NamoEnv),
    EnvSpec("nuclear", NuclearConfig, NuclearEnv),
    EnvSpec("relief", ReliefConfig, ReliefEnv),
    EnvSpec("classifier_streams", ClassifierStreamsConfig, ClassifierStreamsEnv),
    EnvSpec("multitask", MultitaskConfig, MultitaskEnv, factory=family_env),
    EnvSpec("pettingzoo", PettingZooConfig, PettingZooBatch, factory=make_external, native=False,
            pettingzoo_view=False, info=external_info),
    EnvSpec("highway", HighwayConfig, DrivingBatch, native=False, pettingzoo_view=False),
    EnvSpec("intersection", IntersectionConfig, DrivingBatch, native=False, pettingzoo_view=False),
)}


def env_names(**flags: bool) -> tuple[str, ...]:
    """The registered environments whose spec has these flag values, e.g. ``env_names(native=True)``."""
    return tuple(name for name, spec in ENVS.items() if all(getattr(spec, k) == v for k, v in flags.items()))


def env_config(values: Mapping | Any) -> Any:
    """Validate an env config mapping against its schema; returns the schema dataclass (ConfigError if invalid)."""
    if not isinstance(values, Mapping):
        return values
    name = values.get("name")
    if name not in ENVS:
        raise ConfigError(f"env.name {name!r} is not a known environment (known: {', '.join(ENVS)}).")
    config = build(ENVS[name].schema, values, "env")
    if name == "multitask":
        task_configs(config)
    return config


def task_configs(config, prefix: str = "env") -> list[Any]:
    """The validated config of every task of a family (``env=multitask``); ConfigError where one is invalid or the
    tasks cannot share a batch (team, actions, observation shape, discount)."""
    members = env_names(family=True)
    for i, task in enumerate(config.tasks):
        name = task.get("name") if isinstance(task, Mapping) else None
        if name not in members:
            raise ConfigError(f"{prefix}.tasks[{i}] has name {name!r}; a task must be one of {', '.join(members)}.")
    tasks = [build(ENVS[task["name"]].schema, task, f"{prefix}.tasks[{i}]") for i, task in enumerate(config.tasks)]
    check_multitask([env_info(task) for task in tasks], prefix)
    return tasks


def make_env(config, num_envs: int = 1, device="cpu", seed: int | None = None):
    """Build environment ``config`` (mapping or schema dataclass) stepping ``num_envs`` episodes on ``device``."""
    config = env_config(config)
    return ENVS[config.name].make(config, num_envs, device, seed)


def env_info(config) -> EnvInfo:
    """The environment's capabilities without building a batch (cheap; used by start-up checks)."""
    config = env_config(config)
    spec = ENVS[config.name]
    if spec.info is not None:
        return spec.info(config)
    if getattr(config, "num_workers", 0):  # no worker processes just to read the spaces
        config = dataclasses.replace(config, num_workers=0)
    env = make_env(config, num_envs=1)
    try:
        return env.info
    finally:
        env.close()


def pettingzoo_env(name: str, **options) -> DecPOMDPParallelEnv:
    """A PettingZoo ``ParallelEnv`` view of DecTL environment ``name`` with the given options."""
    viewable = env_names(pettingzoo_view=True)
    if name not in viewable:
        raise ConfigError(f"pettingzoo_env: {name!r} has no PettingZoo view (choose from {', '.join(viewable)}).")
    return DecPOMDPParallelEnv(make_env({"name": name, **options}, num_envs=1))


__all__ = [
    "GROUP", "BatchedDecPOMDP", "EnvInfo", "EnvSpec", "ENVS", "env_names", "env_config", "make_env", "env_info",
    "task_configs", "pettingzoo_env",
]
