"""External PettingZoo environments as DecTL environments (docs/SPEC.md §2.6, docs/ARCHITECTURE.md "Principles":
ecosystem both ways): ``env=pettingzoo``.

:func:`make_external` batches B copies of any PettingZoo ``ParallelEnv`` into DecTL's canonical layout — by default
with :class:`PettingZooBatch`, a thin adapter on :class:`~envs.base.BatchedDecPOMDP`, or with ``adapter=torchrl``
through TorchRL's ``PettingZooWrapper`` batched by ``SerialEnv``/``ParallelEnv`` (homogeneous teams only). TorchRL's
generic per-step machinery costs several times the raw env step (``bench.py external``), which is why the thin
adapter exists.

The thin adapter runs teams whose agents differ:

* **The team.** ``team`` names the agents DecTL controls (names or name prefixes; [] = all). The others act by a
  fixed policy, ``others``: ``random`` (a uniform sample of the agent's action space, seeded per copy) or a
  ``module:callable`` called as ``policy(agent, observation, action_space) -> action``. The team reward is the mean
  of the controlled agents' rewards; an episode ends when any agent's does; ``success`` is any agent's
  ``info["success"]``.
* **Observations** of every space that gymnasium flattens (Box, Discrete — one-hot —, MultiDiscrete, MultiBinary,
  Dict, Tuple) are flattened and zero-padded to the team's largest size; ``("agents", "observation_mask")``
  [B, n, obs_dim] (bool) marks each agent's real features, so the padding is visible in the data. When every
  controlled agent's observation space is Discrete, ``("agents", "observation_index")`` is its own index (0 … n_i − 1,
  ranges may differ) and tabular learners can run.
* **Actions**: every controlled agent needs a Discrete action space; agents may have different counts, which the
  learners' per-agent action masks respect (an action outside an agent's space is an error, not a silent clamp).

What cannot run is refused at start-up in one sentence naming the agent and the space: a continuous or composite
action space of a controlled agent, an observation space that does not flatten, and — seen in a short random
probe play (``probe_steps``) — an agent that is not in ``possible_agents``, or one that leaves an episode that goes on.
The probe also measures whether the agents' rewards move against each other: a run that controls every agent of
such a mixed cooperative–competitive environment logs that its team reward averages agents with different goals.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from torchrl.envs import ParallelEnv as TorchRLParallelEnv
from torchrl.envs import PettingZooWrapper, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import MarlGroupMapType

from dectl.cluster import init_ray
from dectl.loading import load_object
from dectl.schema import ConfigError, param
from envs.base import BatchedDecPOMDP, EnvInfo
from envs.workers import ProcessWorkers

log = logging.getLogger("dectl")
MIXED_CORRELATION = -0.5
"""Rewards of two agents correlated below this over the probe mark a mixed environment (DecTL's rule: MPE's
adversary, push and tag tasks give −0.66 to −0.88 under random actions, its cooperative tasks +1; independent
rewards over 100 probe steps stay above −0.4)."""


@dataclass
class PettingZooConfig:
    """Any external PettingZoo ``ParallelEnv`` (``factory`` builds one)."""

    name: str = param("pettingzoo", "environment name")
    factory: str = param("", "import path 'module:callable' returning a PettingZoo ParallelEnv")
    kwargs: dict[str, Any] = param(help="keyword arguments for the factory", factory=dict)
    horizon: int = param(100, "steps after which an episode is truncated (and the evaluation stops waiting)", ge=1)
    gamma: float = param(0.99, "discount factor", gt=0.0, le=1.0)
    team: list[str] = param(help="agents DecTL controls: names or name prefixes ([] = every agent)", factory=list)
    others: str = param("random", "policy of the agents outside team: random, or module:callable "
                                  "(agent, observation, action_space) -> action")
    probe_steps: int = param(100, "steps of random play probed at start-up (0 = none)", ge=0)
    adapter: str = param("dectl", "dectl: thin batched adapter; torchrl: TorchRL's PettingZooWrapper",
                         choices=("dectl", "torchrl"))
    parallel: bool = param(False, "adapter=torchrl: copies in worker processes (TorchRL ParallelEnv)")
    num_workers: int = param(0, "adapter=dectl: workers that hold and step the copies (0: this process), for "
                                "slow simulators", ge=0)
    worker_backend: str = param("ray", "env.num_workers as Ray actors (spread over a cluster's nodes with "
                                       "env.ray.address) or local processes", choices=("ray", "process"))
    ray: dict[str, Any] = param(help="ray.init arguments for env.num_workers (address null: a local instance; auto or "
                                     "host:port: a running cluster)", factory=dict)

    def check(self, prefix: str) -> None:
        if not self.factory or self.factory == "???":
            raise ConfigError(f"{prefix}.factory must be set to an import path 'module:callable' "
                              f"(e.g. {prefix}.factory=envs:pettingzoo_env).")
        if ":" not in self.factory:
            raise ConfigError(f"{prefix}.factory must be an import path 'module:callable' (got {self.factory!r}).")
        if self.adapter == "torchrl" and self.num_workers:
            raise ConfigError(f"{prefix}.num_workers needs {prefix}.adapter=dectl ({prefix}.parallel=true runs TorchRL's "
                              "wrapper in worker processes).")
        if self.adapter == "torchrl" and self.team:
            raise ConfigError(f"{prefix}.team needs {prefix}.adapter=dectl (TorchRL's wrapper controls every agent).")


def build_raw(config: PettingZooConfig) -> ParallelEnv:
    raw = load_object(config.factory, "env.factory")(**config.kwargs)
    if not isinstance(raw, ParallelEnv):
        raise ConfigError(f"env.factory {config.factory!r} did not return a PettingZoo ParallelEnv.")
    return raw


def own_action_spaces(raw: ParallelEnv, agents: list[str]) -> dict[str, spaces.Space]:
    """Copies of the agents' action spaces (an environment may share one space object between agents or copies),
    so that each can be seeded on its own."""
    return {a: copy.deepcopy(raw.action_space(a)) for a in agents}


def space_seed(seed: int, copy_index: int, agent: int) -> int:
    """The seed of one agent's action space in one copy: distinct streams even where agents share a space."""
    return int(np.random.SeedSequence([seed, copy_index, agent]).generate_state(1)[0])


