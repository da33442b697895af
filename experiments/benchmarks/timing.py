"""What every benchmark shares: timing a step function, random play through a batched environment, the printed table."""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass

import torch

from envs import make_env
from envs.base import GROUP


@dataclass(frozen=True)
class Timing:
    """How long to time: ``repeats`` timings of at least ``seconds`` and of at least ``min_calls`` calls each (None:
    each benchmark's own floor, 2–200 calls); the median is reported."""

    repeats: int = 3
    seconds: float = 0.5
    min_calls: int | None = None

    @classmethod
    def of(cls, args) -> Timing:
        return cls(args.repeats, args.seconds, args.min_calls)

    def rate(self, step, min_calls: int) -> float:
        """Median calls/s of ``step()`` after 3 warm-up calls; ``min_calls`` is the benchmark's floor."""
        for _ in range(3):
            step()
        floor = min_calls if self.min_calls is None else self.min_calls
        rates = []
        for _ in range(self.repeats):
            n, start = 0, time.perf_counter()
            while n < floor or time.perf_counter() - start < self.seconds:
                step()
                n += 1
            rates.append(n / (time.perf_counter() - start))
        return statistics.median(rates)


def batched_rate(name: str, batch: int, device: str, timing: Timing) -> float:
    """Env-steps/s of a native batched domain through ``step_and_maybe_reset`` with pre-drawn random actions."""
    env = make_env({"name": name}, num_envs=batch, device=device, seed=0)
    n_actions = torch.tensor(env.info.n_actions, device=device)
    pool = (torch.rand(64, batch, env.n_agents, device=device) * n_actions).long()
    state = {"td": env.reset(), "i": 0}

    def step():
        td = state["td"]
        td.set((GROUP, "action"), pool[state["i"] % 64])
        state["i"] += 1
        _, state["td"] = env.step_and_maybe_reset(td)
        if device != "cpu":
            torch.cuda.synchronize()

    return batch * timing.rate(step, 20)


def pettingzoo_rate(env, timing: Timing) -> float:
    """Steps/s of the one-episode-at-a-time PettingZoo loop (reset included when an episode ends)."""
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(i)
    env.reset(seed=0)

    def step():
        if not env.agents:
            env.reset()
        env.step({a: env.action_space(a).sample() for a in env.agents})

    return timing.rate(step, 200)


def random_play_rate(env, timing: Timing) -> float:
    """Env-steps/s of a batched env under uniformly random actions (auto-reset included); closes the env."""
    n_actions = torch.tensor(env.info.n_actions)
    state = {"td": env.reset()}

    def step():
        td = state["td"]
        td.set((GROUP, "action"), (torch.rand(td.batch_size[0], len(n_actions)) * n_actions).long())
        _, state["td"] = env.step_and_maybe_reset(td)

    rate = env.batch_size[0] * timing.rate(step, 50)
    env.close()
    return rate


def print_table(rows: list[dict], keys: list[str]) -> None:
    """A right-aligned ``|`` table: floats ≥ 100 with thousands separators, smaller ones with two decimals."""
    def cell(v):
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)
        if isinstance(v, float):
            return f"{v:,.0f}" if abs(v) >= 100 else f"{v:.2f}"
        return str(v)

    widths = [max(len(k), *(len(cell(r[k])) for r in rows)) for k in keys]
    print(" | ".join(k.rjust(w) for k, w in zip(keys, widths, strict=True)))
    print("-|-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join(cell(r[k]).rjust(w) for k, w in zip(keys, widths, strict=True)))
