"""EPSCKO, entropy-based policy search with continuous kernel observations (docs/SPEC.md §3.10): ``algo=epscko``
learns one stochastic kernel-based controller per agent (``skfsa.py``) on a domain with continuous observations.

Every iteration k rolls the current stochastic joint controller out on ``samples`` (N_s) episodes, recording
every agent's decisions (node left, observation, node entered, macro-action); keeps the episodes whose return is
at least the previous iteration's worst elite V_w (−∞ at first); pushes the transitions of the ``elites`` (N_b)
best as one bundle into each agent's FIFO of ``queue`` (N_KLR) bundles; sets V_w to the lowest elite return;
moves each node's macro-action distribution to α·(the elites' choice frequencies at that node) + (1 − α)·itself;
and refits every node's transition function by weighted KLR on the queue's transitions — at most ``max_basis``
per agent, a random subset beyond, whose observations are the kernel basis — each transition of bundle b weighted
w_b / (transitions from its node in bundle b, among those kept). The uniform
share ε_q of a node decays as α smooths it out, ε ← (1 − α)·ε (DecTL's). With ``inject=maxent``, once the
elite mean has settled (the gate of ``algo=gdice``), every distribution whose normalized entropy (a transition
function's: averaged over the kernel points) is below ``inject_threshold`` is mixed with the uniform one at
rate α_EI and V_w is reset to −∞.

The controller returned is the one of the iteration whose N_s episodes scored best (anytime), re-evaluated on
``final_rollouts`` fresh episodes; the last iteration's is re-evaluated beside it (``value_final``). A job searches
``seeds`` runs at once (seed-batched, each run's episodes and draws from its own seed's streams). Rows per
iteration: ``iteration``, ``evaluations``, ``wall_time_s``, ``value`` (the mean return of the N_s episodes),
``value_se``, ``best``, ``iteration_best``, ``elite_mean``, ``worst_elite``, ``entropy``, ``injected``,
``basis``, ``fit_s``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import ClassVar

import torch

from algorithms.base import Algorithm, BatchedRun, seed_runs
from algorithms.fsc.evaluation import derived_seed
from algorithms.fsc.gdice import converged, select_elites
from algorithms.fsc.search import SearchProcedure
from algorithms.fsc.skfsa import SKFSA, SKFSAPolicy, bundle_weights, fit_klr, rbf
from dectl.context import Outcome
from dectl.schema import ConfigError, param
from dectl.stats import curve_auc, curve_final
from envs import ENVS, make_env
from envs.capabilities import BoundedObservations
from envs.evaluation import discounted_returns

COLUMNS = ("iteration", "evaluations", "wall_time_s", "value", "value_se", "best", "iteration_best", "elite_mean",
           "worst_elite", "entropy", "injected", "basis", "fit_s")


@dataclass
class EpsckoConfig:
    """EPSCKO (docs/SPEC.md §3.10); the numbers marked DecTL's are not in the sources."""

    name: str = param("epscko", "algorithm name")
    nodes: int = param(6, "controller nodes per agent (N_n)", ge=1)
    iterations: int = param(100, "iterations (N_k)", ge=1)
    samples: int = param(200, "episodes of the current controller per iteration (N_s; DecTL's)", ge=1)
    elites: int = param(20, "best episodes pushed as one bundle (N_b; DecTL's)", ge=1)
    threshold: str = param("none", "worst_elite: only episodes at least the last iteration's worst elite "
                                          "may be elites (G-DICE's rule); none: the N_b best of every iteration",
                           choices=("worst_elite", "none"))
    queue: int = param(5, "bundles each agent's transition data keeps (N_KLR; DecTL's)", ge=1)
    alpha: float = param(0.5, "learning rate α: the bundles' weights and the macro-action update (DecTL's)",
                         gt=0.0, le=1.0)
    sigma: float = param(0.5, "RBF kernel radius σ, in observation units (DecTL's)", gt=0.0)
    l2: float = param(1e-3, "L2 weight λ of the KLR fit (DecTL's)", ge=0.0)
    max_basis: int = param(256, "kernel points per agent at most (a random subset of the queue beyond; DecTL's)",
                           ge=1)
    fit_iterations: int = param(40, "L-BFGS iterations of one KLR fit", ge=1)
    inject: str = param("maxent", "none, or maxent: maximal entropy injection once converged (thesis eq. 4-10)",
                        choices=("none", "maxent"))
    inject_rate: float = param(0.03, "α_EI: the uniform distribution's share per injection", ge=0.0, lt=1.0)
    inject_threshold: float = param(0.3, "normalized entropy below which a distribution is injected (DecTL's)",
                                    ge=0.0, le=1.0)
    inject_patience: int = param(5, "the gate: iterations over which the elite mean must have settled (DecTL's)",
                                 ge=1)
    inject_tol: float = param(0.01, "the gate: how far (relative, ×max(1, |mean|)) it may have moved (DecTL's)",
                              ge=0.0)
    final_rollouts: int = param(20_000, "episodes of the returned controller's re-evaluation", ge=1)
    checkpoint_every: int = param(10, "iterations between checkpoints", ge=1)

    def check(self, prefix: str) -> None:
        if self.elites > self.samples:
            raise ConfigError(f"{prefix}.elites (N_b = {self.elites}) must be at most {prefix}.samples "
                              f"(N_s = {self.samples}).")


