"""The algorithm interface (docs/ARCHITECTURE.md "Growing it": a new algorithm; capability flags).

An algorithm is a class with a config schema (``Config``) and capability flags; an algorithm × environment pair it
cannot handle is refused at start-up by :meth:`Algorithm.check_env`, in one sentence. It runs in one of two ways:

* **inside the standard training loop** (``runtime/training.py``; ``procedure`` is None), which talks to it only
  through TensorDicts in the canonical layout:

  - ``act(td, explore)`` reads ``("agents", "observation")`` / ``("agents", "observation_index")`` [B, n, ...] and
    writes ``("agents", "action")`` [B, n] (int64);
  - ``learn(td)`` receives the transitions of one environment step, shape [B], with ``"next"`` filled as
    ``step_and_maybe_reset`` returns it, and returns a dict of scalar diagnostics (of an algorithm that trains a
    seed-batched job's runs at once, ``batches_runs``: a list with one value per run of :meth:`Algorithm.runs_of`,
    None for a run that made no update at this step);
  - ``state_dict()`` / ``load_state_dict()`` hold everything resuming needs (tensors and plain Python values only,
    so checkpoints load with ``torch.load(weights_only=True)``);

* **with an outer loop of its own** (``procedure`` set, e.g. LeCTR's meta-training then meta-testing): the runtime
  builds ``procedure(exp, ctx)`` with the validated experiment and a :class:`dectl.context.RunContext` — the run
  directory's tables, logger, progress bar, checkpoints and summary — and calls its ``run()``, which returns the
  context's :class:`~dectl.context.Outcome`. Such an algorithm class carries only the schema, the flags and the
  checks; it is never instantiated.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import yaml
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite

from algorithms.exploration import random_valid, valid_actions
from dectl.context import ChildRun, Outcome, RunContext
from dectl.schema import ConfigError
from envs.base import GROUP, EnvInfo

MAX_TABLE_ENTRIES = 100_000_000
"""Largest table (observations × actions, per agent and session) a tabular algorithm accepts."""


@dataclass
class BatchedRun:
    """One of the independent runs that a seed-batched job trains together: its seed, its own config (the job's,
    with the run's ``values`` set) and its label (the name of its run directory, e.g. ``beta=0.2,seed=3``)."""

    label: str
    seed: int
    config: Any
    values: dict[str, Any] = field(default_factory=dict)
    """The algorithm options this run sets differently from the job (``algo.vary``)."""


def seed_runs(config: Any, seed: int, seeds: int) -> list[BatchedRun]:
    """``seeds`` runs of one config from ``seed`` (one ordinary run, unlabelled, when ``seeds`` is 1)."""
    if seeds == 1:
        return [BatchedRun("", seed, config)]
    return [BatchedRun(f"seed={s}", s, config) for s in range(seed, seed + seeds)]


def override_value(value) -> str:
    """A value as a command-line override spells it (true, null, 0.2)."""
    return "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)


class Procedure:
    """What a run executes, on the runtime's services (the seam for an outer loop; see the module docstring).

    Built as ``procedure(exp, ctx)`` with the validated experiment (typed ``env``, ``algo``, ``budget``, ``top``
    groups, ``info`` and ``device()``) and the run's :class:`~dectl.context.RunContext`; ``run()`` does the work —
    resuming from ``ctx.restore`` when the run is resumed — and returns ``ctx.finish(...)``'s outcome.
    """

    def __init__(self, exp, ctx: RunContext):
        self.exp, self.ctx = exp, ctx

    @classmethod
    def check(cls, exp) -> None:
        """Raise ConfigError where the experiment cannot run under this procedure (called by validation)."""

    def run(self) -> Outcome:
        raise NotImplementedError

    def child(self, run: BatchedRun) -> ChildRun:
        """The directory of one run of a seed-batched job, with the config and command-line overrides of the single
        run it equals (so that ``report.py`` reads it as that run)."""
        cfg = copy.deepcopy(self.exp.raw or {})
        cfg.update({"seed": run.seed, "seeds": 1, "resume": None})
        if "algo" in cfg:
            cfg["algo"] = {**cfg["algo"], **run.values, **({"vary": None} if "vary" in cfg["algo"] else {})}
        job = self.ctx.run_dir / ".hydra" / "overrides.yaml"
        overrides = (yaml.safe_load(job.read_text()) or []) if job.is_file() else []
        batched = {"seed", "seeds", "algo.vary", *(f"algo.{k}" for k in run.values)}
        kept = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in batched
                and not o.lstrip("+~").startswith("algo.vary.")]
        kept += [f"algo.{k}={override_value(v)}" for k, v in run.values.items()] + [f"seed={run.seed}"]
        return self.ctx.child_run(run.label, cfg, kept)


