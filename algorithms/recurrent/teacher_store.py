"""Teacher stores: a specialist's experience as ⟨o_t, Q(h_t, ·)⟩ traces for distillation (docs/SPEC.md §3.3).

A trained recurrent Q-learner (Dec-HDRQN or Dec-DRQN, one run or a seed-batched job) plays ``episodes`` fresh
episodes of its own task with an ε-greedy policy (``store_epsilon``, 0.1 by default: the learner's final training
exploration, so the store resembles the end of its CERT buffer and also covers states just off the greedy path),
and records per episode and agent every observation and the Q-vector its network gives after reading it — the
Q-values of the whole observation history, from the zero state at the episode's start. One file per run,
``teacher_store.pt``: ``obs`` [E, H, n, d], ``q`` [E, H, n, |A|], ``length`` [E], the task's env config, the team's
shape and the recorded episodes' mean return and success.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from algorithms.exploration import epsilon_greedy
from algorithms.recurrent.stacked_q import StackedRecurrentQ
from envs import make_env
from envs.base import GROUP

STORE = "teacher_store.pt"
STORE_SEED_OFFSET = 3_000_017
"""Recorded episodes are seeded apart from the run's training and evaluation episodes."""


@torch.no_grad()
def record_stores(core: StackedRecurrentQ, env_config, episodes: int, epsilon: float,
                  seeds: list[int]) -> list[dict[str, Any]]:
    """One store per run of ``core`` (its ``q_values``), each of ``episodes`` episodes of ``env_config``."""
    K = len(seeds)
    env_seeds = [s + STORE_SEED_OFFSET for s in seeds]
    env = make_env(env_config, num_envs=K * episodes, device=core.device,
                   seed=env_seeds if K > 1 else env_seeds[0])
    try:
        info, H, M = env.info, env.horizon, K * episodes
        obs = torch.zeros(M, H, info.n_agents, info.obs_dim, device=core.device)
        q = torch.zeros(M, H, info.n_agents, info.max_actions, device=core.device)
        length = torch.zeros(M, dtype=torch.long, device=core.device)
        ret = torch.zeros(M, device=core.device)
        success = torch.zeros(M, dtype=torch.bool, device=core.device)
        running = torch.ones(M, dtype=torch.bool, device=core.device)
        valid = core.valid
        gens = [torch.Generator(device=core.device).manual_seed(s + STORE_SEED_OFFSET) for s in seeds]
        td = env.reset()
        for t in range(H):
            values = core.q_values(td)  # [K, episodes, n, A]
            keep = running.view(-1, 1, 1)
            obs[:, t] = td.get((GROUP, "observation")) * keep
            q[:, t] = values.reshape(M, *values.shape[2:]) * keep
            td.set((GROUP, "action"), torch.cat([epsilon_greedy(values[k], valid, epsilon, gens[k])
                                                 for k in range(K)]))
            out, td = env.step_and_maybe_reset(td)
            nxt = out.get("next")
            ret += nxt.get((GROUP, "reward"))[:, 0, 0] * running
            success |= nxt.get("success").view(-1) & running
            length += running.long()
            running &= ~nxt.get("done").view(-1)
            if not running.any():
                break
    finally:
        env.close()
    config = dataclasses.asdict(env_config)
    stores = []
    for k in range(K):
        block = slice(k * episodes, (k + 1) * episodes)
        stores.append({
            "obs": obs[block].cpu(), "q": q[block].cpu(), "length": length[block].cpu(), "env": config,
            "n_agents": info.n_agents, "n_actions": list(info.n_actions), "obs_dim": info.obs_dim,
            "epsilon": float(epsilon), "seed": int(seeds[k]),
            "return": float(ret[block].mean()), "success": float(success[block].float().mean()),
        })
    return stores


def load_store(path: Path) -> dict[str, Any]:
    return torch.load(Path(path), weights_only=True)
