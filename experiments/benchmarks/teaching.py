"""The cost of advising: a training step of every teaching baseline against no teaching; the LeCTR main job."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from algorithms.teaching.baselines import TEACHING_ALGORITHMS
from envs import make_env
from experiments.benchmarks.timing import Timing, print_table
from runtime.config import validate

ROOT = Path(__file__).resolve().parents[2]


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


PREVIOUS_MAIN_JOB = ("algo.rounds=8", "algo.session_frames=3000", "algo.entropy_rounds=4", "algo.explore_rounds=4",
                     "algo.test_sessions=10", "algo.knowledge=none", "algo.shared_sampling=false",
                     "algo.teacher_head=labels", "algo.random_streams=shared",
                     "algo.compare=[no_teaching,fixed_advice,teacher_greedy,random_advice]")
"""The main job's settings before the knowledge scenarios (on the current code)."""


def bench_lectr(args) -> list[dict]:
    """The main job (``experiments/run.py algo=lectr env=hallway``) in a subprocess, with today's defaults and with
    the previous main job's settings: meta-training session-steps/s, wall-clock of the whole job and peak RSS."""
    rows = []
    for label, overrides in (("main job", ()), ("previous main job's settings", PREVIOUS_MAIN_JOB)):
        if label not in args.cases:
            continue
        with tempfile.TemporaryDirectory() as scratch:
            out = Path(args.keep) / label.replace(" ", "_").replace("'", "") if args.keep else Path(scratch)
            start = time.perf_counter()
            subprocess.run([sys.executable, str(ROOT / "experiments" / "run.py"), "algo=lectr", "env=hallway",
                            *overrides, *args.overrides, "budget.progress=false", f"hydra.run.dir={out}"], check=True,
                           capture_output=True)
            wall = time.perf_counter() - start
            summary = json.loads((Path(out) / "summary.json").read_text())
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # the largest child so far, MB
        rows.append({"job": label, "session_steps_per_s": summary["meta_training_session_steps_per_s"],
                     "meta_training_s": summary["meta_training_seconds"], "wall_s": wall,
                     "test_sessions": len(summary["per_session"]["lectr"]["auc_return"]),
                     "methods": len(summary["per_session"]), "peak_rss_mb": rss})
    print_table(rows, list(rows[0]))
    return rows