class Algorithm:
    """Base class: capability flags, the start-up check and the state contract."""

    name: ClassVar[str] = ""
    Config: ClassVar[type]
    supports_discrete_actions: ClassVar[bool] = True
    supports_continuous_actions: ClassVar[bool] = False
    needs_discrete_observations: ClassVar[bool] = False
    min_agents: ClassVar[int] = 1
    """Smallest team the algorithm works with (2 for the teaching algorithms: a student needs a teacher)."""
    metric_keys: ClassVar[tuple[str, ...]] = ()
    """Columns this algorithm adds to metrics.csv (means of ``learn`` outputs and ``diagnostics``)."""
    procedure: ClassVar[type[Procedure] | None] = None
    """An outer loop of its own (see the module docstring); None: the runtime's standard training loop."""
    batches_runs: ClassVar[bool] = False
    """Whether one instance can train several independent runs at once (``seeds`` > 1; see :meth:`runs_of`)."""
    smoke: ClassVar[dict[str, Any]] = {}
    """Settings that ``budget=smoke`` imposes on an algorithm whose lengths are its own options (a procedure's
    rounds and sessions), so that every algorithm runs for seconds under the smoke budget."""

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
        if cls.needs_discrete_observations and info.obs_cardinality * info.max_actions > MAX_TABLE_ENTRIES:
            raise ConfigError(
                f"algo={cls.name}: env={info.name} has {info.obs_cardinality:,} observations per agent, too many "
                "for a Q table; use a recurrent Q-network instead."
            )
        if info.n_agents < cls.min_agents:
            raise ConfigError(f"algo={cls.name} needs a team of at least {cls.min_agents} agents (env={info.name} has "
                              f"{info.n_agents}).")

    @classmethod
    def check_config(cls, config: Any, info: EnvInfo) -> None:
        """Raise ConfigError where the algorithm's options do not fit this environment (after ``check_env``)."""

    @classmethod
    def runs_of(cls, config: Any, seed: int, seeds: int) -> list[BatchedRun]:
        """The runs one job trains: ``seeds`` consecutive seeds from ``seed`` (× an algorithm's own variations)."""
        if seeds > 1:
            raise ConfigError(f"algo={cls.name} cannot train several seeds in one process (seeds={seeds}); run them "
                              f"as a sweep instead: -m seed='range({seed},{seed + seeds})'.")
        return [BatchedRun("", seed, config)]

    @property
    def num_envs(self) -> int:
        """How many episodes the training environment steps at once."""
        return int(self.config.num_envs)

    @property
    def run_generators(self) -> list[torch.Generator]:
        """Each batched run's acting generator (one per run of :meth:`runs_of`): the evaluation sets a run's back
        once that run's episodes have ended, as a job of that run alone stops drawing."""
        return [self.rng]

    def valid_actions(self) -> torch.Tensor:
        """[n, max_actions] bool: which actions each agent has (agents may have fewer than the maximum)."""
        return valid_actions(self.info, self.device)

    def random_actions(self, batch: int) -> torch.Tensor:
        """[batch, n] uniformly random valid actions."""
        return random_valid(self.valid_actions(), (batch, self.info.n_agents), self.rng)

    def act(self, td: TensorDictBase, explore: bool) -> TensorDictBase:
        raise NotImplementedError

    def output_spec(self, batch: int) -> Composite:
        """What ``act`` writes, for ``batch`` episodes (the collector reads it instead of calling ``act`` once to
        find out: a call that would draw random numbers and, for teaching algorithms, spend advice)."""
        n = self.info.n_agents
        return Composite({GROUP: Composite(action=Categorical(self.info.max_actions, shape=(batch, n),
                                                              device=self.device), shape=(batch, n))},
                         shape=(batch,))

    def restart_episodes(self) -> None:
        """The environment starts new episodes in every slot (a resumed run of a simulator whose in-flight episodes
        cannot be restored): forget what was kept of the unfinished ones."""

    def learn(self, td: TensorDictBase) -> dict[str, float]:
        self.frames += td.batch_size[0]
        return {}

    def artifacts(self, env_config: Any) -> list[tuple[str, Any]]:
        """Files the trained algorithm leaves in its run directory at the end of training: (path relative to the
        job's directory, object saved with ``torch.save``); e.g. a specialist's teacher store."""
        return []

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

