"""Greedy evaluation over M batched episodes and the per-episode metrics of SPEC.md §3.6.

Every evaluation re-seeds its environment with the same seed, so all evaluations of a run (and of every run with the
same seed) face the same episodes: learning curves compare policies on common random numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from envs.base import GROUP


@dataclass
class EpisodeStats:
    """Per-episode results of one evaluation, each a tensor [M]."""

    ret: torch.Tensor
    discounted_return: torch.Tensor
    success: torch.Tensor
    length: torch.Tensor

    def means(self) -> dict[str, float]:
        return {
            "eval_return": float(self.ret.mean()),
            "eval_discounted_return": float(self.discounted_return.mean()),
            "eval_success": float(self.success.float().mean()),
            "eval_length": float(self.length.float().mean()),
        }


@torch.no_grad()
def evaluate(policy: Callable, env, gamma: float, seed: int, on_step: Callable | None = None) -> EpisodeStats:
    """Run the first episode of every batch slot of ``env`` to its end with ``policy(td) -> td`` (greedy).

    ``on_step(env, t)``, if given, sees the environment before each step t (replays for loggers).
    Episodes are cut at ``env.horizon`` steps (environments truncate there themselves).
    """
    M = env.batch_size[0]
    dev = env.device
    env.set_seed(seed)
    td = env.reset()
    ret = torch.zeros(M, device=dev)
    disc = torch.zeros(M, device=dev)
    success = torch.zeros(M, dtype=torch.bool, device=dev)
    length = torch.zeros(M, dtype=torch.long, device=dev)
    running = torch.ones(M, dtype=torch.bool, device=dev)
    t = 0
    while bool(running.any()) and t < env.horizon:
        if on_step is not None:
            on_step(env, t)
        td = policy(td)
        out, td = env.step_and_maybe_reset(td)
        nxt = out.get("next")
        reward = nxt.get((GROUP, "reward"))[:, 0, 0]
        ret += reward * running
        disc += reward * running * gamma**t
        if "success" in nxt.keys():
            success |= nxt.get("success").view(M) & running
        length += running.long()
        running &= ~nxt.get("done").view(M)
        t += 1
    return EpisodeStats(ret, disc, success, length)
