"""Finite-state controller evaluation and G-DICE (docs/SPEC.md §3.7-3.8)."""

from __future__ import annotations

import torch

from algorithms.fsc.controllers import ControllerSpace, FSCDistribution, FSCPolicy
from algorithms.fsc.evaluation import RolloutEvaluator, exact_value
from envs import env_info, make_env
from envs.evaluation import discounted_returns
from envs.explicit import DecTigerConfig, RecyclingConfig
from experiments.benchmarks.timing import Timing, print_table

EXACT_CASES = (("dectiger h=3, 7-node tree", DecTigerConfig(horizon=3), 7, False),
               ("dectiger h=4, 3-node Mealy", DecTigerConfig(horizon=4), 3, True),
               ("recycling γ=0.9, 3-node Moore", RecyclingConfig(), 3, False))
ROLLOUT_CASES = ("dectiger", "namo")


def bench_fsc(args) -> list[dict]:
    """One table: exact evaluations/s of batches of ``size`` controllers; Monte Carlo joint steps/s (every slot until
    the batch's last episode ends) at batch ``size``; G-DICE iterations on NAMO (50 controllers × 1,000 rollouts) of
    ``size`` seed-batched runs at once. ``seconds``: the wall-clock of one call."""
    timing, rows = Timing.of(args), []
    for label, cfg, nodes, mealy in EXACT_CASES:
        info, model = env_info(cfg), cfg.model()
        space = ControllerSpace(info.n_actions, info.obs_cardinality, nodes, mealy)
        fsc = FSCDistribution.uniform(space, 1).sample(args.controllers, [torch.Generator().manual_seed(0)])
        rate = timing.rate(lambda fsc=fsc, model=model: exact_value(model, fsc), 2)
        rows.append({"what": "exact value", "case": label, "size": args.controllers,
                     "per_s": rate * args.controllers, "unit": "controllers", "seconds": 1 / rate})
    for name in ROLLOUT_CASES:
        cfg = {"name": name, "horizon": 25}
        info = env_info(cfg)
        space = ControllerSpace(info.n_actions, info.obs_cardinality, 5, True)
        for batch in args.batches:
            K = max(1, batch // 1000)
            env = make_env(cfg, num_envs=batch, device=args.device, seed=0)
            fsc = FSCDistribution.uniform(space, 1, device=env.device).sample(
                K, [torch.Generator(env.device).manual_seed(0)])
            policy_of = (torch.arange(batch, device=env.device) * K // batch)
            steps = {}

            def rollout(env=env, fsc=fsc, policy_of=policy_of, gamma=info.gamma, steps=steps):
                discounted_returns(FSCPolicy(fsc, policy_of).act, env, gamma, 0)
                if env.device.type == "cuda":
                    torch.cuda.synchronize()
                steps["n"] = int(env.t[0]) * env.batch_size[0]

            rate = timing.rate(rollout, 2)
            rows.append({"what": "Monte Carlo", "case": f"{name}, 5-node Mealy, h=25", "size": batch,
                         "per_s": rate * steps["n"], "unit": "joint steps", "seconds": 1 / rate})
    space = ControllerSpace((4, 4), 7, 5, True)
    for runs in args.runs:
        evaluator = RolloutEvaluator({"name": "namo"}, 50, 1000, list(range(runs)), 1.0, args.device)
        generators = [torch.Generator(evaluator.env.device).manual_seed(s) for s in range(runs)]
        fsc = FSCDistribution.uniform(space, runs, device=evaluator.env.device).sample(50, generators)
        rate = timing.rate(lambda evaluator=evaluator, fsc=fsc: evaluator(fsc, 1), 2)
        rows.append({"what": "G-DICE iteration", "case": "namo, 50 × 1,000 rollouts, 5-node Mealy", "size": runs,
                     "per_s": rate * runs, "unit": "run-iterations", "seconds": 1 / rate})
    print_table(rows, ["what", "case", "size", "per_s", "unit", "seconds"])
    return rows