CHUNK = 4096
"""Episodes per run in one batch of the final re-evaluation."""


def stack(fscs: list[SKFSA]) -> SKFSA:
    """One batch of single-run controllers, their kernel bases padded to the longest."""
    M = max(f.basis.shape[2] for f in fscs)

    def pad(x, dim):
        extra = M - x.shape[dim]
        if extra == 0:
            return x
        shape = list(x.shape)
        shape[dim] = extra
        return torch.cat([x, torch.zeros(shape, dtype=x.dtype, device=x.device)], dim)

    return SKFSA(torch.cat([f.act for f in fscs]), torch.cat([pad(f.basis, 2) for f in fscs]),
                 torch.cat([pad(f.basis_mask, 2) for f in fscs]), torch.cat([pad(f.weights, 3) for f in fscs]),
                 torch.cat([f.mix for f in fscs]), fscs[0].sigma, fscs[0].n_actions)


def point_weights(start: torch.Tensor, bundle: torch.Tensor, mask: torch.Tensor, weights: torch.Tensor,
                  nodes: int) -> torch.Tensor:
    """Each transition's weight for each node, [..., N, M]: w_b·[it left node q] / (transitions from q in its
    bundle b), for transitions [..., M] (the node left, the bundle, whether it exists) and bundle weights [..., L];
    a node's weights then sum to the weight of the bundles that hold transitions from it."""
    q = torch.arange(nodes, device=start.device).view(*([1] * (start.dim() - 1)), nodes, 1)
    from_node = (start.unsqueeze(-2) == q) & mask.unsqueeze(-2)  # [..., N, M]
    slot = bundle.unsqueeze(-2).expand(from_node.shape)
    per_bundle = torch.zeros(*from_node.shape[:-1], weights.shape[-1], dtype=torch.float64, device=start.device)
    per_bundle.scatter_add_(-1, slot, from_node.double())
    w = weights.unsqueeze(-2).expand(*from_node.shape[:-1], weights.shape[-1]).gather(-1, slot)
    return torch.where(from_node, w / per_bundle.gather(-1, slot).clamp(min=1), torch.zeros_like(w))


