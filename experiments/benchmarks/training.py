"""Training speed: Dec-HDRQN against the reference implementation, the C1 sweep one run at a time vs seed-batched,
and distillation updates."""

from __future__ import annotations

import dataclasses
import math
import statistics
import tempfile
import time
from pathlib import Path

import torch
import yaml

from algorithms.distillation import Distill
from algorithms.recurrent.teacher_store import STORE
from dectl.outputs import read_metrics
from envs import env_config
from experiments.benchmarks.timing import Timing, print_table
from runtime.config import compose, validate
from runtime.run import run_experiment

# The public Dec-HDRQN reference implementation on this machine class (one core, seed 0), SPEC-style return, and the
# return each grid's time to target is measured at
REFERENCE = {4: {"frames_per_s": 160, "updates_per_s": 32, "seconds_to_target": 290, "plateau_return": 0.70},
             6: {"frames_per_s": 160, "updates_per_s": 32, "seconds_to_target": None, "plateau_return": 0.25}}
TARGET_RETURN = {4: 0.63, 6: 0.25}


def bench_train(args) -> list[dict]:
    """Greedy discounted return Σγᵗrₜ (200 episodes per evaluation) over wall-clock time of ``--seconds``-long
    dec_hdrqn runs on mast_reference, median over seeds, beside the reference implementation's figures."""
    for item in args.algo:
        if "=" not in item:
            raise SystemExit(f"--algo takes KEY=VALUE pairs of dec_hdrqn's config, got {item!r}")
    label = " ".join(args.algo) or "defaults"
    rows = []
    for grid in args.grids:
        runs = []
        for seed in range(args.seeds):
            cfg = compose(["algo=dec_hdrqn", "env=mast_reference", f"env.grid={grid}", f"seed={seed}",
                           *(f"algo.{item}" for item in args.algo), "budget.frames=1000000000",
                           "budget.eval_every=2000", "budget.eval_episodes=200",
                           "budget.checkpoint_every=1000000000", f"budget.max_seconds={args.seconds}",
                           "budget.progress=false"])
            with tempfile.TemporaryDirectory() as run_dir:
                summary = run_experiment(validate(cfg), run_dir).summary
                metrics = read_metrics(Path(run_dir) / "metrics.csv")
            hit = next((r for r in metrics if r["eval_discounted_return"] >= TARGET_RETURN[grid]), None)
            runs.append({"frames_per_s": summary["frames_per_s"],
                         "updates_per_s": metrics[-1]["updates"] / summary["wall_time_s"],
                         "seconds_to_target": hit and hit["wall_time_s"], "frames_to_target": hit and hit["frames"],
                         "plateau_return": summary["final_discounted_return"]})
        row = {"env": "mast_reference", "grid": grid, "config": label, "target_return": TARGET_RETURN[grid],
               "seeds": args.seeds}
        for key in ("frames_per_s", "updates_per_s", "plateau_return"):
            row[key] = statistics.median(r[key] for r in runs)
        for key in ("seconds_to_target", "frames_to_target"):
            # median over seeds, a seed that never reached the target counting as infinitely slow
            reached = [r[key] for r in runs if r[key] is not None]
            median = statistics.median(reached + [math.inf] * (len(runs) - len(reached))) if reached else None
            row[key] = None if median == math.inf else median
        row["reached"] = f"{len(reached)}/{len(runs)}"
        row.update({f"anchor_{k}": v for k, v in REFERENCE[grid].items()})
        rows.append(row)
    print_table([{k: ("never" if v is None else v) for k, v in r.items()} for r in rows], list(rows[0]))
    return rows


def _sweep_job(algo: str, grid: int, seed: int, seeds: int, frames: int) -> tuple[float, dict]:
    """Wall-clock of one job of the C1 preset (``seeds`` sessions from ``seed``) and its job summary."""
    cfg = compose(["+experiment=c1_hysteresis", f"algo={algo}", f"env.grid={grid}", f"seed={seed}", f"seeds={seeds}",
                   f"budget.frames={frames}", "budget.checkpoint_every=1000000000", "budget.progress=false"])
    exp = validate(cfg)
    with tempfile.TemporaryDirectory() as run_dir:
        start = time.perf_counter()
        summary = run_experiment(exp, run_dir).summary
        wall = time.perf_counter() - start
        first = Path(run_dir) / "seed=0" / "metrics.csv" if seeds > 1 else Path(run_dir) / "metrics.csv"
        summary["updates"] = read_metrics(first)[-1]["updates"]
    summary["batch_size"] = exp.algo.batch_size
    return wall, summary


