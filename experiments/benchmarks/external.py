"""External PettingZoo environments through ``env=pettingzoo``: the adapters' overhead over the raw loop, and what
simulator copies on Ray actors buy."""

from __future__ import annotations

import time

from dectl.loading import load_object
from envs import make_env, pettingzoo_env
from experiments.benchmarks.timing import Timing, pettingzoo_rate, print_table, random_play_rate

EXTERNAL = {  # label -> (factory, kwargs)
    "mpe2 simple_spread": ("mpe2.simple_spread_v4:parallel_env", {"continuous_actions": False}),
    "dectl hallway view": ("envs:pettingzoo_env", {"name": "hallway"}),
    "dectl mast view": ("envs:pettingzoo_env", {"name": "mast"}),
}


def bench_external(args) -> list[dict]:
    """Raw PettingZoo loop vs the same env through env=pettingzoo, with DecTL's thin adapter and with TorchRL's
    ``SerialEnv(PettingZooWrapper)`` (``env.adapter=torchrl``), at 1 and 8 copies."""
    timing, rows = Timing.of(args), []
    for label, (factory, kwargs) in EXTERNAL.items():
        try:
            raw_env = load_object(factory, "factory")(**kwargs)
        except Exception as err:  # noqa: BLE001 - an optional package missing: skip its row
            print(f"skipping {label}: {err}")
            continue
        raw = pettingzoo_rate(raw_env, timing)
        for adapter, batch in (("dectl", 1), ("dectl", 8), ("torchrl", 1), ("torchrl", 8)):
            env = make_env({"name": "pettingzoo", "factory": factory, "kwargs": kwargs, "adapter": adapter},
                           num_envs=batch, seed=0)
            wrapped = random_play_rate(env, timing)
            rows.append({"env": label, "adapter": adapter, "batch": batch, "raw_steps_per_s": raw,
                         "wrapped_steps_per_s": wrapped, "overhead": raw / wrapped})
    print_table(rows, ["env", "adapter", "batch", "raw_steps_per_s", "wrapped_steps_per_s", "overhead"])
    return rows


def slowed_view(ms: float = 5.0, **kwargs):
    """A DecTL domain's PettingZoo view that also burns ``ms`` of CPU per step: a stand-in for a slow simulator."""
    view = pettingzoo_env(**kwargs)
    step = view.step

    def busy_step(actions):
        end = time.perf_counter() + ms / 1000
        while time.perf_counter() < end:
            pass
        return step(actions)

    view.step = busy_step
    return view


SLOWED_VIEW = f"{slowed_view.__module__}:{slowed_view.__qualname__}"
"""``slowed_view``'s import path, for ``env.factory``: a Ray actor imports it from the project root."""


WORKER_CASES = {**EXTERNAL, "dectl mast view + 5 ms CPU per step": (SLOWED_VIEW, {"ms": 5.0, "name": "mast"})}


def bench_workers(args) -> list[dict]:
    """env=pettingzoo env-steps/s with the copies in this process (workers=0) or on ``--workers`` Ray actors (a local
    Ray instance), at batch 16: what simulator workers buy on this machine once the Ray round trip is paid; speedup
    against the first worker count."""
    timing, rows = Timing.of(args), []
    for label, (factory, kwargs) in WORKER_CASES.items():
        if args.envs and label not in args.envs:
            continue
        base = None
        for workers in args.workers:
            try:
                env = make_env({"name": "pettingzoo", "factory": factory, "kwargs": kwargs, "num_workers": workers},
                               num_envs=16, seed=0)
            except Exception as err:  # noqa: BLE001 - an optional package missing: skip its row
                print(f"skipping {label} with {workers} workers: {err}")
                break
            rate = random_play_rate(env, timing)
            base = base or rate
            rows.append({"env": label, "batch": 16, "workers": workers, "steps_per_s": rate,
                         "speedup": rate / base})
    print_table(rows, ["env", "batch", "workers", "steps_per_s", "speedup"])
    return rows
