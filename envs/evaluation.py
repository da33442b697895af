"""Greedy evaluation over M batched episodes and the per-episode metrics of docs/SPEC.md §3.6.

Every evaluation re-seeds its environment with the same seed, so all evaluations of a run (and of every run with the
same seed) face the same episodes: learning curves compare policies on common random numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from envs.base import GROUP, BatchedDecPOMDP
from envs.capabilities import StratifiesEvaluation, TracksTargets


@dataclass
class EpisodeStats:
    """Per-episode results of one evaluation, each a tensor [M]."""

    ret: torch.Tensor
    discounted_return: torch.Tensor
    success: torch.Tensor
    length: torch.Tensor
    covered: torch.Tensor | None = None
    """[M, n] target each agent stood on when its episode succeeded (−1: none, or no success); multi-target only."""
    n_targets: int = 0
    info: dict[str, torch.Tensor] | None = None
    """Per-episode totals [M] of the environment's ``step_info`` entries: flags count once (any step), values sum."""
    task: torch.Tensor | None = None
    """[M] the task each episode played (a task family, ``env=multitask``), indexing ``task_labels``."""
    task_labels: tuple[str, ...] = ()

    def split(self, parts: int) -> list[EpisodeStats]:
        """The statistics of ``parts`` equal consecutive blocks of the episodes (one per seed-batched session)."""
        def block(x, k):
            return None if x is None else x.view(parts, -1, *x.shape[1:])[k]

        return [EpisodeStats(block(self.ret, k), block(self.discounted_return, k), block(self.success, k),
                             block(self.length, k), block(self.covered, k), self.n_targets,
                             {key: block(v, k) for key, v in (self.info or {}).items()}, block(self.task, k),
                             self.task_labels) for k in range(parts)]

    def means(self) -> dict[str, float]:
        out = {
            "eval_return": float(self.ret.mean()),
            "eval_discounted_return": float(self.discounted_return.mean()),
            "eval_success": float(self.success.float().mean()),
            "eval_length": float(self.length.float().mean()),
        }
        if self.covered is not None:
            out["eval_specialization"] = specialization_index(self.covered[self.success], self.n_targets)
        for key, total in (self.info or {}).items():  # flags: fraction of episodes; values: mean per step
            out[f"eval_{key}"] = float(total.float().mean() if total.dtype == torch.bool
                                       else total.sum() / self.length.sum().clamp(min=1))
        for k, label in enumerate(self.task_labels):  # a task family: each task's own episodes
            mine = self.task == k
            out[f"eval_return[{label}]"] = float(self.ret[mine].mean()) if mine.any() else math.nan
            out[f"eval_discounted_return[{label}]"] = (float(self.discounted_return[mine].mean()) if mine.any()
                                                       else math.nan)
            out[f"eval_success[{label}]"] = float(self.success[mine].float().mean()) if mine.any() else math.nan
        return out


def specialization_index(covered: torch.Tensor, n_targets: int) -> float:
    """How consistently each agent covers the same target, over successful episodes (docs/SPEC.md claim C4).

    ``covered`` [E, n]: the target index each agent stood on at the capture. Only captures where the agents split
    the targets (each on a different one) count: where targets share a cell, which one an agent "took" is undefined.
    For agent i with target frequencies p_ij over those captures the index is (max_j p_ij − 1/k) / (1 − 1/k): 1 when
    agent i always takes the same target, 0 when it spreads evenly over the k targets; averaged over agents. NaN
    without such captures. This project's definition.
    """
    if covered.shape[0] and covered.shape[1] > 1:
        ordered = covered.sort(-1).values
        split = (ordered[:, 1:] != ordered[:, :-1]).all(-1) & (covered >= 0).all(-1)
        covered = covered[split]
    if covered.shape[0] == 0 or n_targets < 2:
        return math.nan
    valid = covered >= 0
    counts = torch.zeros(covered.shape[1], n_targets)
    counts.scatter_add_(1, covered.clamp(min=0).T.cpu(), valid.T.float().cpu())
    p = counts / counts.sum(1, keepdim=True).clamp(min=1)
    chance = 1.0 / n_targets
    return float(((p.max(1).values - chance) / (1 - chance)).mean())


