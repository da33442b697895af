"""Cooperative multi-car driving on highway-env: a PettingZoo view and the ``env=highway`` / ``env=intersection``
domains (docs/SPEC.md §2.6)."""

from envs.highway.domain import DrivingBatch, DrivingConfig, HighwayConfig, IntersectionConfig
from envs.highway.parallel_env import HighwayParallelEnv

__all__ = ["DrivingBatch", "DrivingConfig", "HighwayConfig", "IntersectionConfig", "HighwayParallelEnv"]
