"""DecTL environments: batched Dec-POMDP domains (docs/SPEC.md §2) and their registry.

``make_env(config, num_envs, device, seed)`` builds a TorchRL environment in the canonical multi-agent layout from an
env config (a mapping with ``name`` and the options of that environment's schema); ``pettingzoo_env(name, **options)``
gives the same environment as a PettingZoo ``ParallelEnv``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from dectl.schema import ConfigError, build
from envs.base import GROUP, BatchedDecPOMDP, EnvInfo
from envs.capture import CaptureEnv, MamtConfig, MastConfig
from envs.external import PettingZooConfig, external_info, make_external
from envs.goal_games import GoalGameEnv, HallwayConfig, RoomConfig
from envs.highway import DrivingBatch, HighwayConfig, IntersectionConfig
from envs.multitask import MultitaskConfig, MultitaskEnv, check_family
from envs.pettingzoo_view import DecPOMDPParallelEnv
from envs.quadrotor import QuadrotorConfig, QuadrotorEnv
from envs.repeated_game import RepeatedGameConfig, RepeatedGameEnv

#: name -> (config schema, constructor(config, num_envs, device, seed))
ENVS: dict[str, tuple[type, Any]] = {
    "mast": (MastConfig, CaptureEnv),
    "mamt": (MamtConfig, CaptureEnv),
    "repeated_game": (RepeatedGameConfig, RepeatedGameEnv),
    "hallway": (HallwayConfig, GoalGameEnv),
    "room": (RoomConfig, GoalGameEnv),
    "quadrotor": (QuadrotorConfig, QuadrotorEnv),
    "pettingzoo": (PettingZooConfig, make_external),
    "highway": (HighwayConfig, DrivingBatch),
    "intersection": (IntersectionConfig, DrivingBatch),
    "multitask": (MultitaskConfig, None),  # family_env, below (its tasks are built by this registry)
}
DRIVING = ("highway", "intersection")

BATCHED = ("mast", "mamt", "repeated_game", "hallway", "room", "quadrotor")


def env_config(values: Mapping | Any) -> Any:
    """Validate an env config mapping against its schema; returns the schema dataclass (ConfigError if invalid)."""
    if not isinstance(values, Mapping):
        return values
    name = values.get("name")
    if name not in ENVS:
        raise ConfigError(f"env.name {name!r} is not a known environment (known: {', '.join(ENVS)}).")
    config = build(ENVS[name][0], values, "env")
    if name == "multitask":
        task_configs(config)
    return config


def task_configs(config, prefix: str = "env") -> list[Any]:
    """The validated config of every task of a family (``env=multitask``); ConfigError where one is invalid or the
    tasks cannot share a batch (team, actions, observation shape, discount)."""
    tasks = [build(ENVS[task["name"]][0], task, f"{prefix}.tasks[{i}]") for i, task in enumerate(config.tasks)]
    check_family([env_info(task) for task in tasks], prefix)
    return tasks


def family_env(config, num_envs: int = 1, device="cpu", seed=None) -> MultitaskEnv:
    """A task family (``env=multitask``), its tasks built by this registry."""
    return MultitaskEnv(config, task_configs(config), make_env, num_envs=num_envs, device=device, seed=seed)


family_env.supports_sessions = MultitaskEnv.supports_sessions
ENVS["multitask"] = (MultitaskConfig, family_env)


def make_env(config, num_envs: int = 1, device="cpu", seed: int | None = None):
    """Build environment ``config`` (mapping or schema dataclass) stepping ``num_envs`` episodes on ``device``."""
    config = env_config(config)
    return ENVS[config.name][1](config, num_envs=num_envs, device=device, seed=seed)


def env_info(config) -> EnvInfo:
    """The environment's capabilities without building a batch (cheap; used by start-up checks)."""
    config = env_config(config)
    if config.name == "pettingzoo":
        return external_info(config)
    if getattr(config, "num_workers", 0):  # no worker processes just to read the spaces
        config = dataclasses.replace(config, num_workers=0)
    env = make_env(config, num_envs=1)
    try:
        return env.info
    finally:
        env.close()


def pettingzoo_env(name: str, **options) -> DecPOMDPParallelEnv:
    """A PettingZoo ``ParallelEnv`` view of DecTL environment ``name`` with the given options."""
    if name not in (*BATCHED, "multitask"):
        raise ConfigError(f"pettingzoo_env: {name!r} has no PettingZoo view (choose from {', '.join(BATCHED)}, "
                          "multitask).")
    return DecPOMDPParallelEnv(make_env({"name": name, **options}, num_envs=1))


__all__ = [
    "GROUP", "BatchedDecPOMDP", "EnvInfo", "ENVS", "BATCHED", "DRIVING", "env_config", "make_env", "env_info",
    "task_configs",
    "pettingzoo_env",
]