def copy_seed(seed: int, copy_index: int) -> int:
    """The reset seed of one copy: independent streams for every (seed, copy) — copies of neighbouring run seeds
    do not share episodes (as ``seed + b`` would)."""
    return int(np.random.SeedSequence([int(seed), int(copy_index)]).generate_state(1)[0])


def _describe(space: spaces.Space) -> str:
    return type(space).__name__ + (f"{tuple(space.shape)}" if getattr(space, "shape", None) else "")


class ExternalTeam:
    """The controlled team of an external environment: who DecTL controls and what each agent observes and does."""

    def __init__(self, raw: ParallelEnv, config: PettingZooConfig):
        self.config = config
        self.agents = list(raw.possible_agents)
        self.controlled = self._select(config.team)
        self.others = [a for a in self.agents if a not in self.controlled]
        where = f"env.factory {config.factory!r}"
        for agent in self.controlled:
            space = raw.action_space(agent)
            if not isinstance(space, spaces.Discrete):
                kind = "continuous" if isinstance(space, spaces.Box) else "composite"
                raise ConfigError(
                    f"{where}: agent {agent} has a {kind} {_describe(space)} action space; DecTL's algorithms need a "
                    f"Discrete action space for every controlled agent (leave {agent} out of env.team to let it act "
                    "by env.others).")
        self.obs_spaces = {a: raw.observation_space(a) for a in self.controlled}
        self.obs_sizes = []
        for agent, space in self.obs_spaces.items():
            try:
                self.obs_sizes.append(int(spaces.flatdim(space)))
            except (NotImplementedError, TypeError, ValueError):
                raise ConfigError(f"{where}: agent {agent} has a {_describe(space)} observation space, which does "
                                  "not flatten to a vector.") from None
        self.obs_dim = max(self.obs_sizes)
        discrete = all(isinstance(s, spaces.Discrete) for s in self.obs_spaces.values())
        self.cardinality = max(int(s.n) for s in self.obs_spaces.values()) if discrete else None
        self.action_spaces = own_action_spaces(raw, self.agents)
        self.n_actions = tuple(int(self.action_spaces[a].n) for a in self.controlled)
        self.fixed_policy = None if config.others == "random" else load_object(config.others, "env.others")
        mask = torch.zeros(len(self.controlled), self.obs_dim, dtype=torch.bool)
        for i, size in enumerate(self.obs_sizes):
            mask[i, :size] = True
        self.observation_mask = mask

    def _select(self, names: list[str]) -> list[str]:
        if not names:
            return list(self.agents)
        for name in names:
            if not any(a == name or a.startswith(name) for a in self.agents):
                raise ConfigError(f"env.team names {name!r}, which matches none of the environment's agents "
                                  f"({', '.join(self.agents)}).")
        return [a for a in self.agents if any(a == n or a.startswith(n) for n in names)]

    @property
    def info(self) -> EnvInfo:
        c = self.config
        return EnvInfo("pettingzoo", len(self.controlled), self.n_actions, self.obs_dim, self.cardinality, c.horizon,
                       c.gamma)

    def flatten(self, agent: str, observation) -> np.ndarray:
        return spaces.flatten(self.obs_spaces[agent], observation).astype(np.float32, copy=False)

    def index(self, agent: str, observation) -> int:
        space = self.obs_spaces[agent]
        return int(observation) - int(space.start)

    def other_action(self, agent: str, observation, space: spaces.Space):
        """The fixed policy's action for ``agent`` outside the team (``space``: that copy's own action space)."""
        if self.fixed_policy is None:
            return space.sample()
        return self.fixed_policy(agent, observation, space)

    def probe(self, raw: ParallelEnv) -> None:
        """Random play for ``probe_steps`` steps: refuse agents the adapter cannot follow; log a mixed environment."""
        steps = self.config.probe_steps
        if not steps:
            return
        where = f"env.factory {self.config.factory!r}"
        for j, agent in enumerate(self.agents):
            self.action_spaces[agent].seed(space_seed(0, 0, j))
        observations, _ = raw.reset(seed=0)
        rewards_seen: list[list[float]] = []
        for t in range(steps):
            strangers = set(observations) - set(self.agents)
            if strangers:
                raise ConfigError(f"{where}: agent {sorted(strangers)[0]} appeared at step {t} but is not one of the "
                                  f"environment's possible_agents ({', '.join(self.agents)}).")
            for agent in self.controlled:
                if agent in observations and self.flatten(agent, observations[agent]).size != self.obs_sizes[
                        self.controlled.index(agent)]:
                    raise ConfigError(f"{where}: agent {agent}'s observation at step {t} does not fit its declared "
                                      f"{_describe(self.obs_spaces[agent])} observation space.")
            live = list(raw.agents)
            actions = {a: self.action_spaces[a].sample() if a in self.controlled
                       else self.other_action(a, observations[a], self.action_spaces[a]) for a in live}
            observations, rewards, terms, truncs, _ = raw.step(actions)
            if any(terms.values()) or any(truncs.values()) or not raw.agents:
                observations, _ = raw.reset()
                continue
            gone = [a for a in live if a not in raw.agents]
            if gone:
                raise ConfigError(f"{where}: agent {gone[0]} left the episode at step {t + 1} while the others went "
                                  "on; the adapter needs every agent until the episode ends.")
            rewards_seen.append([float(rewards.get(a, 0.0)) for a in self.controlled])
        if not self.others and len(self.controlled) > 1 and len(rewards_seen) > 2:
            self._warn_if_mixed(np.asarray(rewards_seen))

    def _warn_if_mixed(self, rewards: np.ndarray) -> None:
        varying = rewards.std(0) > 1e-9
        if varying.sum() < 2:
            return
        corr = np.corrcoef(rewards[:, varying].T)
        names = [a for a, v in zip(self.controlled, varying, strict=True) if v]
        i, j = np.unravel_index(np.argmin(corr), corr.shape)
        if corr[i, j] < MIXED_CORRELATION:
            log.warning("env=pettingzoo: the rewards of %s and %s move against each other (correlation %.2f over "
                        "random probe play): the team reward averages agents with different goals; env.team can "
                        "choose a cooperative team.", names[i], names[j], corr[i, j])