class EpsckoProcedure(SearchProcedure):
    """The search loop (module docstring) on the runtime's context."""

    @classmethod
    def check(cls, exp) -> None:
        name = exp.env.name
        spec = ENVS[name]
        if not spec.native or name == "multitask":
            raise ConfigError(f"algo=epscko rolls its controllers out on DecTL's own batched domains; env={name} "
                              f"is not one.")
        bounded = issubclass(spec.env_class, BoundedObservations)
        if exp.info.obs_cardinality is not None and not bounded:
            raise ConfigError(f"algo=epscko learns controllers over continuous observations, but env={name} has "
                              f"discrete ones only: use algo=gdice.")

    def __init__(self, exp, ctx):
        super().__init__(exp, ctx, COLUMNS)
        cfg, info = self.cfg, self.info
        S = len(self.seeds)
        self.fsc = SKFSA.uniform(S, info.n_actions, cfg.nodes, info.obs_dim, cfg.sigma, self.device)
        self.best_fsc = [self.fsc.select(torch.tensor([s])) for s in range(S)]
        f64 = dict(dtype=torch.float64, device=self.device)
        self.decisions = info.horizon + 1
        P, n, L, D = cfg.elites * self.decisions, info.n_agents, cfg.queue, info.obs_dim
        self.queue = {"obs": torch.zeros(S, n, L, P, D, **f64),
                      "start": torch.zeros(S, n, L, P, dtype=torch.long, device=self.device),
                      "end": torch.zeros(S, n, L, P, dtype=torch.long, device=self.device),
                      "valid": torch.zeros(S, n, L, P, dtype=torch.bool, device=self.device)}
        self.filled = torch.zeros(S, dtype=torch.long, device=self.device)
        self.env = make_env(exp.env, num_envs=S * cfg.samples, device=self.device,
                            seed=self.seeds if S > 1 else self.seeds[0])

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        return {"fsc": self.fsc.state_dict(), "best_fsc": [f.state_dict() for f in self.best_fsc],
                "worst": self.worst, "best": self.best, "history": self.history, "queue": self.queue,
                "filled": self.filled, "generators": [g.get_state() for g in self.generators],
                "iteration": self.iteration, "evaluations": self.evaluations}

    def load(self, state: dict) -> None:
        self.fsc = SKFSA.from_state(state["fsc"])
        self.best_fsc = [SKFSA.from_state(s) for s in state["best_fsc"]]
        self.worst, self.best, self.history = state["worst"], state["best"], state["history"]
        self.queue, self.filled = state["queue"], state["filled"]
        for g, s in zip(self.generators, state["generators"], strict=True):
            g.set_state(s)
        self.iteration, self.evaluations = int(state["iteration"]), int(state["evaluations"])

    # ------------------------------------------------------------------ one iteration
    def rollouts(self, fsc: SKFSA, env, salt: int, record: bool):
        """Returns [S, B] of ``fsc`` on B fresh episodes per run (and the decisions, when recorded)."""
        S = len(self.seeds)
        seeds = [derived_seed(s, salt) for s in self.seeds]
        gens = [torch.Generator(device=self.device).manual_seed(s + 7_777_777) for s in seeds]
        policy = SKFSAPolicy(fsc, env.batch_size[0], gens, self.decisions if record else 0)
        returns = discounted_returns(policy.act, env, self.info.gamma, seeds if S > 1 else seeds[0], continuous=True)
        return returns.view(S, -1), policy.record

    def push(self, record, order: torch.Tensor, is_elite: torch.Tensor) -> None:
        """The elite episodes' transitions (k ≥ 1) as the newest bundle of every run that has elites."""
        S, E = order.shape
        n = self.info.n_agents

        def elite(x):
            idx = order.view(S, E, *([1] * (x.dim() - 2))).expand(S, E, *x.shape[2:])
            return x.gather(1, idx)

        valid = elite(record.valid) & (elite(record.start) >= 0) & is_elite.view(S, E, 1, 1)
        flat = {"obs": elite(record.obs), "start": elite(record.start).clamp(min=0), "end": elite(record.end),
                "valid": valid}
        has = is_elite.any(1)
        for key, x in flat.items():  # [S, E, n, K, ...] → [S, n, E·K, ...]
            bundle = x.transpose(1, 2).reshape(S, n, -1, *x.shape[4:])
            rolled = torch.cat([self.queue[key][:, :, 1:], bundle.unsqueeze(2)], 2)
            self.queue[key] = torch.where(has.view(S, *([1] * (rolled.dim() - 1))), rolled, self.queue[key])
        self.filled = torch.where(has, (self.filled + 1).clamp(max=self.cfg.queue), self.filled)

    def refit(self) -> SKFSA:
        """Every node's transition function by weighted KLR on the queue (module docstring)."""
        cfg, q = self.cfg, self.queue
        S, n, L, P = q["valid"].shape
        N, dev = cfg.nodes, self.device
        bundle = torch.arange(L, device=dev).view(1, 1, L, 1).expand(S, n, L, P)
        weights = torch.zeros(S, L, dtype=torch.float64, device=dev)
        for s in range(S):  # the newest `filled` slots hold bundles 1 … filled (oldest first)
            f = int(self.filled[s])
            if f:
                weights[s, L - f:] = bundle_weights(f, cfg.alpha).to(dev)
        valid = q["valid"].reshape(S, n, L * P)
        keys = torch.stack([torch.rand(n, L * P, generator=g, dtype=torch.float64, device=dev)
                            for g in self.generators]) + valid.double()  # valid points first, in random order
        M = min(int(valid.sum(-1).max()), cfg.max_basis)
        pick = keys.topk(M, -1).indices  # [S, n, M]
        take = lambda x: x.reshape(S, n, L * P, *x.shape[4:]).gather(  # noqa: E731
            2, pick.view(S, n, M, *([1] * (x.dim() - 4))).expand(S, n, M, *x.shape[4:]))
        obs, start, end, mask = take(q["obs"]), take(q["start"]), take(q["end"]), take(q["valid"])
        c = point_weights(start, take(bundle), mask, weights.unsqueeze(1).expand(S, n, L), N)
        K = rbf(obs, obs, cfg.sigma) * (mask.unsqueeze(-1) & mask.unsqueeze(-2))
        W = fit_klr(K.view(S * n, M, M), end.view(S * n, M), c.view(S * n, N, M), N, cfg.l2, cfg.fit_iterations)
        return dataclasses.replace(self.fsc, basis=obs, basis_mask=mask, weights=W.view(S, n, N, M, N))

    def act_update(self, record, order: torch.Tensor, is_elite: torch.Tensor) -> torch.Tensor:
        """The macro-action distributions moved toward the elites' choice frequencies at each node."""
        S, E = order.shape
        n, N, A = self.fsc.act.shape[1:]
        pick = order.view(S, E, 1, 1).expand(S, E, n, record.valid.shape[-1])
        valid = record.valid.gather(1, pick) & is_elite.view(S, E, 1, 1)
        node, action = record.end.gather(1, pick), record.action.gather(1, pick)
        counts = torch.zeros(S, n, N * A, dtype=torch.float64, device=self.device)
        counts.scatter_add_(2, (node * A + action).transpose(1, 2).reshape(S, n, -1),
                            valid.transpose(1, 2).reshape(S, n, -1).double())
        counts = counts.view(S, n, N, A)
        total = counts.sum(-1, keepdim=True)
        target = torch.where(total > 0, counts / total.clamp(min=1e-300), self.fsc.act)
        return self.cfg.alpha * target + (1 - self.cfg.alpha) * self.fsc.act

    def inject(self, fsc: SKFSA, runs: torch.Tensor) -> SKFSA:
        """Maximal entropy injection in the runs ``runs`` [S] (module docstring)."""
        cfg = self.cfg
        h_act, h_next = fsc.entropies()
        valid = fsc.action_mask().unsqueeze(0).unsqueeze(2).expand_as(fsc.act)
        uniform = valid.double() / valid.sum(-1, keepdim=True)
        low_act = runs.view(-1, 1, 1) & (h_act < cfg.inject_threshold)
        act = torch.where(low_act.unsqueeze(-1), (1 - cfg.inject_rate) * fsc.act + cfg.inject_rate * uniform,
                          fsc.act)
        low_next = runs.view(-1, 1, 1) & (h_next < cfg.inject_threshold)
        mix = torch.where(low_next, 1 - (1 - cfg.inject_rate) * (1 - fsc.mix), fsc.mix)
        return dataclasses.replace(fsc, act=act, mix=mix)

    def step(self) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        self.iteration += 1
        k = self.iteration
        values, record = self.rollouts(self.fsc, self.env, salt=k, record=True)
        self.evaluations += cfg.samples
        value, value_se = values.mean(1), values.std(1) / math.sqrt(values.shape[1]) if values.shape[1] > 1 \
            else torch.zeros_like(values[:, 0])
        improved = value > self.best
        for s in improved.nonzero().view(-1).tolist():
            self.best_fsc[s] = self.fsc.select(torch.tensor([s]))
        self.best = torch.where(improved, value, self.best)
        floor = self.worst if cfg.threshold == "worst_elite" else torch.full_like(self.worst, -math.inf)
        order, is_elite = select_elites(values, floor, cfg.elites)
        elite_values = values.gather(1, order)
        has = is_elite.any(1)
        lowest = torch.where(is_elite, elite_values, torch.full_like(elite_values, math.inf)).min(1).values
        self.worst = torch.where(has, lowest, self.worst)
        act = self.act_update(record, order, is_elite)
        self.push(record, order, is_elite)
        mix = torch.where(has.view(-1, 1, 1), (1 - cfg.alpha) * self.fsc.mix, self.fsc.mix)
        self.fsc = dataclasses.replace(self.fsc, act=act, mix=mix)
        start = time.perf_counter()
        self.fsc = self.refit()
        fit_s = time.perf_counter() - start
        elite_mean = torch.where(is_elite, elite_values, torch.zeros_like(elite_values)).sum(1) / \
            is_elite.sum(1).clamp(min=1)
        self.history = torch.cat([self.history, torch.where(has, elite_mean, math.nan).unsqueeze(1)], 1)
        self.history = self.history[:, -(cfg.inject_patience + 1):]
        injected = torch.zeros(len(self.seeds), dtype=torch.bool, device=self.device)
        if cfg.inject == "maxent":
            injected = converged(self.history, cfg.inject_patience, cfg.inject_tol)
            if injected.any():
                self.fsc = self.inject(self.fsc, injected)
                self.worst = torch.where(injected, -math.inf, self.worst)
        h_act, h_next = self.fsc.entropies()
        return {"value": value, "value_se": value_se, "iteration_best": values.max(1).values,
                "elite_mean": torch.where(has, elite_mean, math.nan), "worst_elite": self.worst,
                "entropy": (h_act.mean((1, 2)) + h_next.mean((1, 2))) / 2, "injected": injected.double(),
                "basis": self.fsc.basis_mask.sum(-1).double().mean(-1),
                "fit_s": torch.full_like(value, fit_s)}

    # ------------------------------------------------------------------ the run
    def postfix(self, stats: dict[str, torch.Tensor]) -> dict[str, str]:
        return {"value": f"{float(stats['value'].mean()):.3f}", **super().postfix(stats)}

    def close(self) -> None:
        self.env.close()

    def final_values(self, fsc: SKFSA, salt: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and standard error [S] of ``fsc`` on ``final_rollouts`` fresh episodes per run (in chunks)."""
        S, total = len(self.seeds), self.cfg.final_rollouts
        returns = []
        for i, start in enumerate(range(0, total, CHUNK)):
            size = min(CHUNK, total - start)
            env = make_env(self.exp.env, num_envs=S * size, device=self.device,
                           seed=self.seeds if S > 1 else self.seeds[0])
            try:
                returns.append(self.rollouts(fsc, env, salt=salt + i, record=False)[0])
            finally:
                env.close()
        r = torch.cat(returns, 1)
        se = r.std(1) / math.sqrt(r.shape[1]) if r.shape[1] > 1 else torch.zeros_like(r[:, 0])
        return r.mean(1), se

    def finish(self) -> Outcome:
        value, se = self.final_values(stack(self.best_fsc), salt=10**6 - 200)  # episodes no iteration drew
        last, last_se = self.final_values(self.fsc, salt=10**6 - 100)

        def per_run(s: int, rows: list[dict]) -> tuple[dict, dict]:
            values = [r["value"] for r in rows]
            return ({"value_final": float(last[s]), "value_final_se": float(last_se[s]),
                     "final_value": curve_final(values), "auc_value": curve_auc(values)},
                    {"best": self.best_fsc[s].state_dict(), "final": self.fsc.select(torch.tensor([s])).state_dict(),
                     "nodes": self.cfg.nodes})

        return self.conclude(value, se, f"{self.cfg.final_rollouts} rollouts", per_run,
                             {"value": "mean return of the iteration's episodes", "entropy": "mean normalized entropy",
                              "fit_s": "KLR fit time (s)"}, "episodes")


class Epscko(Algorithm):
    """``algo=epscko``: the schema and checks; :class:`EpsckoProcedure` runs it."""

    name = "epscko"
    Config = EpsckoConfig
    procedure = EpsckoProcedure
    smoke: ClassVar[dict] = {"iterations": 3, "samples": 16, "elites": 4, "final_rollouts": 64, "fit_iterations": 20}

    @classmethod
    def runs_of(cls, config: EpsckoConfig, seed: int, seeds: int) -> list[BatchedRun]:
        return seed_runs(config, seed, seeds)
