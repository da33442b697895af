"""G-DICE, graph-based direct cross-entropy policy search over finite-state controllers (docs/SPEC.md §3.8):
``algo=gdice``, and Monte Carlo search (``algo=mc_search``) as its baseline.

Per agent, categorical distributions over each node's action and each (node, observation)'s next node
(``controllers.py``), uniform at first. Each iteration k samples ``samples`` (N_s) deterministic joint controllers,
evaluates them (``evaluation.py``: exact on an explicit model when the product space is small, else M rollouts
each), keeps those whose value is at least the previous iteration's worst elite value V_w (−∞ at first), takes the
``elites`` (N_b) best of them, sets V_w to the lowest elite value, and moves the distributions towards the elites'
frequencies: θ ← α_k·θ_elites + (1 − α_k)·θ. The best controller sampled so far is kept (anytime) and, at the end,
re-evaluated — exactly, or with ``final_rollouts`` fresh rollouts, since the best of many noisy estimates is biased
upwards.

Options: ``schedule=dynamic`` (Kroese et al.: α_k = α₀ − α₀(1 − 1/k)^β), ``noise=linear`` (Thiery & Scherrer: every
probability raised by |ε|, ε ~ N(0, ω_k²), ω_k = max(ω_max − r·k, 0), then renormalized — DecTL's reading for
categoricals), ``inject=maxent`` (the thesis's maximal entropy injection, eq. 4-10: once the search has converged,
every distribution whose normalized entropy is below ``inject_threshold`` is mixed with the uniform one at rate
α_EI and V_w is reset to −∞; DecTL's convergence gate, the paper's being unpublished: the elite mean moved by at
most ``inject_tol``·max(1, |mean|) over the last ``inject_patience`` iterations), ``controller=moore|mealy``,
``centralized`` (one distribution shared by all agents; the default gives each agent its own).

A job trains ``seeds`` runs at once (seed-batched: one distribution per run, stacked; their rollouts in one batch
of the environment, each run's from its own seed's episodes), so a run is the same alone or batched. Each
iteration writes a row per run (``metrics.csv``: ``iteration``, ``evaluations``, ``wall_time_s``, ``best``,
``iteration_best``, ``sample_mean``, ``elite_mean``, ``worst_elite``, ``entropy``, ``injected``, ``alpha``);
checkpoints hold the distributions, thresholds, best controllers, gate history and generators (exact resume).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from algorithms.base import Algorithm, BatchedRun, seed_runs
from algorithms.fsc.controllers import ControllerSpace, FSCBatch, FSCDistribution, tree_nodes
from algorithms.fsc.evaluation import EXACT_STATES, RolloutEvaluator, exact_value
from algorithms.fsc.search import SearchProcedure
from dectl.context import Outcome
from dectl.schema import ConfigError, param
from dectl.stats import curve_auc, curve_final
from envs import ENVS
from envs.base import EnvInfo
from envs.explicit import ExplicitConfig

COLUMNS = ("iteration", "evaluations", "wall_time_s", "best", "iteration_best", "sample_mean", "elite_mean",
           "worst_elite", "entropy", "injected", "alpha")


@dataclass
class GDiceConfig:
    """G-DICE (docs/SPEC.md §3.8); the numbers marked DecTL's are not in the sources."""

    name: str = param("gdice", "algorithm name")
    nodes: int = param(5, "controller nodes per agent (N_n; structure=tree: set by the horizon)", ge=1)
    structure: str = param("graph", "graph: transitions sampled and learned (G-DICE); tree: a fixed policy tree of "
                                    "the horizon, only its actions searched (DICE on policy trees)",
                           choices=("graph", "tree"))
    controller: str = param("moore", "moore: an action per node; mealy: per node and observation",
                            choices=("moore", "mealy"))
    iterations: int = param(100, "iterations (N_k)", ge=1)
    samples: int = param(50, "joint controllers sampled per iteration (N_s)", ge=1)
    elites: int = param(5, "elite controllers per iteration (N_b)", ge=1)
    alpha: float = param(0.1, "learning rate α of the smoothed update (α₀ when schedule=dynamic)", gt=0.0, le=1.0)
    schedule: str = param("fixed", "fixed α, or dynamic: α_k = α₀ − α₀(1 − 1/k)^β (Kroese et al.)",
                          choices=("fixed", "dynamic"))
    schedule_beta: float = param(15.0, "β of the dynamic schedule", gt=0.0)
    noise: str = param("none", "none, or linear: noise ω_k = max(ω_max − r·k, 0) added each iteration "
                               "(Thiery & Scherrer)", choices=("none", "linear"))
    noise_max: float = param(0.02, "ω_max of the linear noise", ge=0.0)
    noise_rate: float = param(0.0005, "r of the linear noise (per iteration)", ge=0.0)
    inject: str = param("none", "none, or maxent: maximal entropy injection once converged (thesis eq. 4-10)",
                        choices=("none", "maxent"))
    inject_rate: float = param(0.03, "α_EI: the uniform distribution's share per injection", ge=0.0, lt=1.0)
    inject_threshold: float | None = param(0.02, "normalized entropy below which a distribution is degenerate and "
                                                 "is injected (null: every distribution; DecTL's default, from the "
                                                 "thesis-era code)", ge=0.0, le=1.0)
    inject_patience: int = param(5, "the gate: iterations over which the elite mean must have settled (DecTL's)",
                                 ge=1)
    inject_tol: float = param(0.01, "the gate: how far (relative, ×max(1, |mean|)) it may have moved (DecTL's)",
                              ge=0.0)
    centralized: bool = param(False, "one distribution shared by all agents (each still samples its own "
                                     "controller); false: one per agent")
    evaluator: str = param("auto", "exact (explicit models), mc (rollouts) or auto (exact where it fits)",
                           choices=("auto", "exact", "mc"))
    rollouts: int = param(1000, "Monte Carlo rollouts per sampled controller", ge=1)
    final_rollouts: int = param(20_000, "rollouts of the returned controller's re-evaluation (where not exact)",
                                ge=1)
    checkpoint_every: int = param(10, "iterations between checkpoints", ge=1)

    def check(self, prefix: str) -> None:
        if self.elites > self.samples:
            raise ConfigError(f"{prefix}.elites (N_b = {self.elites}) must be at most {prefix}.samples "
                              f"(N_s = {self.samples}).")


