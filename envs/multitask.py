"""A task family as one batched domain: every episode plays one task drawn from ``env.tasks`` (docs/SPEC.md §3.3).

``env=multitask env.tasks=[{name: mast, grid: 3}, {name: mast, grid: 4}, ...]`` steps B episodes of which each
belongs to one task, drawn per episode with ``env.proportions`` (uniform by default: proportions are of episodes, not
of frames). Every task is a batched domain of its own (``envs.ENVS``, a spec with ``family``; the registry checks the names) that steps all B slots; a slot takes the step,
reward and observation of its current task only, so the cost is one step of every task per step.

The task is hidden from the agents: observations are those of the slot's task, unchanged (the tasks must share one
observation shape, e.g. MAST's normalised coordinates, one action set, team size and discount), no task id enters
the step's TensorDict (``observation_index`` is 0: the tasks' indices would collide and name the task), and
``obs_cardinality`` is None, so tabular learners are refused. Evaluation reads the slots' tasks from
:attr:`MultitaskEnv.task` and splits its metrics by task (``eval_return[<task>]``, ``eval_discounted_return[<task>]``,
``eval_success[<task>]``);
an evaluation plays every task on an equal share of its episodes (:meth:`MultitaskEnv.stratify`).

Seeds: the family draws tasks from its own generator; task k's domain is seeded with ``copy_seed(seed, k)`` (one
block per seed in a seed-batched job), so every draw stays with its seed's block and seed-batched runs are exact.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch

from dectl.schema import ConfigError, param
from envs.base import BatchedDecPOMDP
from envs.external import copy_seed


@dataclass
class MultitaskConfig:
    """A family of tasks, one drawn per episode (docs/SPEC.md §3.3); e.g. MAST with grids 3–6."""

    name: str = param("multitask", "environment name")
    tasks: list[dict[str, Any]] = param(help="the tasks: one env config each, e.g. [{name: mast, grid: 3}, "
                                             "{name: mast, grid: 4}]", factory=list)
    proportions: list[float] | None = param(None, "probability of each task per training episode (null: uniform)")

    def check(self, prefix: str) -> None:
        if not self.tasks:
            raise ConfigError(f"{prefix}.tasks is empty: list the family's tasks, e.g. [{{name: mast, grid: 3}}, "
                              "{name: mast, grid: 4}].")
        if self.proportions is not None:
            p = self.proportions
            if len(p) != len(self.tasks):
                raise ConfigError(f"{prefix}.proportions has {len(p)} values for {len(self.tasks)} tasks.")
            if any(x < 0 for x in p) or sum(p) <= 0:
                raise ConfigError(f"{prefix}.proportions must be non-negative with a positive sum (got {p}).")


def check_multitask(infos: list[Any], prefix: str = "env") -> None:
    """ConfigError where the tasks (their ``EnvInfo``) cannot share a batch."""
    first = infos[0]
    for i, info in enumerate(infos[1:], 1):
        for what, a, b in (("agents", info.n_agents, first.n_agents),
                           ("actions per agent", info.n_actions, first.n_actions),
                           ("observation dimensions", info.obs_dim, first.obs_dim),
                           ("discount γ", info.gamma, first.gamma)):
            if a != b:
                raise ConfigError(f"{prefix}.tasks[{i}] has {a} {what} and {prefix}.tasks[0] {b}: the tasks of one "
                                  "family need one team, one action set, one observation shape and one discount.")


def task_labels(configs: list[Any]) -> list[str]:
    """A short name per task from the options in which the tasks differ (``grid=3``), else ``task<i>``."""
    values = [dataclasses.asdict(c) for c in configs]
    keys = [k for k in values[0] if len({repr(v.get(k)) for v in values}) > 1]
    labels = [",".join(f"{k}={v[k]}" if k != "name" else str(v[k]) for k in keys) for v in values]
    if not keys or len(set(labels)) < len(labels):
        return [f"task{i}" for i in range(len(configs))]
    return labels


class MultitaskEnv(BatchedDecPOMDP):
    """B episodes of a task family; :attr:`task` [B] holds each slot's current task (hidden from the agents)."""

    name = "multitask"

    def __init__(self, config: MultitaskConfig, tasks: list[Any], make_task, num_envs: int = 1, device="cpu",
                 seed: int | list[int] | None = None):
        """``tasks``: the validated config of every task; ``make_task(config, num_envs, device, seed)`` builds one
        (the registry's ``make_env``)."""
        self.config = config
        self.task_configs = list(tasks)
        self.task_labels = task_labels(self.task_configs)
        seeds = [0 if seed is None else int(seed)] if not isinstance(seed, (list, tuple)) else [int(s) for s in seed]
        self._tasks = [make_task(c, num_envs=num_envs, device=device,
                                 seed=[copy_seed(s, k) for s in seeds] if len(seeds) > 1 else copy_seed(seeds[0], k))
                       for k, c in enumerate(self.task_configs)]
        T = len(self._tasks)
        p = torch.tensor(config.proportions or [1.0] * T, dtype=torch.float64)
        self._cumulative = (p.cumsum(0) / p.sum()).float().to(device)
        self.task = torch.zeros(num_envs, dtype=torch.long, device=device)
        self._task_horizon = torch.tensor([e.horizon for e in self._tasks], device=device)
        self._fixed: torch.Tensor | None = None
        info = self._tasks[0].info
        super().__init__(n_agents=info.n_agents, n_actions=info.n_actions, obs_dim=info.obs_dim,
                         obs_cardinality=None, horizon=int(self._task_horizon.max()), gamma=info.gamma,
                         num_envs=num_envs, device=device, seed=seed)

    @property
    def eval_metric_keys(self) -> tuple[str, ...]:
        return tuple(f"eval_{m}[{label}]" for label in self.task_labels
                     for m in ("return", "discounted_return", "success"))

    def stratify(self) -> None:
        """From the next reset on, slot j of each seed's block of b slots always plays task ⌊j·T/b⌋: every task
        gets an equal share of an evaluation's episodes (shares differ by one where T does not divide b)."""
        per, T = self.batch_size[0] // self.runs, len(self._tasks)
        self._fixed = (torch.arange(per, device=self.device) * T // per).repeat(self.runs)

    # ------------------------------------------------------------------ seeds and state
    def reseed(self, seeds: int | list[int]) -> None:
        super().reseed(seeds)
        listed = [seeds] if isinstance(seeds, int) else list(seeds)
        for k, env in enumerate(self._tasks):
            env.reseed([copy_seed(s, k) for s in listed])

    def _set_seed(self, seed: int | None) -> None:
        super()._set_seed(seed)
        for k, env in enumerate(self._tasks):
            env._set_seed(copy_seed(0 if seed is None else seed, k))

    def state_tensors(self):
        return {"t": self.t, "task": self.task}

    def episode_state(self) -> dict:
        return {**super().episode_state(), "tasks": [env.episode_state() for env in self._tasks]}

    def load_episode_state(self, state: dict) -> None:
        super().load_episode_state(state)
        for env, s in zip(self._tasks, state["tasks"], strict=True):
            env.load_episode_state(s)

    # ------------------------------------------------------------------ dynamics
    def _init_state(self, idx):
        rows = torch.arange(self.batch_size[0], device=self.device) if idx is None else idx
        if self._fixed is not None:
            tasks = self._fixed[rows]
        else:
            u = self.rand(rows.numel(), rows=idx)
            tasks = torch.searchsorted(self._cumulative, u, right=True).clamp_(max=len(self._tasks) - 1)
        self.task[rows] = tasks
        for k, env in enumerate(self._tasks):
            chosen = rows[tasks == k]
            if chosen.numel():
                env.t[chosen] = 0
                env._init_state(chosen)

    def _transition(self, action):
        results = [env._transition(action) for env in self._tasks]
        for env in self._tasks:
            env.t += 1
        pick = self.task.unsqueeze(0)

        def mine(i):  # the value of each slot's own task
            return torch.stack([r[i] for r in results]).gather(0, pick).squeeze(0)

        truncated = self.t + 1 >= self._task_horizon[self.task]
        return mine(0), mine(1), mine(2), truncated

    def _observe(self, idx=None):
        rows = torch.arange(self.batch_size[0], device=self.device) if idx is None else idx
        tasks = self.task[rows]
        obs = torch.empty(rows.numel(), self.n_agents, self.info.obs_dim, device=self.device)
        for k, env in enumerate(self._tasks):
            mask = tasks == k
            if mask.any():
                obs[mask] = env._observe(rows[mask])[0]
        return obs, torch.zeros(rows.numel(), self.n_agents, dtype=torch.long, device=self.device)
