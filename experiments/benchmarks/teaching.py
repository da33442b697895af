"""The cost of advising: a training step of every teaching baseline against no teaching."""

from __future__ import annotations

import torch

from algorithms.teaching.baselines import TEACHING_ALGORITHMS
from envs import make_env
from experiments.benchmarks.timing import Timing, print_table
from runtime.config import validate


def bench_advising(args) -> list[dict]:
    """Training steps/s (act with advising, env step, learners' update) of each teaching algorithm on Hallway with B
    sessions and an unlimited budget, and its cost over no_teaching."""
    timing, rows = Timing.of(args), []
    for batch in args.batches:
        base = None
        for cls in TEACHING_ALGORITHMS:
            cfg = validate({"env": {"name": "hallway"}, "algo": {"name": cls.name, "sessions": batch, "budget": None},
                            "budget": {"eval_episodes": batch}, "logger": {"name": "csv"}})
            algo = cls(cfg.algo, cfg.info, torch.device(args.device), 0)
            env = make_env(cfg.env, num_envs=batch, device=args.device, seed=0)
            state = {"td": env.reset()}

            def step(algo=algo, env=env, state=state):
                out, state["td"] = env.step_and_maybe_reset(algo.act(state["td"], explore=True))
                algo.learn(out)

            rate = batch * timing.rate(step, 20)
            base = base or rate
            rows.append({"algo": cls.name, "B": batch, "steps_per_s": rate, "cost_vs_no_teaching": base / rate})
    print_table(rows, list(rows[0]))
    return rows