@dataclass
class MCSearchConfig(GDiceConfig):
    """Monte Carlo search: G-DICE's sampling and best-so-far without any update (α = 0), the baseline."""

    name: str = param("mc_search", "algorithm name")
    alpha: float = param(0.0, "no update: every iteration samples the uniform distributions", ge=0.0, le=0.0)
    inject: str = param("none", "no injection (the distributions stay uniform)", choices=("none",))
    noise: str = param("none", "no noise (the distributions stay uniform)", choices=("none",))


def alphas(cfg: GDiceConfig, k: int) -> float:
    """α_k of iteration k (from 1)."""
    if cfg.schedule == "dynamic":
        return cfg.alpha - cfg.alpha * (1 - 1 / k) ** cfg.schedule_beta
    return cfg.alpha


def noise_level(cfg: GDiceConfig, k: int) -> float:
    return max(cfg.noise_max - cfg.noise_rate * k, 0.0) if cfg.noise == "linear" else 0.0


def select_elites(values: torch.Tensor, worst: torch.Tensor, elites: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The indices [S, N_b] of the best samples per run and whether each is an elite (its value at least the
    previous worst elite ``worst`` [S]; fewer than N_b samples may pass)."""
    passed = values >= worst.unsqueeze(-1)
    ranked = torch.where(passed, values, torch.full_like(values, -math.inf))
    order = ranked.sort(dim=-1, descending=True, stable=True).indices[:, :elites]
    return order, passed.gather(1, order)


def converged(history: torch.Tensor, patience: int, tol: float) -> torch.Tensor:
    """[S] bool: the last ``patience`` + 1 elite means (``history`` [S, ≥ patience + 1], NaN where a run had no
    elites) span at most tol·max(1, |last|) (DecTL's gate; module docstring)."""
    if history.shape[1] < patience + 1:
        return torch.zeros(history.shape[0], dtype=torch.bool, device=history.device)
    window = history[:, -(patience + 1):]
    span = window.max(1).values - window.min(1).values
    return ~window.isnan().any(1) & (span <= tol * window[:, -1].abs().clamp(min=1.0))


TREE_NODES = 4096
"""Largest policy tree ``structure=tree`` builds."""


def tree_shape(exp) -> tuple[int, int]:
    """(observations per node, nodes) of the full policy tree over the environment's horizon: an explicit model's
    observations (its start symbol is no branch), else every observation index."""
    if isinstance(exp.env, ExplicitConfig):
        counts = set(exp.env.model().n_obs)
        if len(counts) > 1:
            raise ConfigError(f"algo.structure=tree needs agents with equally many observations (env={exp.info.name}"
                              f" has {sorted(counts)}).")
        branching = counts.pop()
    else:
        branching = exp.info.obs_cardinality
    nodes = tree_nodes(branching, exp.info.horizon)
    if nodes > TREE_NODES:
        raise ConfigError(f"algo.structure=tree: a policy tree of {exp.info.horizon} steps over {branching} "
                          f"observations has {nodes:,} nodes (the cap is {TREE_NODES:,}): use structure=graph.")
    return branching, nodes


class GDiceProcedure(SearchProcedure):
    """The search loop (module docstring) on the runtime's context."""

    @classmethod
    def check(cls, exp) -> None:
        cfg = exp.algo
        nodes = tree_shape(exp)[1] if cfg.structure == "tree" else cfg.nodes
        if exp.top.seeds > 1 and not ENVS[exp.env.name].batches_runs and not (
                isinstance(exp.env, ExplicitConfig) and cfg.evaluator != "mc"):
            raise ConfigError(f"env={exp.info.name} cannot hold several runs' episodes in one batch "
                              f"(seeds={exp.top.seeds}); run the seeds as separate jobs (-m seed=...).")
        if cfg.centralized and len(set(exp.info.n_actions)) > 1:
            raise ConfigError(f"algo.centralized shares one distribution among agents with the same actions, but the "
                              f"agents of env={exp.info.name} have {list(exp.info.n_actions)} actions.")
        if cfg.evaluator == "exact":
            if not isinstance(exp.env, ExplicitConfig):
                raise ConfigError(f"algo.evaluator=exact needs an explicit model (env=dectiger, recycling or dpomdp); "
                                  f"env={exp.info.name} has none: use algo.evaluator=mc.")
            size = exp.env.model().n_states * (nodes * (exp.info.obs_cardinality if cfg.controller == "mealy"
                                                       else 1)) ** exp.info.n_agents
            if size > EXACT_STATES:
                raise ConfigError(f"algo.evaluator=exact: {nodes}-node {cfg.controller} controllers on "
                                  f"env={exp.info.name} make a product space of {size:,} states (the cap is "
                                  f"{EXACT_STATES:,}): use algo.evaluator=mc.")

    def __init__(self, exp, ctx):
        super().__init__(exp, ctx, COLUMNS)
        cfg, info = self.cfg, self.info
        self.model = exp.env.model() if isinstance(exp.env, ExplicitConfig) else None
        branching, nodes = tree_shape(exp) if cfg.structure == "tree" else (0, cfg.nodes)
        self.space = ControllerSpace(info.n_actions, info.obs_cardinality, nodes, cfg.controller == "mealy")
        S = len(self.seeds)
        if cfg.structure == "tree":
            self.dist = FSCDistribution.tree(self.space, branching, S, cfg.centralized, self.device)
        else:
            self.dist = FSCDistribution.uniform(self.space, S, cfg.centralized, self.device)
        self.best_policy = self.dist.sample(1, [torch.Generator(device=self.device).manual_seed(0)] * S)
        self.exact = self.model is not None and cfg.evaluator != "mc" and self._fits_exact()
        self.rollouts = None if self.exact else RolloutEvaluator(exp.env, cfg.samples, cfg.rollouts, self.seeds,
                                                                 info.gamma, self.device)

    def _fits_exact(self) -> bool:
        states = self.model.n_states * (self.space.nodes * self.space.columns) ** self.space.n_agents
        return states <= EXACT_STATES

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        return {"dist": self.dist.state_dict(), "worst": self.worst, "best": self.best,
                "best_act": self.best_policy.act, "best_next": self.best_policy.next, "history": self.history,
                "generators": [g.get_state() for g in self.generators], "iteration": self.iteration,
                "evaluations": self.evaluations}

    def load(self, state: dict) -> None:
        self.dist.load_state_dict(state["dist"])
        self.worst, self.best, self.history = state["worst"], state["best"], state["history"]
        self.best_policy = FSCBatch(state["best_act"], state["best_next"], self.space)
        for g, s in zip(self.generators, state["generators"], strict=True):
            g.set_state(s)
        self.iteration, self.evaluations = int(state["iteration"]), int(state["evaluations"])

    # ------------------------------------------------------------------ one iteration
    def values(self, fsc: FSCBatch, salt: int) -> torch.Tensor:
        """[S, K] the value of every sampled joint controller."""
        if self.exact:
            return exact_value(self.model, fsc).view(fsc.act.shape[0], -1)
        return self.rollouts(fsc, salt)[0]

    def step(self) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        self.iteration += 1
        k = self.iteration
        samples = self.dist.sample(cfg.samples, self.generators)
        values = self.values(samples, salt=k)
        self.evaluations += cfg.samples
        order, is_elite = select_elites(values, self.worst, cfg.elites)
        elites = FSCBatch(samples.act.gather(1, _expand(order, samples.act)),
                          samples.next.gather(1, _expand(order, samples.next)), self.space)
        elite_values = values.gather(1, order)
        alpha = alphas(cfg, k)
        if alpha > 0:
            self.dist = self.dist.smoothed(self.dist.frequencies(elites, is_elite), alpha)
        has = is_elite.any(1)
        lowest = torch.where(is_elite, elite_values, torch.full_like(elite_values, math.inf)).min(1).values
        self.worst = torch.where(has, lowest, self.worst)
        self.dist = self.dist.noised(noise_level(cfg, k), self.generators)
        top, where = values.max(1)
        better = top > self.best
        self.best = torch.where(better, top, self.best)
        new_best = samples.select((torch.arange(len(self.seeds), device=self.device), where))
        mask = better.view(-1, 1, 1, 1, 1)
        self.best_policy = FSCBatch(torch.where(mask, new_best.act.unsqueeze(1), self.best_policy.act),
                                    torch.where(mask, new_best.next.unsqueeze(1), self.best_policy.next), self.space)
        elite_mean = torch.where(is_elite, elite_values, torch.zeros_like(elite_values)).sum(1) / \
            is_elite.sum(1).clamp(min=1)
        self.history = torch.cat([self.history, torch.where(has, elite_mean, math.nan).unsqueeze(1)], 1)
        self.history = self.history[:, -(cfg.inject_patience + 1):]
        injected = torch.zeros(len(self.seeds), dtype=torch.bool, device=self.device)
        if cfg.inject == "maxent":
            injected = converged(self.history, cfg.inject_patience, cfg.inject_tol)
            if injected.any():
                self.dist = self.dist.injected(cfg.inject_rate, injected, cfg.inject_threshold)
                self.worst = torch.where(injected, -math.inf, self.worst)
        return {"iteration_best": top, "sample_mean": values.mean(1),
                "elite_mean": torch.where(has, elite_mean, math.nan), "worst_elite": self.worst,
                "entropy": self.dist.mean_entropy(), "injected": injected.double(),
                "alpha": torch.full_like(top, alpha)}

    # ------------------------------------------------------------------ the run
    def postfix(self, stats: dict[str, torch.Tensor]) -> dict[str, str]:
        return {**super().postfix(stats), "entropy": f"{float(stats['entropy'].mean()):.2f}"}

    def close(self) -> None:
        if self.rollouts is not None:
            self.rollouts.close()

    def final_values(self) -> tuple[torch.Tensor, torch.Tensor, str]:
        """The returned controllers' values [S] and standard errors, re-evaluated (exactly where possible)."""
        if self.model is not None and self._fits_exact():
            value = exact_value(self.model, self.best_policy)
            return value, torch.zeros_like(value), "exact"
        final = RolloutEvaluator(self.exp.env, 1, self.cfg.final_rollouts, self.seeds, self.info.gamma, self.device)
        try:
            mean, se = final(self.best_policy, salt=10**6 - 1)  # episodes no iteration drew
        finally:
            final.close()
        return mean[:, 0], se[:, 0], f"{self.cfg.final_rollouts} rollouts"

    def finish(self) -> Outcome:
        value, se, how = self.final_values()

        def per_run(s: int, rows: list[dict]) -> tuple[dict, dict]:
            best = [r["iteration_best"] for r in rows]
            return ({"final_best": curve_final(best), "auc_best": curve_auc(best),
                     "policy_space_log10": self.space.policy_count_log10()},
                    {"act": self.best_policy.act[s, 0], "next": self.best_policy.next[s, 0],
                     "controller": self.cfg.controller, "nodes": self.space.nodes})

        return self.conclude(value, se, how, per_run, {"iteration_best": "value of the iteration's best sample",
                                                       "sample_mean": "mean value of the samples",
                                                       "entropy": "mean normalized entropy"}, "evaluations")


def _expand(order: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    return order.view(*order.shape, *([1] * (table.dim() - 2))).expand(*order.shape, *table.shape[2:])


class GDice(Algorithm):
    """``algo=gdice``: the schema, capability flags and checks; :class:`GDiceProcedure` runs it."""

    name = "gdice"
    Config = GDiceConfig
    needs_discrete_observations = True
    procedure = GDiceProcedure
    smoke: ClassVar[dict] = {"iterations": 3, "samples": 8, "elites": 2, "rollouts": 20, "final_rollouts": 20_000}

    @classmethod
    def runs_of(cls, config: GDiceConfig, seed: int, seeds: int) -> list[BatchedRun]:
        """``seeds`` runs from ``seed``, searched together (seed-batched)."""
        return seed_runs(config, seed, seeds)

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        if info.obs_cardinality is None:
            raise ConfigError(f"algo={cls.name} samples controllers over observation indices and needs discrete "
                              f"observations, but env={info.name} has continuous {info.obs_dim}-dimensional ones: "
                              f"grid them with env.discretize=d where the domain offers it, or search controllers "
                              f"over them with algo=epscko.")
        super().check_env(info)


class MCSearch(GDice):
    """``algo=mc_search``: sampling from the uniform distributions every iteration, keeping the best."""

    name = "mc_search"
    Config = MCSearchConfig
