"""DecTL algorithms and their registry: ``ALGORITHMS[name]`` is a class implementing ``algorithms.base.Algorithm``."""

from __future__ import annotations

from collections.abc import Mapping

from algorithms.base import Algorithm
from algorithms.distillation import Distill
from algorithms.fsc import Epscko, GDice, MCSearch
from algorithms.perception import HBNIFiltering
from algorithms.random_policy import ConstantPolicy, RandomPolicy
from algorithms.recurrent.dec_hdrqn import DecDRQN, DecHDRQN
from algorithms.tabular.iql import TabularQ
from algorithms.teaching.baselines import TEACHING_ALGORITHMS
from algorithms.teaching.lectr.procedure import Lectr
from dectl.schema import ConfigError, build

ALGORITHMS: dict[str, type[Algorithm]] = {
    cls.name: cls for cls in (TabularQ, RandomPolicy, ConstantPolicy, DecDRQN, DecHDRQN, *TEACHING_ALGORITHMS, Lectr,
                     Distill, GDice, MCSearch, Epscko, HBNIFiltering)
}


def algo_config(values: Mapping):
    """Validate an algo config mapping against its algorithm's schema (ConfigError if invalid)."""
    if not isinstance(values, Mapping):
        return values
    name = values.get("name")
    if name not in ALGORITHMS:
        raise ConfigError(f"algo.name {name!r} is not a known algorithm (known: {', '.join(ALGORITHMS)}).")
    return build(ALGORITHMS[name].Config, values, "algo")


__all__ = ["ALGORITHMS", "Algorithm", "algo_config"]