@torch.no_grad()
def evaluate(policy: Callable, env, gamma: float, seed: int | list[int], on_step: Callable | None = None) -> EpisodeStats:
    """Run the first episode of every batch slot of ``env`` to its end with ``policy(td) -> td`` (greedy).

    ``on_step(env, t, running)``, if given, sees the environment before each step t and once after the last, with
    the mask [M] of the episodes still running (replays for loggers).
    Episodes are cut at ``env.horizon`` steps (environments truncate there themselves). The discounted return is
    Σγᵗrₜ, or, where the domain's decision epochs last several time steps (``env.discount_steps``), Σ γ^(steps
    before epoch k)·r_k. A task family
    (``env.stratify``) plays each of its tasks on an equal share of the M episodes and reports each task's metrics.
    """
    M = env.batch_size[0]
    dev = env.device
    _seed(env, seed)
    stratified = isinstance(env, StratifiesEvaluation)
    if stratified:
        env.stratify()
    td = env.reset()
    task = env.task.clone() if stratified else None
    ret = torch.zeros(M, device=dev)
    disc = torch.zeros(M, device=dev)
    success = torch.zeros(M, dtype=torch.bool, device=dev)
    length = torch.zeros(M, dtype=torch.long, device=dev)
    running = torch.ones(M, dtype=torch.bool, device=dev)
    native = isinstance(env, BatchedDecPOMDP)  # TorchRL's own environments declare none of these
    tracks_targets = "eval_specialization" in eval_metric_keys(env)
    covered = torch.full((M, env.n_agents), -1, dtype=torch.long, device=dev) if tracks_targets else None
    info = {key: torch.zeros(M, dtype=dtype, device=dev) for key, dtype in (env.step_info if native else {}).items()}
    epoch_steps = env.discount_steps if native else None
    discount = torch.ones(M, dtype=torch.float64, device=dev)  # a Dec-POSMDP's γ^(primitive steps elapsed)
    t = 0
    while bool(running.any()) and t < env.horizon:
        if on_step is not None:
            on_step(env, t, running)
        td = policy(td)
        out, td = env.step_and_maybe_reset(td)
        nxt = out.get("next")
        reward = nxt.get((GROUP, "reward"))[:, 0, 0]
        ret += reward * running
        disc += reward * running * (discount if epoch_steps else gamma**t)
        if epoch_steps:
            discount *= gamma ** nxt.get(epoch_steps).view(M).double()
        if "success" in nxt.keys():
            succeeded = nxt.get("success").view(M) & running
            success |= succeeded
            if covered is not None:
                covered = torch.where(succeeded.unsqueeze(-1), env.covered_targets(), covered)
        for key, total in info.items():
            value = nxt.get(key).view(M)
            if total.dtype == torch.bool:
                total |= value & running
            else:
                total += value * running
        length += running.long()
        running &= ~nxt.get("done").view(M)
        t += 1
    if on_step is not None:
        on_step(env, t, running)
    return EpisodeStats(ret, disc, success, length, covered, env.k if isinstance(env, TracksTargets) else 0, info,
                        task, tuple(env.task_labels) if stratified else ())


@torch.no_grad()
def discounted_returns(act: Callable, env, gamma: float, seed: int | list[int], continuous: bool = False
                       ) -> torch.Tensor:
    """The discounted return [M] of the first episode of every slot of a ``BatchedDecPOMDP``, as :func:`evaluate`
    computes it, for a policy ``act(obs_index [M, n], is_init [M], decide [M, n]) -> actions [M, n]`` that reads
    only the discrete observations (a finite-state controller; ``decide``: which agents' macro-actions just ended,
    all of them but in an ``asynchronous`` domain): the environment's dynamics without the step's TensorDicts or
    auto-resets (``BatchedDecPOMDP.advance``), the fast path of batched policy search. ``continuous``: the policy
    reads the observations [M, n, obs_dim] instead (a controller over continuous observations)."""
    M = env.batch_size[0]
    dev = env.device
    _seed(env, seed)
    td = env.reset()
    index, is_init = td.get((GROUP, "observation" if continuous else "observation_index")), td.get("is_init").view(M)
    disc = torch.zeros(M, dtype=torch.float64, device=dev)
    discount = torch.ones(M, dtype=torch.float64, device=dev)
    running = torch.ones(M, dtype=torch.bool, device=dev)
    epoch_steps = env.discount_steps
    for t in range(env.horizon):
        reward, terminated, truncated, _ = env.advance(act(index, is_init, env.decisions()))
        disc += reward * running * (discount if epoch_steps else gamma**t)
        if epoch_steps:
            discount *= gamma ** env.step_values(False)[epoch_steps].double()
        running &= ~(terminated | truncated)
        if t + 1 < env.horizon and not bool(running.any()):
            break
        index, is_init = env.observation() if continuous else env.observation_index(), torch.zeros_like(is_init)
    return disc


def _seed(env, seed: int | list[int]) -> None:
    """Seed the evaluation episodes: one seed, or one per seed's block of a seed-batched environment."""
    if isinstance(seed, list):
        env.reseed(seed)
    else:
        env.set_seed(seed)


def eval_metric_keys(env) -> tuple[str, ...]:
    """The evaluation columns a domain adds (none for TorchRL's own environments)."""
    return tuple(env.eval_metric_keys) if isinstance(env, BatchedDecPOMDP) else ()