def external_team(config: PettingZooConfig, probe: bool = False) -> ExternalTeam:
    """The team of the external environment, read from one instance (and probed, at start-up)."""
    raw = build_raw(config)
    try:
        team = ExternalTeam(raw, config)
        if probe:
            team.probe(raw)
    finally:
        raw.close()
    return team


def external_info(config: PettingZooConfig) -> EnvInfo:
    """The start-up check of ``env=pettingzoo``: spaces, team and probe episode; the environment's ``EnvInfo``."""
    team = external_team(config, probe=True)
    if config.adapter == "torchrl" and (len(set(team.obs_sizes)) > 1 or len(set(team.n_actions)) > 1):
        raise ConfigError("env.adapter=torchrl needs agents with one observation size and one action count; "
                          "use env.adapter=dectl (the default) for this team.")
    return team.info


class CopyGroup:
    """Copies ``ids`` of the external environment (global copy numbers), reset and stepped together: what the
    adapter holds in its own process, or what one worker holds with ``env.num_workers`` > 0.

    Copy b and its other agents' action spaces are seeded from ``copy_seed(seed, b)`` at its first reset, so a copy plays the
    same episodes in whichever process it lives. ``info_keys`` (key -> ``any`` | ``mean``) reduces those entries of
    the controlled agents' step infos to one number per copy and step.
    """

    def __init__(self, config: PettingZooConfig, ids: list[int], seed: int | None,
                 info_keys: dict[str, str] | None = None):
        self.ids, self.first_seed = list(ids), seed
        self.seeds = [None if seed is None else copy_seed(seed, b) for b in self.ids]
        self.info_keys = dict(info_keys or {})
        self.raw = [build_raw(config) for _ in self.ids]
        self.team = ExternalTeam(self.raw[0], config)
        n, dim = len(self.team.controlled), self.team.obs_dim
        self.obs = np.zeros((len(self.ids), n, dim), dtype=np.float32)
        self.index = np.zeros((len(self.ids), n), dtype=np.int64)
        self.other_obs: list[dict[str, Any]] = [{} for _ in self.ids]
        self.other_spaces = [own_action_spaces(env, self.team.others) for env in self.raw]
        self.started = [False] * len(self.ids)
        self.salt: int | None = None

    def seed_copies(self, seed: int) -> None:
        """Start copy b afresh at its next reset from ``copy_seed(seed, b)`` (as at construction): an evaluation that seeds its
        environment faces the same episodes every time."""
        self.first_seed, self.salt = int(seed), None
        self.seeds = [copy_seed(self.first_seed, b) for b in self.ids]
        self.started = [False] * len(self.ids)

    def reseed(self, salt: int) -> None:
        """Start every copy afresh at its next reset, from a seed of (seed, copy, salt): a resumed run's new
        episodes, reproducible from its checkpoint and different from the episodes the run began with."""
        if self.first_seed is None:
            return
        self.salt = int(salt)
        self.seeds = [int(np.random.SeedSequence([self.first_seed, b, salt]).generate_state(1)[0]) for b in self.ids]
        self.started = [False] * len(self.ids)

    def _store(self, k: int, observations: dict) -> None:
        team = self.team
        for i, agent in enumerate(team.controlled):
            o = observations.get(agent)
            if o is None:
                continue
            flat = team.flatten(agent, o)
            self.obs[k, i, : flat.size] = flat
            if team.cardinality is not None:
                self.index[k, i] = team.index(agent, o)
        for agent in team.others:
            if agent in observations:
                self.other_obs[k][agent] = observations[agent]

    def reset(self, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Reset the group's copies at ``rows`` (positions in ``ids``); all copies' observations and indices."""
        for k in rows:
            seed = None
            if not self.started[k] and self.seeds[k] is not None:
                seed = self.seeds[k]
                for j, agent in enumerate(self.team.others):
                    base = self.first_seed if self.salt is None else seed
                    self.other_spaces[k][agent].seed(space_seed(base, self.ids[k], j))
            self.started[k] = True
            observations, _ = self.raw[k].reset(seed=seed)
            self._store(k, observations)
        return self.obs, self.index

    def step(self, actions: list[list[int]]) -> tuple[np.ndarray, ...]:
        """One step of every copy: observations, indices, team rewards [k], flags [3, k] (terminated, truncated,
        success) and the reduced ``info_keys`` [len(info_keys), k]."""
        team, k_all = self.team, len(self.raw)
        reward = np.zeros(k_all, dtype=np.float32)
        flags = np.zeros((3, k_all), dtype=bool)
        values = np.zeros((len(self.info_keys), k_all), dtype=np.float32)
        for k, env in enumerate(self.raw):
            live = set(env.agents)
            step = {}
            for i, agent in enumerate(team.controlled):
                if agent in live:
                    if not 0 <= actions[k][i] < team.n_actions[i]:
                        raise ValueError(f"agent {agent} was sent action {actions[k][i]}, outside its "
                                         f"Discrete({team.n_actions[i]}) action space")
                    step[agent] = actions[k][i]
            for agent in team.others:
                if agent in live:
                    step[agent] = team.other_action(agent, self.other_obs[k].get(agent), self.other_spaces[k][agent])
            observations, rewards, terms, truncs, infos = env.step(step)
            self._store(k, observations)
            own = [rewards[a] for a in team.controlled if a in rewards]
            reward[k] = sum(own) / max(1, len(own))
            flags[0, k] = any(terms.values())
            flags[1, k] = any(truncs.values()) or not env.agents
            flags[2, k] = any(bool(i.get("success", False)) for i in infos.values())
            for j, (key, how) in enumerate(self.info_keys.items()):
                seen = [float(infos[a][key]) for a in team.controlled if key in infos.get(a, {})]
                if seen:
                    values[j, k] = max(seen) if how == "any" else sum(seen) / len(seen)
        return self.obs, self.index, reward, flags, values

    def close(self) -> None:
        for env in self.raw:
            env.close()


class PettingZooBatch(BatchedDecPOMDP):
    """B copies of an external PettingZoo ``ParallelEnv`` in DecTL's layout (module docstring): one
    :class:`CopyGroup` stepped in this process, or with ``num_workers`` = W > 0, W workers (Ray actors, or local
    processes with ``worker_backend=process``) holding B / W copies each and stepped concurrently (for slow
    simulators; a copy's episodes are the same either way). In-flight episodes of an external simulator cannot be
    checkpointed (``restorable = False``): a resumed run starts new episodes, seeded from the run's seed and the
    checkpoint's frame count (:meth:`restart_episodes`).
    """

    restorable = False
    supports_runs = False
    group_class = CopyGroup
    info_keys: dict[str, str] = {}
    """Step-info entries of the controlled agents reduced per copy (``any`` | ``mean``), exposed as ``step_info``."""

    def __init__(self, config: PettingZooConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        shares = np.array_split(np.arange(num_envs), max(1, min(config.num_workers, num_envs)))
        self.slices = [slice(int(ids[0]), int(ids[-1]) + 1) for ids in shares]
        self._ray = self._workers = None
        self._values = np.zeros((len(self.info_keys), num_envs), dtype=np.float32)
        args = [(config, ids.tolist(), seed, self.info_keys) for ids in shares]
        if config.num_workers:
            self.team = external_team(config)
            if config.worker_backend == "process":
                self._workers = ProcessWorkers(self.group_class, args, name=self.name)
                self.groups = []
            else:
                ray = init_ray("env.num_workers", "env.ray", **dict(config.ray))
                # no CPU reservation (the learner's process waits while they step); spread over the cluster's nodes
                actor = ray.remote(num_cpus=0, scheduling_strategy="SPREAD")(self.group_class)
                self.groups = [actor.remote(*a) for a in args]
                self._ray = ray
            info = self.team.info
            self._obs = np.zeros((num_envs, info.n_agents, info.obs_dim), dtype=np.float32)
            self._index = np.zeros((num_envs, info.n_agents), dtype=np.int64)
        else:  # one group in this process: its arrays are the batch's
            group = self.group_class(*args[0])
            self.groups, self.team = [group], group.team
            self._obs, self._index = group.obs, group.index
            info = self.team.info
        super().__init__(
            n_agents=info.n_agents, n_actions=info.n_actions, obs_dim=info.obs_dim,
            obs_cardinality=info.obs_cardinality, horizon=config.horizon, gamma=config.gamma,
            num_envs=num_envs, device=device, seed=seed,
        )

    @property
    def step_info(self) -> dict[str, torch.dtype]:
        return {key: torch.bool if how == "any" else torch.float32 for key, how in self.info_keys.items()}

    def step_values(self, reset: bool) -> dict[str, torch.Tensor]:
        out = {}
        for j, (key, dtype) in enumerate(self.step_info.items()):
            value = torch.zeros(self.batch_size[0]) if reset else torch.from_numpy(self._values[j].copy())
            out[key] = value.to(dtype=dtype, device=self.device)
        return out

    @property
    def pids(self) -> list[int]:
        """The worker processes (``worker_backend=process``); none otherwise."""
        return self._workers.pids if self._workers is not None else []

    def _call(self, method: str, args: list) -> list:
        """``method`` of every group with its own argument, in parallel on the workers; the groups' results."""
        if self._workers is not None:
            return self._workers.call(method, args)
        if self._ray is None:
            return [getattr(self.groups[0], method)(*args[0])]
        return self._ray.get([getattr(g, method).remote(*a) for g, a in zip(self.groups, args, strict=True)])

    def _call_one(self, group: int, method: str, args: list):
        """``method(*args)`` of one group only."""
        if self._workers is not None:
            return self._workers.call_one(group, method, args)
        if self._ray is None:
            return getattr(self.groups[0], method)(*args)
        return self._ray.get(getattr(self.groups[group], method).remote(*args))

    def _collect(self, results: list) -> list:
        """The workers' observations into the batch's arrays (in process they are the same arrays)."""
        if self._ray is not None or self._workers is not None:
            for part, out in zip(self.slices, results, strict=True):
                self._obs[part], self._index[part] = out[0], out[1]
        return results

    def agent_constants(self) -> dict[str, torch.Tensor]:
        return {"observation_mask": self.team.observation_mask}

    def _set_seed(self, seed: int | None) -> None:
        super()._set_seed(seed)
        if seed is not None and hasattr(self, "slices"):  # every copy's next episode from copy_seed(seed, b)
            self._call("seed_copies", [[seed] for _ in self.slices])

    def restart_episodes(self, salt: int) -> None:
        """Make the next reset start every copy at a fresh seeded episode (of seed, copy and ``salt``)."""
        self._call("reseed", [[salt] for _ in self.slices])

    def _init_state(self, idx):
        rows = set(range(self.batch_size[0]) if idx is None else idx.tolist())
        args = [[[b - part.start for b in range(part.start, part.stop) if b in rows]] for part in self.slices]
        self._collect(self._call("reset", args))

    def _transition(self, action):
        actions = action.tolist()
        results = self._collect(self._call("step", [[actions[part]] for part in self.slices]))
        reward = torch.from_numpy(np.concatenate([r[2] for r in results])).to(self.device)
        flags = torch.from_numpy(np.concatenate([r[3] for r in results], axis=1)).to(self.device)
        self._values = np.concatenate([r[4] for r in results], axis=1)
        return reward, flags[0], flags[2], flags[1]

    def _observe(self, idx=None):
        rows = slice(None) if idx is None else idx.cpu().numpy()
        return (torch.tensor(self._obs[rows], device=self.device),
                torch.tensor(self._index[rows], device=self.device))

    def close(self, *args, **kwargs):
        try:
            if self._workers is not None:
                self._workers.close()
            else:
                self._call("close", [[] for _ in self.groups])
        finally:
            if self._ray is not None:  # even when an actor died: none outlives the environment
                for actor in self.groups:
                    self._ray.kill(actor)
            super().close(*args, **kwargs)


class _WrappedCopy:
    """Picklable constructor of one wrapped copy (SerialEnv/ParallelEnv need a callable)."""

    def __init__(self, config: PettingZooConfig, seed: int | None):
        self.config, self.seed = config, seed

    def __call__(self):
        return PettingZooWrapper(env=build_raw(self.config), group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
                                 categorical_actions=True, done_on_any=True, seed=self.seed)


def make_external(config: PettingZooConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
    """A batched [num_envs] TorchRL env over copies of the external PettingZoo env, with ``.info`` set."""
    if config.adapter == "dectl":
        return PettingZooBatch(config, num_envs=num_envs, device=device, seed=seed)
    info = external_team(config).info
    batched_cls = TorchRLParallelEnv if config.parallel else SerialEnv
    # truncated at the horizon, as the dectl adapter's episodes are
    env = TransformedEnv(batched_cls(num_envs, _WrappedCopy(config, seed), device=device),
                         StepCounter(max_steps=config.horizon))
    if seed is not None:
        env.set_seed(seed)
    env.info = info
    env.n_agents = info.n_agents
    env.horizon = config.horizon
    env.name = "pettingzoo"
    return env
