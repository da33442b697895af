"""Batched Dec-POMDP base class (docs/SPEC.md §2, docs/ARCHITECTURE.md "One canonical data format").

One object steps B independent episodes as tensors on one device. Subclasses hold their state as tensors of
leading size B and implement three hooks:

* ``_init_state(idx)``: draw fresh initial states for the episodes ``idx`` (int64 [k]; ``None`` means all);
* ``_transition(action)``: advance every episode one joint step; returns team reward [B], terminated [B] and
  success [B] (all float/bool);
* ``_observe(idx)``: per-agent observations [k, n, obs_dim] (float32) and their discrete index [k, n] (int64) of
  episodes ``idx`` (``None`` means all B).

The base class turns these into TorchRL's multi-agent layout (group ``"agents"``), counts steps for truncation at the
horizon, and implements TorchRL's partial reset (``"_reset"`` mask) so that ``step_and_maybe_reset`` — the path the
collectors use — auto-resets finished episodes. ``step_and_maybe_reset`` itself is fused: it re-initialises and
re-observes only the finished episodes instead of TorchRL's generic full-batch reset and per-key merge, which at
large B costs more than the step (same contract and outputs as ``EnvBase.step_and_maybe_reset``). All randomness
comes from one ``torch.Generator`` per object, so a seed fixes every episode and episodes of a batch are independent
draws of one stream. A batch may hold the episodes of several independent runs (``seed`` a list of S seeds, the
batch split into S equal consecutive blocks, one ``torch.Generator`` per block): block s then draws exactly the
numbers a batch of B / S episodes seeded with seed s draws, so seed-batched training reproduces each seed's own run.
Subclasses draw through :meth:`rand` / :meth:`randint` with ``rows`` naming the episodes a draw is for. In-flight episodes can be checkpointed and continued exactly: ``episode_state`` with
``carried_step`` (the step handed to the policy next), and ``resume_episodes`` to restore both.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

GROUP = "agents"


@dataclass(frozen=True)
class EnvInfo:
    """What an algorithm may know about an environment before it starts (its capability check reads this)."""

    name: str
    n_agents: int
    n_actions: tuple[int, ...]
    """Number of discrete actions of each agent (agents may differ); the action spec uses the maximum."""
    obs_dim: int
    obs_cardinality: int | None
    """Number of distinct observations of one agent when observations are discrete, else None."""
    horizon: int
    gamma: float
    discrete_actions: bool = True

    @property
    def max_actions(self) -> int:
        return max(self.n_actions)


class BatchedDecPOMDP(EnvBase):
    """TorchRL ``EnvBase`` stepping ``num_envs`` episodes of an n-agent Dec-POMDP at once (docs/SPEC.md §2)."""

    batch_locked = True
    name = "dec_pomdp"
    restorable = True
    """Whether ``episode_state``/``load_episode_state`` capture the in-flight episodes (exact resume)."""
    supports_runs = True
    """Whether one batch may hold several seeds' episodes (every draw goes through ``rand``/``randint`` with rows)."""

    def __init__(
        self,
        *,
        n_agents: int,
        n_actions: tuple[int, ...],
        obs_dim: int,
        obs_cardinality: int | None,
        horizon: int,
        gamma: float,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | list[int] | None = None,
    ):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        seeds = [0 if seed is None else int(seed)] if not isinstance(seed, (list, tuple)) else [int(s) for s in seed]
        if len(seeds) > 1 and (not self.supports_runs or num_envs % len(seeds)):
            raise ValueError(f"{type(self).__name__} cannot split {num_envs} episodes into {len(seeds)} seeds' blocks")
        self.runs = len(seeds)
        self.n_agents = n_agents
        self.info = EnvInfo(self.name, n_agents, tuple(n_actions), obs_dim, obs_cardinality, horizon, gamma)
        self.horizon = horizon
        self.rngs = [torch.Generator(device=self.device) for _ in seeds]
        self.rng = self.rngs[0]
        self.reseed(seeds)
        self.t = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._carried: TensorDictBase | None = None
        self._resume: TensorDictBase | None = None
        self._constants = {k: v.to(self.device) for k, v in self.agent_constants().items()}
        self._make_specs()
        self._init_state(None)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, n = self.batch_size[0], self.n_agents
        dev = self.device
        constants = {key: (Categorical(2, shape=(B, n, *v.shape[1:]), dtype=torch.bool, device=dev)
                           if v.dtype == torch.bool else Unbounded(shape=(B, n, *v.shape[1:]), dtype=v.dtype,
                                                                     device=dev))
                     for key, v in self._constants.items()}
        info = self.info
        extra = {key: (Categorical(2, shape=(B, 1), dtype=dtype, device=dev) if dtype == torch.bool
                       else Unbounded(shape=(B, 1), dtype=dtype, device=dev)) for key, dtype in self.step_info.items()}
        self.observation_spec = Composite(
            {
                **extra,
                GROUP: Composite(
                    observation=Unbounded(shape=(B, n, info.obs_dim), dtype=torch.float32, device=dev),
                    observation_index=Unbounded(shape=(B, n), dtype=torch.int64, device=dev),
                    **constants,
                    shape=(B, n),
                ),
                "success": Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev),
                "is_init": Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev),
            },
            shape=(B,),
        )
        self.action_spec = Composite(
            {GROUP: Composite(action=Categorical(info.max_actions, shape=(B, n), device=dev), shape=(B, n))},
            shape=(B,),
        )
        self.reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded(shape=(B, n, 1), device=dev), shape=(B, n))}, shape=(B,)
        )
        flag = Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev)
        agent_flag = Categorical(2, shape=(B, n, 1), dtype=torch.bool, device=dev)
        self.done_spec = Composite(
            done=flag.clone(),
            terminated=flag.clone(),
            truncated=flag.clone(),
            **{
                GROUP: Composite(
                    done=agent_flag.clone(), terminated=agent_flag.clone(), truncated=agent_flag.clone(), shape=(B, n)
                )
            },
            shape=(B,),
        )

    # ------------------------------------------------------------- subclass API
    eval_metric_keys: tuple[str, ...] = ()
    """Extra per-evaluation metrics this domain reports (see ``envs.evaluation``)."""

    step_info: dict[str, torch.dtype] = {}
    """Per-episode entries [B, 1] at the root of every step besides the standard ones (e.g. a semi-Markov domain's
    decision-epoch ``duration``), given by :meth:`step_values`."""

    discount_steps: str | None = None
    """A semi-Markov domain whose decision epochs last several primitive time steps: the ``step_info`` entry that
    holds each epoch's number of steps, so that returns are discounted per time step, γ^(steps elapsed), at the
    decision epochs (Dec-POSMDP; docs/SPEC.md §3.6). None: γ per step of the environment."""

    def step_values(self, reset: bool) -> dict[str, torch.Tensor]:
        """The ``step_info`` entries [B] of the last transition (``reset``: of a fresh start)."""
        return {}

    def run_files(self) -> dict[str, str]:
        """Text files this domain adds to a training run's directory, name → content (``report.md``: the run's
        report; e.g. the quadrotor's detector likelihood tables). None by default."""
        return {}

    def agent_constants(self) -> dict[str, torch.Tensor]:
        """Per-agent entries that are the same at every step, [n, ...] each, added under ``"agents"`` of every step
        (e.g. an external team's ``observation_mask``)."""
        return {}

    def _init_state(self, idx: torch.Tensor | None) -> None:
        raise NotImplementedError

    def _transition(self, action: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(reward [B], terminated [B], success [B]) and optionally the environment's own truncated [B]."""
        raise NotImplementedError

    def _observe(self, idx: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The episode state as named tensors (checkpointing and replay); subclasses extend it."""
        return {"t": self.t}

    # -------------------------------------------------------------- helpers
    def rand(self, *shape: int, rows: torch.Tensor | None = None) -> torch.Tensor:
        """Uniform [0, 1) numbers of ``shape``, whose first dimension runs over the episodes ``rows`` (sorted int64;
        None: all B)."""
        if self.runs == 1:
            return torch.rand(shape, generator=self.rng, device=self.device)
        return self._per_session(lambda g, s: torch.rand(s, generator=g, device=self.device), shape, rows)

    def randint(self, high: int, *shape: int, rows: torch.Tensor | None = None) -> torch.Tensor:
        if self.runs == 1:
            return torch.randint(0, high, shape, generator=self.rng, device=self.device)
        return self._per_session(lambda g, s: torch.randint(0, high, s, generator=g, device=self.device), shape, rows)

    def _per_session(self, draw, shape: tuple[int, ...], rows: torch.Tensor | None) -> torch.Tensor:
        """Each seed's block draws its own rows' numbers from its own generator, in row order."""
        per = self.batch_size[0] // self.runs
        counts = [per] * self.runs if rows is None else \
            torch.bincount(rows // per, minlength=self.runs).tolist()
        if sum(counts) != shape[0]:
            raise ValueError(f"a draw of shape {tuple(shape)} for {sum(counts)} episodes: pass rows=")
        return torch.cat([draw(g, (k, *shape[1:])) for g, k in zip(self.rngs, counts, strict=True) if k])

    def reseed(self, seeds: int | list[int]) -> None:
        """Seed the generator of every seed's block (an int: a batch of one block)."""
        seeds = [seeds] if isinstance(seeds, int) else list(seeds)
        if len(seeds) != self.runs:
            raise ValueError(f"{len(seeds)} seeds for a batch of {self.runs} seeds' blocks")
        for g, s in zip(self.rngs, seeds, strict=True):
            g.manual_seed(int(s))

    def episode_state(self) -> dict:
        rng = self.rng.get_state() if self.runs == 1 else [g.get_state() for g in self.rngs]
        return {"rng": rng, **{k: v.clone() for k, v in self.state_tensors().items()}}

    def load_episode_state(self, state: dict) -> None:
        rng = state["rng"] if isinstance(state["rng"], list) else [state["rng"]]
        for g, s in zip(self.rngs, rng, strict=True):
            g.set_state(s)
        for key, value in self.state_tensors().items():
            value.copy_(state[key])

    def carried_step(self) -> TensorDictBase:
        """The step ``step_and_maybe_reset`` last handed on — what a collector feeds its policy next (observations,
        flags, and whatever the policy carries along, such as its recurrent state)."""
        if self._carried is None:
            raise RuntimeError("the environment has not been stepped yet: no step is carried")
        return self._carried

    def resume_episodes(self, state: dict, carried: dict) -> None:
        """Continue checkpointed episodes: restore ``episode_state()`` and make the next ``reset()`` return the
        carried step (a ``TensorDict.to_dict()`` of :meth:`carried_step`) instead of starting new episodes, so that
        a collector's ``reset()`` carries it into its next batch."""
        self.load_episode_state(state)
        resumed = TensorDict(carried, batch_size=self.batch_size, device=self.device)
        agents = carried.get(GROUP)
        if agents is not None:  # the group keeps its [B, n] batch (to_dict() drops nested batch sizes)
            resumed.set(GROUP, TensorDict(agents, batch_size=(*self.batch_size, self.n_agents), device=self.device))
        self._resume = resumed

    # -------------------------------------------------------------- EnvBase
    def _output(self, reward, terminated, truncated, success) -> TensorDictBase:
        """The step's TensorDict; ``reward=None`` marks a reset (``is_init`` true)."""
        B, n = self.batch_size[0], self.n_agents
        obs, index = self._observe()
        done = terminated | truncated
        agents = {
            "observation": obs,
            "observation_index": index,
            "done": done.view(B, 1, 1).expand(B, n, 1).clone(),
            "terminated": terminated.view(B, 1, 1).expand(B, n, 1).clone(),
            "truncated": truncated.view(B, 1, 1).expand(B, n, 1).clone(),
        }
        if reward is not None:
            agents["reward"] = reward.view(B, 1, 1).expand(B, n, 1).clone()
        for key, value in self._constants.items():
            agents[key] = value.expand(B, *value.shape).clone()
        extra = {key: value.view(B, 1) for key, value in self.step_values(reward is None).items()}
        # ``_new_unsafe`` skips per-entry validation: every entry here is built with the spec's shape and dtype
        return TensorDict._new_unsafe(
            {
                **extra,
                GROUP: TensorDict._new_unsafe(agents, batch_size=torch.Size((B, n)), device=self.device),
                "done": done.view(B, 1),
                "terminated": terminated.view(B, 1),
                "truncated": truncated.view(B, 1),
                "success": success.view(B, 1),
                "is_init": torch.full((B, 1), reward is None, dtype=torch.bool, device=self.device),
            },
            batch_size=torch.Size((B,)),
            device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if self._resume is not None:
            resumed, self._resume = self._resume, None
            return resumed
        idx = None
        if tensordict is not None:
            mask = tensordict.get("_reset", None)
            if mask is None and tensordict.get((GROUP, "_reset"), None) is not None:
                mask = tensordict.get((GROUP, "_reset")).any(-2)
            if mask is not None:
                idx = mask.reshape(-1).nonzero().squeeze(-1)
        self._restart(idx)
        false = torch.zeros(self.batch_size[0], dtype=torch.bool, device=self.device)
        return self._output(None, false, false, false)

    def _restart(self, idx: torch.Tensor | None) -> None:
        if idx is None:
            self.t.zero_()
        else:
            self.t[idx] = 0
        self._init_state(idx)

    def step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """``EnvBase.step_and_maybe_reset`` with the reset restricted to the finished episodes."""
        if tensordict.device != self.device:
            tensordict = tensordict.to(self.device)
        if "_step" in tensordict.keys():
            tensordict = self.step(tensordict)  # partial steps: TorchRL's general path
        else:  # ``_output`` is complete and typed, so EnvBase.step's post-processing has nothing to add
            self._assert_tensordict_shape(tensordict)
            out = self._step(tensordict)
            preset = tensordict.get("next", None)  # e.g. a recurrent policy's next state: kept, as EnvBase.step does
            if preset is not None:
                out.update(preset.exclude(*out.keys(True, True)))
            tensordict.set("next", out)
        tensordict_ = self._step_mdp(tensordict)
        if self._post_step_mdp_hooks is not None:
            tensordict, tensordict_ = self._post_step_mdp_hooks(tensordict, tensordict_)
        done = tensordict_.get("done").reshape(-1)
        idx = done.nonzero().squeeze(-1)
        if idx.numel():
            self._restart(idx)
            obs, index = self._observe(idx)
            # out-of-place: the root and "next" of the step share these tensors
            agents = tensordict_.get(GROUP)
            agents.set("observation", agents.get("observation").index_put((idx,), obs))
            agents.set("observation_index", agents.get("observation_index").index_put((idx,), index))
            for key in ("done", "terminated", "truncated"):
                agents.set(key, torch.zeros_like(agents.get(key)))
                tensordict_.set(key, torch.zeros_like(tensordict_.get(key)))
            tensordict_.set("success", torch.zeros_like(tensordict_.get("success")))
            tensordict_.set("is_init", done.view(-1, 1).clone())
            for key, value in self.step_values(True).items():  # a fresh start's entries, as reset() gives
                tensordict_.set(key, tensordict_.get(key).index_put((idx,), value[idx].view(-1, 1)))
        self._carried = tensordict_
        return tensordict, tensordict_

    def advance(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One joint step of every episode, [B, n] actions → reward, terminated, truncated, success [B], without
        building the step's TensorDict (and without auto-reset): the step's dynamics for fast paths such as batched
        policy evaluation (``envs.evaluation.discounted_returns``); ``observation_index()`` then reads the agents'
        observations."""
        result = self._transition(action)
        reward, terminated, success = result[:3]
        self.t += 1
        truncated = self.t >= self.horizon
        if len(result) == 4:  # the environment's own truncation (external simulators)
            truncated = truncated | result[3]
        return reward, terminated, truncated & ~terminated, success

    def observation_index(self) -> torch.Tensor:
        """[B, n] the agents' discrete observations now (a domain may skip building the float observations)."""
        return self._observe(None)[1]

    def observation(self) -> torch.Tensor:
        """[B, n, obs_dim] the agents' observations now (the fast path's counterpart of ``observation_index``)."""
        return self._observe(None)[0]

    asynchronous: bool = False
    """Agents' macro-actions end at different steps (a Dec-POSMDP stepped per primitive time step): ``decisions()``
    says whose ended, and a step ignores the actions of the others, whose macro-actions go on."""

    def decisions(self) -> torch.Tensor:
        """[B, n] bool: which agents choose a new action at the next step (their macro-action ended on the last
        transition; every agent after a reset). All true unless the domain is ``asynchronous``."""
        return torch.ones(self.batch_size[0], self.n_agents, dtype=torch.bool, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._output(*self.advance(tensordict.get((GROUP, "action"))))

    def _set_seed(self, seed: int | None) -> None:
        if self.runs > 1:
            raise ValueError("a batch of several seeds' blocks is seeded with reseed(seeds)")
        self.rng.manual_seed(0 if seed is None else int(seed))
