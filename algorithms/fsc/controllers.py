"""Finite-state controllers (docs/SPEC.md §3.7): deterministic and stochastic batches, and the categorical
distributions G-DICE samples them from.

Each agent i has its own controller of N nodes. A **Moore** controller outputs an action per node, λᵢ(q); a
**Mealy** controller (the "pseudo-Mealy" form of the thesis-era code) outputs an action per node and observation,
λᵢ(q, o). Every agent starts in node 0 and, after each step, moves on the observation it receives, q′ = δᵢ(q, o′);
a Mealy controller then acts on (q′, o′). At t = 0 it acts on the observation the environment gives at a reset —
for an explicit model the *start* symbol (index |Ωᵢ|), so that its first action is a table entry of its own. The
observation indices are the environment's (``obs_cardinality`` of them); tables are padded to the team's largest
action count, and an agent's actions beyond its own count have probability 0.

:class:`FSCBatch` holds deterministic joint controllers, leading shape ``[..., K]``: ``act`` [..., K, n, N, C]
(C = 1 for Moore, O = ``obs_cardinality`` for Mealy) and ``next`` [..., K, n, N, O] (int64); :class:`StochasticFSC` the
same as probability rows over actions and next nodes. :class:`FSCDistribution` holds
per-seed sampling distributions, ``act`` [S, n′, N, C, A] and ``next`` [S, n′, N, O, N] (float64), with n′ = n
(one distribution per agent, decentralized) or 1 (``centralized``: one shared by all agents, sampled independently
by each). Sampling draws every entry by inverse CDF from the seed's own generator, in one call per seed whose
uniforms do not depend on the distributions, so an agent's tables depend only on its own distribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class ControllerSpace:
    """The shape of one team's controllers: each agent's action count, the observation indices an agent can see
    (the environment's ``obs_cardinality``: an explicit model's start symbol included), nodes per agent, Moore or
    Mealy."""

    n_actions: tuple[int, ...]
    observations: int
    nodes: int
    mealy: bool = False

    @property
    def n_agents(self) -> int:
        return len(self.n_actions)

    @property
    def A(self) -> int:  # noqa: N802 - the tables' action width
        return max(self.n_actions)

    @property
    def O(self) -> int:  # noqa: N802, E743 - the tables' observation width
        return self.observations

    @property
    def columns(self) -> int:
        """Columns of an action table: 1 (Moore) or one per observation (Mealy)."""
        return self.O if self.mealy else 1

    def action_mask(self, device=None) -> torch.Tensor:
        """[n, A] bool: the actions each agent has."""
        return torch.arange(self.A, device=device) < torch.tensor(self.n_actions, device=device).unsqueeze(-1)

    def policy_count_log10(self) -> float:
        """log₁₀ of how many deterministic joint controllers the space holds."""
        return sum(self.nodes * self.columns * math.log10(a) + self.nodes * self.O * math.log10(self.nodes)
                   for a in self.n_actions)


@dataclass
class FSCBatch:
    """Deterministic joint controllers (module docstring), leading shape ``[..., K]``."""

    act: torch.Tensor
    """[..., K, n, N, C] int64 action of each node (and, Mealy, last observation)."""
    next: torch.Tensor
    """[..., K, n, N, O] int64 next node of each node and observation."""
    space: ControllerSpace

    @property
    def count(self) -> int:
        """Joint controllers in the batch (every leading dimension together)."""
        return math.prod(self.act.shape[:-3])

    def flat(self) -> FSCBatch:
        """The same controllers with one leading dimension."""
        return FSCBatch(self.act.reshape(-1, *self.act.shape[-3:]), self.next.reshape(-1, *self.next.shape[-3:]),
                        self.space)

    def select(self, index) -> FSCBatch:
        return FSCBatch(self.act[index], self.next[index], self.space)


class FSCPolicy:
    """Executes one controller of a flat :class:`FSCBatch` in each of B episodes: episode b runs controller
    ``policy_of[b]``. ``act(obs_index, is_init, decide)`` moves every agent to its next node on the observation just
    received (to node 0 where an episode starts) and returns the actions [B, n] (a Mealy controller's at that
    observation). In an asynchronous Dec-POSMDP only the agents whose macro-action ended (``decide`` [B, n]) move
    on; the others keep their node and their action."""

    def __init__(self, batch: FSCBatch, policy_of: torch.Tensor):
        flat, space = batch.flat(), batch.space
        self.mealy, self.N, self.C, self.O = space.mealy, space.nodes, space.columns, space.O
        agents = torch.arange(space.n_agents, device=flat.act.device)
        self.first = (policy_of.unsqueeze(-1) * space.n_agents + agents) * self.N  # [B, n]: each row's node 0
        self.act_table, self.next_table = flat.act.reshape(-1), flat.next.reshape(-1)
        self.at = self.first.clone()  # the current node's row of the tables
        self.last = torch.zeros_like(self.first)  # each agent's action now

    def act(self, obs_index: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor | None = None) -> torch.Tensor:
        """``obs_index`` [B, n] this step's observations, ``is_init`` [B] or [B, 1] bool, ``decide`` [B, n] bool
        (None: every agent); returns [B, n]."""
        moved = self.first + self.next_table[self.at * self.O + obs_index]
        if decide is not None:
            moved = torch.where(decide, moved, self.at)
        self.at = torch.where(is_init.view(-1, 1), self.first, moved)
        action = self.act_table[self.at * self.C + obs_index if self.mealy else self.at]
        self.last = _held(action, self.last, is_init, decide)
        return self.last


def _held(action: torch.Tensor, last: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor | None):
    """The new ``action`` of the agents that decide (every agent at an episode's start), ``last`` of the others."""
    if decide is None:
        return action
    return torch.where(decide | is_init.view(-1, 1), action, last)


@dataclass
class StochasticFSC:
    """Stochastic joint controllers, leading shape ``[K]``: ``act`` [K, n, N, C, A] the probability of each action
    in each node (and, Mealy, last observation), ``next`` [K, n, N, O, N] of each next node (float64; rows on the
    simplex). Each agent draws its action and its next node from its own rows."""

    act: torch.Tensor
    next: torch.Tensor
    space: ControllerSpace

    @property
    def count(self) -> int:
        return self.act.shape[0]

    @classmethod
    def of(cls, batch: FSCBatch) -> StochasticFSC:
        """The deterministic controllers of ``batch`` (flattened) as one-hot rows."""
        flat, space = batch.flat(), batch.space
        one_hot = torch.nn.functional.one_hot
        return cls(one_hot(flat.act, space.A).double(), one_hot(flat.next, space.nodes).double(), space)

    def select(self, index) -> StochasticFSC:
        return StochasticFSC(self.act[index], self.next[index], self.space)

    def check(self) -> None:
        """ValueError unless every row is on the simplex (to 1e-9) and no agent has probability on actions beyond
        its own count: the exact and the Monte Carlo values would differ."""
        for name, rows in (("act", self.act), ("next", self.next)):
            if (rows < 0).any() or ((rows.sum(-1) - 1).abs() > 1e-9).any():
                raise ValueError(f"the {name} rows of a stochastic controller must be probabilities summing to 1")
        beyond = ~self.space.action_mask(self.act.device).view(1, self.space.n_agents, 1, 1, -1)
        if (self.act * beyond).any():
            raise ValueError("a stochastic controller gives probability to actions beyond an agent's own count")


class StochasticFSCPolicy:
    """Executes controller ``policy_of[b]`` of a :class:`StochasticFSC` in episode b, as :class:`FSCPolicy` does,
    drawing every agent's next node and action by inverse CDF: the batch's equal blocks of episodes (one per
    seed-batched run) each from its own generator of ``generators``."""

    def __init__(self, fsc: StochasticFSC, policy_of: torch.Tensor, generators: list[torch.Generator]):
        fsc.check()
        space = fsc.space
        self.mealy, self.N, self.C, self.O, self.gens = space.mealy, space.nodes, space.columns, space.O, generators
        agents = torch.arange(space.n_agents, device=fsc.act.device)
        self.first = (policy_of.unsqueeze(-1) * space.n_agents + agents) * self.N  # [B, n]: each row's node 0
        self.act_rows, self.next_rows = fsc.act.reshape(-1, space.A), fsc.next.reshape(-1, space.nodes)
        self.at = self.first.clone()
        self.last = torch.zeros_like(self.first)

    def _draw(self, rows: torch.Tensor) -> torch.Tensor:
        B, rest = rows.shape[0], rows.shape[1:-1]
        block = B // len(self.gens)
        u = torch.cat([torch.rand((block, *rest), generator=g, dtype=torch.float64, device=rows.device)
                       for g in self.gens])
        return categorical_draws(rows, u)

    def act(self, obs_index: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor | None = None) -> torch.Tensor:
        moved = self.first + self._draw(self.next_rows[self.at * self.O + obs_index])
        if decide is not None:  # every agent draws (the streams do not depend on who decides); the others stay
            moved = torch.where(decide, moved, self.at)
        self.at = torch.where(is_init.view(-1, 1), self.first, moved)
        action = self._draw(self.act_rows[self.at * self.C + obs_index if self.mealy else self.at])
        self.last = _held(action, self.last, is_init, decide)
        return self.last


def categorical_draws(probs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Draws [..., K, *shape] of categoricals ``probs`` [*shape, A] by inverse CDF with uniforms u [..., K, *shape];
    an entry of probability 0 is never drawn."""
    cdf = probs.cumsum(-1)
    cdf = cdf / cdf[..., -1:].clamp(min=1e-300)
    count = (u.unsqueeze(-1) >= cdf).sum(-1)
    last = (probs > 0).long().cumsum(-1).argmax(-1)  # the last positive entry (rounding must not pass it)
    return torch.minimum(count, last.expand_as(count))


@dataclass
class FSCDistribution:
    """Per-seed categorical distributions over joint controllers (module docstring)."""

    act: torch.Tensor
    """[S, n′, N, C, A] float64."""
    next: torch.Tensor
    """[S, n′, N, O, N] float64."""
    space: ControllerSpace
    frozen_next: bool = False
    """The transitions are fixed (a policy tree): only the actions are sampled from a distribution that learns."""

    @classmethod
    def uniform(cls, space: ControllerSpace, seeds: int, centralized: bool = False, device=None) -> FSCDistribution:
        if centralized and len(set(space.n_actions)) > 1:
            raise ValueError("a centralized distribution needs agents with the same actions")
        n = 1 if centralized else space.n_agents
        N, C, O, A = space.nodes, space.columns, space.O, space.A  # noqa: E741
        mask = space.action_mask(device)[:n].double()
        act = (mask / mask.sum(-1, keepdim=True)).view(1, n, 1, 1, A).expand(seeds, n, N, C, A).clone()
        nxt = torch.full((seeds, n, N, O, N), 1.0 / N, dtype=torch.float64, device=device)
        return cls(act, nxt, space)

    @classmethod
    def tree(cls, space: ControllerSpace, branching: int, seeds: int, centralized: bool = False,
             device=None) -> FSCDistribution:
        """Uniform actions on a fixed policy tree: node j moves on observation o < ``branching`` to its child
        j·branching + o + 1 (a full tree whose levels are the steps; :func:`tree_nodes`); leaves, and every other
        observation, go back to node 0."""
        out = cls.uniform(space, seeds, centralized, device)
        N = space.nodes
        child = torch.zeros(N, space.O, dtype=torch.long, device=device)
        for j in range(N):
            for o in range(min(branching, space.O)):
                if j * branching + o + 1 < N:
                    child[j, o] = j * branching + o + 1
        out.next = torch.nn.functional.one_hot(child, N).double().expand_as(out.next).clone()
        out.frozen_next = True
        return out

    @property
    def centralized(self) -> bool:
        return self.act.shape[1] == 1 and self.space.n_agents > 1

    @property
    def seeds(self) -> int:
        return self.act.shape[0]

    def _per_agent(self, table: torch.Tensor) -> torch.Tensor:
        return table.expand(table.shape[0], self.space.n_agents, *table.shape[2:]) if self.centralized else table

    def sample(self, count: int, generators: list[torch.Generator]) -> FSCBatch:
        """``count`` joint controllers per seed, [S, count, ...], each seed's from its own generator."""
        act, nxt = self._per_agent(self.act), self._per_agent(self.next)
        acts, nexts = [], []
        for s, g in enumerate(generators):
            u_act = torch.rand((count, *act.shape[1:-1]), generator=g, dtype=torch.float64, device=act.device)
            u_next = torch.rand((count, *nxt.shape[1:-1]), generator=g, dtype=torch.float64, device=act.device)
            acts.append(categorical_draws(act[s], u_act))
            nexts.append(categorical_draws(nxt[s], u_next))
        return FSCBatch(torch.stack(acts), torch.stack(nexts), self.space)

    # ------------------------------------------------------------------ the cross-entropy update
    def frequencies(self, elites: FSCBatch, weight: torch.Tensor) -> FSCDistribution:
        """The maximum-likelihood distributions of the elites [S, E, ...] with weights [S, E] (0: not an elite):
        each entry's frequency among them (pooled over agents when centralized). Seeds without elites keep
        their distributions."""
        w = weight.double()
        total = w.sum(1)
        act = self._frequency(elites.act, w, self.space.A)
        nxt = self._frequency(elites.next, w, self.space.nodes)
        if self.centralized:
            act, nxt = act.mean(1, keepdim=True), nxt.mean(1, keepdim=True)
        has = (total > 0).view(-1, 1, 1, 1, 1)
        nxt = self.next if self.frozen_next else torch.where(has, nxt, self.next)
        return FSCDistribution(torch.where(has, act, self.act), nxt, self.space, self.frozen_next)

    @staticmethod
    def _frequency(tables: torch.Tensor, w: torch.Tensor, width: int) -> torch.Tensor:
        one_hot = torch.nn.functional.one_hot(tables, width).double()  # [S, E, n, N, X, width]
        counts = (one_hot * w.view(*w.shape, 1, 1, 1, 1)).sum(1)
        return counts / w.sum(1).clamp(min=1e-300).view(-1, 1, 1, 1, 1)

    def smoothed(self, target: FSCDistribution, alpha: torch.Tensor | float) -> FSCDistribution:
        """α·target + (1 − α)·self (α per seed [S] or one number)."""
        a = torch.as_tensor(alpha, dtype=torch.float64, device=self.act.device).reshape(-1, 1, 1, 1, 1)
        return FSCDistribution(a * target.act + (1 - a) * self.act, a * target.next + (1 - a) * self.next,
                               self.space, self.frozen_next)

    def noised(self, omega: float, generators: list[torch.Generator]) -> FSCDistribution:
        """Every probability raised by |ε|, ε ~ N(0, ω²) per entry (the seed's generator), then renormalized;
        an agent's missing actions stay at 0."""
        if omega <= 0:
            return self
        mask = self._per_agent_mask()
        act, nxt = [], []
        for s, g in enumerate(generators):
            e_act = torch.randn(self.act.shape[1:], generator=g, dtype=torch.float64, device=self.act.device).abs()
            e_next = torch.randn(self.next.shape[1:], generator=g, dtype=torch.float64, device=self.act.device).abs()
            act.append(_normalized((self.act[s] + omega * e_act) * mask))
            nxt.append(self.next[s] if self.frozen_next else _normalized(self.next[s] + omega * e_next))
        return FSCDistribution(torch.stack(act), torch.stack(nxt), self.space, self.frozen_next)

    def _per_agent_mask(self) -> torch.Tensor:
        """[n′, 1, 1, A] the valid actions (of the first agent when centralized: all agents have the same)."""
        mask = self.space.action_mask(self.act.device)[: self.act.shape[1]]
        return mask.view(mask.shape[0], 1, 1, -1).double()

    # ------------------------------------------------------------------ entropy and its injection
    def entropies(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each distribution's entropy divided by its maximum (the log of its support): ``act`` [S, n′, N, C],
        ``next`` [S, n′, N, O]; 1 = uniform, 0 = degenerate."""
        h_act = entropy(self.act) / self._max_act_entropy()
        h_next = entropy(self.next) / math.log(self.space.nodes) if self.space.nodes > 1 else \
            torch.zeros(self.next.shape[:-1], dtype=torch.float64, device=self.next.device)
        return h_act, h_next

    def _max_act_entropy(self) -> torch.Tensor:
        counts = torch.tensor(self.space.n_actions[: self.act.shape[1]], dtype=torch.float64, device=self.act.device)
        return counts.log().clamp(min=1e-300).view(1, -1, 1, 1)

    def mean_entropy(self) -> torch.Tensor:
        """[S] mean normalized entropy over every distribution (single-action agents and one-node controllers have
        nothing to choose and are left out)."""
        h_act, h_next = self.entropies()
        n = self.act.shape[1]
        choosing = (torch.tensor(self.space.n_actions[:n], device=self.act.device) > 1).view(1, n, 1, 1)
        act_weight = choosing.expand_as(h_act).double()
        next_weight = torch.full_like(h_next, float(self.space.nodes > 1 and not self.frozen_next))
        total = (h_act * act_weight).sum((1, 2, 3)) + (h_next * next_weight).sum((1, 2, 3))
        return total / (act_weight.sum((1, 2, 3)) + next_weight.sum((1, 2, 3))).clamp(min=1)

    def injected(self, rate: float, seeds: torch.Tensor, threshold: float | None) -> FSCDistribution:
        """Maximal entropy injection (thesis eq. 4-10): θ ← (1 − rate)·θ + rate·uniform, in the seeds ``seeds``
        [S] bool, for the distributions whose normalized entropy is below ``threshold`` (None: every one)."""
        h_act, h_next = self.entropies()
        mask = self._per_agent_mask()
        uniform_act = (mask / mask.sum(-1, keepdim=True)).unsqueeze(0)
        uniform_next = torch.full_like(self.next, 1.0 / self.space.nodes)
        chosen = seeds.view(-1, 1, 1, 1)
        low_act = chosen & (h_act < threshold) if threshold is not None else chosen.expand_as(h_act)
        low_next = chosen & (h_next < threshold) if threshold is not None else chosen.expand_as(h_next)
        act = torch.where(low_act.unsqueeze(-1), (1 - rate) * self.act + rate * uniform_act, self.act)
        if not self.frozen_next:
            nxt = torch.where(low_next.unsqueeze(-1), (1 - rate) * self.next + rate * uniform_next, self.next)
        return FSCDistribution(act, self.next if self.frozen_next else nxt, self.space, self.frozen_next)

    def controllers(self) -> StochasticFSC:
        """Each seed's distribution as one stochastic joint controller (every agent acting on its own rows)."""
        return StochasticFSC(self._per_agent(self.act).clone(), self._per_agent(self.next).clone(), self.space)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"act": self.act, "next": self.next}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if state["act"].shape != self.act.shape or state["next"].shape != self.next.shape:
            raise ValueError(f"distributions of shapes {tuple(state['act'].shape)}, {tuple(state['next'].shape)} do "
                             f"not fit {tuple(self.act.shape)}, {tuple(self.next.shape)}")
        self.act, self.next = state["act"].to(self.act), state["next"].to(self.next)


def tree_nodes(branching: int, depth: int) -> int:
    """Nodes of a full policy tree of ``depth`` levels with ``branching`` observations per node."""
    return depth if branching == 1 else (branching**depth - 1) // (branching - 1)


def _normalized(p: torch.Tensor) -> torch.Tensor:
    return p / p.sum(-1, keepdim=True).clamp(min=1e-300)


def entropy(p: torch.Tensor) -> torch.Tensor:
    """The entropy (nats) of each categorical row of p [..., K]."""
    return -(p * p.clamp(min=1e-300).log()).sum(-1)
