"""Hydra launchers: the wall-clock of one small sweep through the basic, joblib and Ray launchers."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments.benchmarks.timing import print_table

RUN = Path(__file__).resolve().parents[1] / "run.py"
LAUNCHERS = {"basic": [], "joblib": ["hydra/launcher=joblib"],
             "ray": ["hydra/launcher=ray", "hydra.launcher.ray.init.num_cpus=2"]}


def bench_launchers(args) -> list[dict]:
    """Wall-clock of a ``--jobs``-job sweep (iql, budget=smoke, MAST, seeds 0..jobs-1) through each of
    ``--launchers``, as a researcher runs it (a fresh ``run.py -m`` process, start-up included); overhead per job
    against the first."""
    rows, base = [], None
    for name in args.launchers:
        overrides = LAUNCHERS[name]
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, str(RUN), "-m", "algo=iql", "budget=smoke", "env=mast", f"seed=range({args.jobs})",
                   f"hydra.sweep.dir={tmp}/sweep", *overrides]
            start = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - start
            done = len(list(Path(tmp, "sweep").glob("*/summary.json")))
        if proc.returncode:
            print(f"{name}: failed ({proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode})")
            continue
        base = base or wall
        rows.append({"launcher": name, "jobs": args.jobs, "completed": done, "wall_s": wall,
                     "s_per_job": wall / args.jobs, "overhead_per_job_s": (wall - base) / args.jobs})
    print_table(rows, list(rows[0]))
    return rows
