"""The composed experiment config, validated before any work (docs/ARCHITECTURE.md "Config composes, code computes").

``validate(cfg)`` checks every group against its schema (unknown key, wrong type, out-of-range value) and the
algorithm × environment pair against the algorithm's capability flags, and returns an :class:`Experiment` of typed
dataclasses. Every failure is a :class:`~dectl.schema.ConfigError` with one sentence naming the key.

The schemas are the defaults: importing this module registers every schema's defaults in Hydra's ConfigStore —
``schema/algo/<name>``, ``schema/env/<name>``, ``schema/budget``, ``schema/logger``, ``schema/top`` — and each option
YAML of ``conf/`` starts from its schema (``defaults: [/schema/algo/<name>@_here_, _self_]``) and holds only what
differs. The defaults are stored as plain values, not as typed nodes, so a wrong type reaches :func:`validate` and
its one-sentence message rather than a Hydra merge error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from algorithms import ALGORITHMS, algo_config
from dectl.schema import ConfigError, build, param
from envs import ENVS, env_config, env_info
from envs.base import EnvInfo
from runtime.loggers import LoggerConfig
from runtime.training import TrainingLoop

CONF = Path(__file__).resolve().parents[1] / "conf"
"""The config groups (``conf/``) experiments/run.py composes from."""


@dataclass
class BudgetConfig:
    """How long a run trains and how often it evaluates and checkpoints (all in frames: one joint step of one
    episode)."""

    name: str = param("default", "budget preset name")
    frames: int = param(60_000, "training frames", ge=1)
    eval_every: int = param(2_000, "frames between greedy evaluations", ge=1)
    eval_episodes: int = param(200, "episodes per evaluation (M, run as one batch)", ge=1)
    checkpoint_every: int = param(10_000, "frames between checkpoints", ge=1)
    max_seconds: float = param(0.0, "stop early after this much wall-clock time (0 = no limit)", ge=0.0)
    progress: bool = param(True, "show a progress bar")


@dataclass
class TopConfig:
    """The run's own settings, at the top level of the config."""

    seed: int = param(0, "seed of the run (environments, learners, evaluation)", ge=0)
    seeds: int = param(1, "seed-batched training: this job trains seeds seed, seed+1, ..., seed+seeds-1 in one "
                          "process, one run directory each (algorithms that batch sessions: dec_hdrqn, dec_drqn)", ge=1)
    device: str = param("auto", "'auto' (CUDA when present, else CPU), 'cpu', 'cuda' or 'cuda:N'")
    threads: int = param(0, "torch CPU threads (0: torch's default, or 1 per job in a multirun)", ge=0)
    resume: str | None = param(None, "run directory to resume from its last checkpoint")

    def check(self, prefix: str) -> None:
        if not (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:")):
            raise ConfigError(f"device must be 'auto', 'cpu', 'cuda' or 'cuda:N' (got {self.device!r}).")


@dataclass
class Experiment:
    top: TopConfig
    env: Any
    algo: Any
    budget: BudgetConfig
    logger: LoggerConfig
    info: EnvInfo
    raw: dict | None = None
    """The composed config as plain values (for the run directories of a seed-batched job's sessions)."""

    @property
    def algorithm(self):
        return ALGORITHMS[self.algo.name]

    @property
    def procedure(self) -> type:
        """What runs this experiment: the algorithm's own outer loop, or the standard training loop."""
        return self.algorithm.procedure or TrainingLoop

    def child(self, cfg: Mapping) -> Experiment:
        """Another composed config (a plain mapping), validated: an inner run of a procedure (a specialist)."""
        return validate(cfg)

    def device(self) -> torch.device:
        if self.top.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        if self.top.device.startswith("cuda") and not torch.cuda.is_available():
            raise ConfigError(f"device={self.top.device} was asked for, but no CUDA device is available.")
        return torch.device(self.top.device)


def _group(cfg: Mapping, key: str) -> Mapping:
    value = cfg.get(key)
    if not isinstance(value, Mapping):
        raise ConfigError(f"the config group '{key}' is missing; choose one with {key}=<name>.")
    return value


def validate(cfg: DictConfig | Mapping) -> Experiment:
    """Check a composed config (Hydra's or a plain mapping) and return the typed experiment."""
    if isinstance(cfg, DictConfig):  # Hydra's own node resolves only inside a running job: leave it out
        cfg = OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True)
    cfg = {k: v for k, v in cfg.items() if k != "hydra"}
    groups = ("env", "algo", "budget", "logger")
    top = build(TopConfig, {k: v for k, v in cfg.items() if k not in groups}, "")
    env = env_config(_group(cfg, "env"))
    budget = build(BudgetConfig, _group(cfg, "budget"), "budget")
    algo_node = _group(cfg, "algo")
    if budget.name == "smoke":  # seconds, also for an algorithm whose lengths are its own options
        algo_node = {**algo_node, **getattr(ALGORITHMS.get(algo_node.get("name")), "smoke", {})}
    algo = algo_config(algo_node)
    logger = build(LoggerConfig, _group(cfg, "logger"), "logger")
    info = env_info(env)
    ALGORITHMS[algo.name].check_env(info)
    ALGORITHMS[algo.name].check_config(algo, info)
    exp = Experiment(top, env, algo, budget, logger, info, raw=dict(cfg))
    if getattr(env, "num_workers", 0) and exp.algorithm.procedure is not None:
        raise ConfigError(f"env.num_workers serves the standard training loop; algo={algo.name} builds many short "
                          "session environments of its own: use env.num_workers=0.")
    if getattr(exp.procedure, "runs_training_loop", False):
        TrainingLoop.check(exp)
    exp.procedure.check(exp)
    return exp


def compose(overrides: Sequence[str] = (), with_hydra: bool = False) -> DictConfig:
    """The experiment config ``experiments/run.py`` would compose from ``conf/`` with these command-line overrides
    (Hydra's compose API; for scripts and benchmarks that run experiments in-process); ``with_hydra`` keeps the
    ``hydra`` node (launcher, sweep directory)."""
    with hydra.initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hydra.compose("config", overrides=list(overrides), return_hydra_config=with_hydra)


def schema_defaults(schema: type, **values) -> dict[str, Any]:
    """A schema's defaults as plain values (``values`` set fields such as the option's ``name``), and its old field
    names (``aliases``) as null, so that the command line still accepts them."""
    return {**dataclasses.asdict(schema(**values)), **dict.fromkeys(getattr(schema, "aliases", {}))}


def schemas() -> dict[str, dict[str, Any]]:
    """Every schema's defaults by its ConfigStore path (``schema/algo/dec_hdrqn``, …)."""
    out = {f"schema/algo/{name}": schema_defaults(cls.Config, name=name) for name, cls in ALGORITHMS.items()}
    out.update({f"schema/env/{name}": schema_defaults(spec.schema, name=name) for name, spec in ENVS.items()})
    out.update({"schema/budget": schema_defaults(BudgetConfig), "schema/logger": schema_defaults(LoggerConfig),
                "schema/top": schema_defaults(TopConfig)})
    return out


def register_schemas() -> None:
    store = ConfigStore.instance()
    for path, node in schemas().items():
        group, _, name = path.rpartition("/")
        store.store(group=group, name=name, node=node)


register_schemas()
