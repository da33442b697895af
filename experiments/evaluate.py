"""Evaluate the final greedy policy of finished runs again, on more episodes (docs/SPEC.md §3.6 metrics).

    python experiments/evaluate.py outputs/multirun/<date>/<time> [--episodes 1000]   # every run of a sweep
    python experiments/evaluate.py outputs/<date>/<time>                               # one run

Loads each run's composed config and ``checkpoints/last.pt``, plays ``--episodes`` fresh greedy episodes (seeded by
the run's seed, different from its training and evaluation episodes) and writes ``final_eval.json`` into the run
directory; prints one row per run and the mean [95% bootstrap CI] over runs. It replays runs of the standard training
loop; a run of an algorithm with a procedure of its own (LeCTR) evaluates its policies in that run (``report.md``)
and is skipped with a note.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from dectl import checkpoint  # noqa: E402
from dectl.outputs import write_json  # noqa: E402
from dectl.stats import bootstrap_ci  # noqa: E402
from envs import make_env  # noqa: E402
from envs.evaluation import evaluate  # noqa: E402
from runtime.config import validate  # noqa: E402

SEED_OFFSET = 2_000_003


def evaluate_run(run: Path, episodes: int) -> dict[str, float] | None:
    """The run's final greedy policy on ``episodes`` fresh episodes (``final_eval.json``); None for a run whose
    procedure evaluates itself."""
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    if exp.algorithm.procedure is not None:
        print(f"{run.name}: a run of algo={exp.algo.name}, whose own procedure evaluates its policies (see its "
              "report.md): skipped", file=sys.stderr)
        return None
    algo = exp.algorithm(exp.algo, exp.info, torch.device("cpu"), exp.top.seed)
    algo.load_state_dict(checkpoint.load(run / "checkpoints" / "last.pt")["procedure"]["algo"])
    seed = exp.top.seed + SEED_OFFSET
    env = make_env(exp.env, num_envs=episodes, seed=seed)
    metrics = evaluate(lambda td: algo.act(td, explore=False), env, exp.info.gamma, seed).means()
    write_json(run / "final_eval.json", {"episodes": episodes, **metrics})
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
        if metrics is None:
            continue
        results.append(metrics)
        print(run.name, " ".join(f"{k}={v:.3f}" for k, v in metrics.items()))
    if not results:
        raise SystemExit(f"error: {args.path} holds no run of the standard training loop to replay.")
    for key in results[0]:
        mean, lo, hi = bootstrap_ci([m[key] for m in results])
        print(f"{key}: {mean:.3f} [{lo:.3f}, {hi:.3f}] over {len(results)} runs")


if __name__ == "__main__":
    main()
