"""Finite-state controller evaluation, G-DICE and EPSCKO (docs/SPEC.md §3.7-3.10)."""

from __future__ import annotations

import torch

from algorithms.fsc.controllers import ControllerSpace, FSCDistribution, FSCPolicy
from algorithms.fsc.evaluation import RolloutEvaluator, exact_value
from algorithms.fsc.skfsa import SKFSA, SKFSAPolicy, fit_klr, rbf
from envs import env_config, env_info, make_env
from envs.evaluation import discounted_returns
from envs.explicit import DecTigerConfig, RecyclingConfig
from envs.relief_physics import flight_library
from experiments.benchmarks.timing import Timing, print_table

EXACT_CASES = (("dectiger h=3, 7-node tree", DecTigerConfig(horizon=3), 7, False),
               ("dectiger h=4, 3-node Mealy", DecTigerConfig(horizon=4), 3, True),
               ("recycling γ=0.9, 3-node Moore", RecyclingConfig(), 3, False))
ROLLOUT_CASES = ({"name": "dectiger", "horizon": 25}, {"name": "namo", "horizon": 25},
                 {"name": "nuclear", "horizon": 25, "discretize": 4}, {"name": "relief"},
                 {"name": "relief", "perception": "filtered"}, {"name": "relief", "physics": "quadrotor"})
"""Monte Carlo cases; the relief mission (h = 60) with its likelihood-table surveys, with the HBNI pipeline in the
loop (as deployed) and with its physical layer's recorded flights."""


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
    for cfg in ROLLOUT_CASES:
        name = cfg["name"] + (f" d={cfg['discretize']}" if "discretize" in cfg else "") + \
            (f" {cfg['perception']}" if "perception" in cfg else "") + (" physics" if "physics" in cfg else "")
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
            rows.append({"what": "Monte Carlo", "case": f"{name}, 5-node Mealy, h={info.horizon}", "size": batch,
                         "per_s": rate * steps["n"], "unit": "joint steps", "seconds": 1 / rate})
    relief = env_config({"name": "relief", "physics": "quadrotor"})
    flights = 6 * relief.physics_flights
    seconds = min(flight_library.__wrapped__(3, relief.physics_spacing, relief.physics_wind, relief.physics_flights,
                                             relief.physics_seconds_per_step, relief.physics_timeout, s)[2]
                  for s in range(3))
    rows.append({"what": "physics flights", "case": f"relief's library, 6 pairs × {relief.physics_flights} flights, "
                 f"wind {relief.physics_wind} N", "size": flights, "per_s": flights / seconds, "unit": "flights",
                 "seconds": seconds})
    space = ControllerSpace((4, 4), 7, 5, True)
    for runs in args.runs:
        evaluator = RolloutEvaluator({"name": "namo"}, 50, 1000, list(range(runs)), 1.0, args.device)
        generators = [torch.Generator(evaluator.env.device).manual_seed(s) for s in range(runs)]
        fsc = FSCDistribution.uniform(space, runs, device=evaluator.env.device).sample(50, generators)
        rate = timing.rate(lambda evaluator=evaluator, fsc=fsc: evaluator(fsc, 1), 2)
        rows.append({"what": "G-DICE iteration", "case": "namo, 50 × 1,000 rollouts, 5-node Mealy", "size": runs,
                     "per_s": rate * runs, "unit": "run-iterations", "seconds": 1 / rate})
    rows += epscko_rows(args, timing)
    print_table(rows, ["what", "case", "size", "per_s", "unit", "seconds"])
    return rows


def epscko_rows(args, timing: Timing, nodes: int = 6, basis: int = 256, samples: int = 200) -> list[dict]:
    """EPSCKO's two costs per iteration at the c11 preset's sizes, for ``runs`` seed-batched runs: the KLR fit of
    3 agents × 6 nodes on a full kernel basis of 256 points, and the recorded rollouts of 200 nuclear episodes per
    run (40 steps)."""
    rows = []
    for runs in args.runs:
        g = torch.Generator().manual_seed(0)
        points = torch.rand(runs * 3, basis, 2, generator=g, dtype=torch.float64) * 5
        K = rbf(points, points, 0.5)
        targets = torch.randint(0, nodes, (runs * 3, basis), generator=g)
        start = torch.randint(0, nodes, (runs * 3, 1, basis), generator=g)
        c = (start == torch.arange(nodes).view(1, -1, 1)).double() / (basis / nodes)
        rate = timing.rate(lambda K=K, targets=targets, c=c: fit_klr(K, targets, c, nodes, 1e-3, 40), 1)
        rows.append({"what": "EPSCKO KLR fit", "case": f"3 agents × {nodes} nodes, {basis} kernel points, 40 L-BFGS "
                     "iterations", "size": runs, "per_s": rate * runs, "unit": "run-fits", "seconds": 1 / rate})
        fsc = SKFSA(torch.full((runs, 3, nodes, 4), 0.25, dtype=torch.float64), points.view(runs, 3, basis, 2),
                    torch.ones(runs, 3, basis, dtype=torch.bool),
                    torch.randn(runs, 3, nodes, basis, nodes, generator=g, dtype=torch.float64),
                    torch.zeros(runs, 3, nodes, dtype=torch.float64), 0.5)
        env = make_env({"name": "nuclear"}, num_envs=runs * samples, seed=list(range(runs)) if runs > 1 else 0)

        def rollout(env=env, fsc=fsc, runs=runs):
            policy = SKFSAPolicy(fsc, env.batch_size[0], [torch.Generator().manual_seed(s) for s in range(runs)], 41)
            discounted_returns(policy.act, env, 0.9, list(range(runs)) if runs > 1 else 0, continuous=True)

        rate = timing.rate(rollout, 1)
        rows.append({"what": "EPSCKO rollouts", "case": f"nuclear, {samples} episodes per run, {basis} kernel points, "
                     "recorded", "size": runs, "per_s": rate * runs * samples * 40, "unit": "joint steps",
                     "seconds": 1 / rate})
    return rows
