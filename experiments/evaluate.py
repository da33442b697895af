"""Evaluate the final greedy policy of finished runs again, on more episodes (docs/SPEC.md §3.6 metrics).

    python experiments/evaluate.py outputs/multirun/<date>/<time> [--episodes 1000]   # every run of a sweep
    python experiments/evaluate.py outputs/<date>/<time>                               # one run

Loads each run's composed config and ``checkpoints/last.pt``, plays ``--episodes`` fresh greedy episodes (seeded by
the run's seed, different from its training and evaluation episodes) and writes ``final_eval.json`` into the run
directory; prints one row per run and the mean [95% bootstrap CI] over runs. For runs of the standard training loop
(an algorithm with a procedure of its own, such as LeCTR, evaluates itself in its run).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from dectl import checkpoint  # noqa: E402
from dectl.stats import bootstrap_ci  # noqa: E402
from envs import make_env  # noqa: E402
from envs.evaluation import evaluate  # noqa: E402
from runtime.config import validate  # noqa: E402

SEED_OFFSET = 2_000_003


def evaluate_run(run: Path, episodes: int) -> dict[str, float]:
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    if exp.algorithm.procedure is not None:
        raise SystemExit(f"error: {run} is a run of algo={exp.algo.name}, whose own procedure evaluates its "
                         "policies (see its report.md); evaluate.py replays runs of the standard training loop.")
    algo = exp.algorithm(exp.algo, exp.info, torch.device("cpu"), exp.top.seed)
    algo.load_state_dict(checkpoint.load(run / "checkpoints" / "last.pt")["procedure"]["algo"])
    seed = exp.top.seed + SEED_OFFSET
    env = make_env(exp.env, num_envs=episodes, seed=seed)
    metrics = evaluate(lambda td: algo.act(td, explore=False), env, exp.info.gamma, seed).means()
    (run / "final_eval.json").write_text(json.dumps({"episodes": episodes, **metrics}, indent=2))
    return metrics


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="a run directory or a sweep directory")
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args(argv)
    runs = [args.path] if (args.path / ".hydra").is_dir() else sorted(
        p for p in args.path.iterdir() if (p / "checkpoints" / "last.pt").is_file())
    if not runs:
        raise SystemExit(f"error: {args.path} holds no finished run (no checkpoints/last.pt).")
    results = []
    for run in runs:
        metrics = evaluate_run(run, args.episodes)
        results.append(metrics)
        print(run.name, " ".join(f"{k}={v:.3f}" for k, v in metrics.items()))
    for key in results[0]:
        mean, lo, hi = bootstrap_ci([m[key] for m in results])
        print(f"{key}: {mean:.3f} [{lo:.3f}, {hi:.3f}] over {len(results)} runs")


if __name__ == "__main__":
    main()