def session_bytes(algo: str, grid: int, seeds: int) -> float:
    """Memory of one session of a ``seeds``-session job: its CERT block, parameters, target, gradient, Adam."""
    exp = validate(compose(["+experiment=c1_hysteresis", f"algo={algo}", f"env.grid={grid}", f"seeds={seeds}"]))
    learner = exp.algorithm(exp.algo, exp.info, "cpu", 0, runs=exp.algorithm.runs_of(exp.algo, 0, seeds))
    return (learner.training.buffer.nbytes + 5 * learner.core.net.flat.numel() * 4) / seeds


def bench_sweep(args) -> list[dict]:
    """The C1 preset (grids × {dec_drqn, dec_hdrqn} × seeds) at ``--frames`` frames per run, one process at a time:
    each run alone (measured on ``--sample`` seeds per cell, scaled to all seeds) vs one seed-batched job per cell
    (measured)."""
    rows, total_single, total_batched = [], 0.0, 0.0
    n, frames = args.seeds, args.frames
    for grid in args.grids:
        for algo in ("dec_drqn", "dec_hdrqn"):
            singles = [_sweep_job(algo, grid, seed, 1, frames) for seed in range(args.sample)]
            single = statistics.mean(w for w, _ in singles)
            batched, summary = _sweep_job(algo, grid, 0, n, frames)
            total_single += single * n
            total_batched += batched
            rows.append({"algo": algo, "grid": grid, "runs": n, "frames": frames,
                         "one_at_a_time_s": single * n, "batched_s": batched, "speedup": single * n / batched,
                         "updates_per_s_alone": statistics.mean(s["updates"] / w for w, s in singles),
                         "updates_per_s_per_session": summary["updates"] / batched,
                         "updates_per_s_total": summary["updates"] / batched * n,
                         "traces_per_s_total": summary["updates"] / batched * n * summary["batch_size"],
                         "MB_per_session": session_bytes(algo, grid, n) / 2**20})
    paper = 1_000_000 / frames
    rows.append({"algo": "all", "grid": "+".join(map(str, args.grids)), "runs": n * 2 * len(args.grids),
                 "frames": frames, "one_at_a_time_s": total_single, "batched_s": total_batched,
                 "speedup": total_single / total_batched, "paper_budget_h_alone": total_single * paper / 3600,
                 "paper_budget_h_batched": total_batched * paper / 3600})
    keys = list(dict.fromkeys(k for r in rows for k in r))
    print_table([{k: r.get(k, "") for k in keys} for r in rows], keys)
    return rows


def synthetic_specialists(root: Path, tasks: list[dict], seeds: int, episodes: int) -> list[str]:
    """Specialist directories (one per task, a session per seed) holding random teacher stores of MAST's shape."""
    dirs = []
    for task in tasks:
        config = env_config(task)
        for seed in range(seeds):
            run = root / f"grid={task['grid']}" / f"seed={seed}"
            (run / ".hydra").mkdir(parents=True)
            env = {f: getattr(config, f) for f in config.__dataclass_fields__}
            (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"seed": seed, "seeds": 1, "env": env}))
            torch.save({"obs": torch.rand(episodes, config.horizon, 2, 4), "q": torch.randn(episodes, config.horizon,
                        2, 5), "length": torch.randint(5, config.horizon + 1, (episodes,)), "env": env,
                        "n_agents": 2, "n_actions": [5, 5], "obs_dim": 4}, run / STORE)
        dirs.append(str(root / f"grid={task['grid']}"))
    return dirs


def bench_distill(args) -> list[dict]:
    """Distillation updates of MAST-shaped students (4 tasks, random stores): updates/s and traces/s, one session
    and seed-batched."""
    tasks = [{"name": "mast", "grid": g} for g in (3, 4, 5, 6)]
    timing, rows = Timing.of(args), []
    for sessions in args.sessions:
        with tempfile.TemporaryDirectory() as root:
            dirs = synthetic_specialists(Path(root), tasks, sessions, episodes=200)
            exp = validate(compose(["algo=distill", "env=multitask", f"seeds={sessions}"]))
            config = dataclasses.replace(exp.algo, specialists=dirs)
            algo = Distill(config, exp.info, args.device, 0, runs=Distill.runs_of(config, 0, sessions))
            seconds = 1 / timing.rate(algo.update, 20)
        traces = exp.algo.batch_size
        rows.append({"sessions": sessions, "trace_length": exp.algo.trace_length, "batch_size": traces,
                     "ms_per_update": 1e3 * seconds, "updates_per_s": 1 / seconds,
                     "traces_per_s_per_session": traces / seconds, "traces_per_s_total": sessions * traces / seconds})
    print_table(rows, list(rows[0]))
    return rows
