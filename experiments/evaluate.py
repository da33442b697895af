"""Evaluate the final greedy policy of finished runs again, on more episodes (docs/SPEC.md §3.6 metrics).

    python experiments/evaluate.py outputs/multirun/<date>/<time> [--episodes 1000]   # every run of a sweep
    python experiments/evaluate.py outputs/<date>/<time>                               # one run

Loads each run's composed config and ``checkpoints/last.pt``, plays ``--episodes`` fresh greedy episodes (seeded by
the run's seed, different from its training and evaluation episodes) and writes ``final_eval.json`` into the run
directory; prints one row per run and the mean [95% bootstrap CI] over runs. It replays runs of the standard training
loop; a run of an algorithm with a procedure of its own (LeCTR) evaluates its policies in that run (``report.md``)
and is skipped with a note. A seed-batched job (``seeds`` > 1, ``algo.vary``) replays all its sessions in one batch
and writes each session's ``final_eval.json`` into that session's run directory.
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


def evaluate_run(run: Path, episodes: int) -> list[tuple[str, dict[str, float]]]:
    """The final greedy policy of the run (of each session of a seed-batched job) on ``episodes`` fresh episodes
    (``final_eval.json``): (name, metrics) per run; none for a run whose procedure evaluates itself."""
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    if exp.algorithm.procedure is not None:
        print(f"{run.name}: a run of algo={exp.algo.name}, whose own procedure evaluates its policies (see its "
              "report.md): skipped", file=sys.stderr)
        return []
    sessions = exp.algorithm.sessions_of(exp.algo, exp.top.seed, exp.top.seeds)
    cpu = torch.device("cpu")
    if len(sessions) > 1:
        algo = exp.algorithm(exp.algo, exp.info, cpu, exp.top.seed, sessions=sessions)
    else:
        algo = exp.algorithm(sessions[0].config, exp.info, cpu, exp.top.seed)
    try:
        algo.load_state_dict(checkpoint.load(run / "checkpoints" / "last.pt")["procedure"]["algo"])
    except (KeyError, ValueError, RuntimeError) as err:
        print(f"{run.name}: its checkpoint does not fit this version's {exp.algo.name} ({err}): skipped",
              file=sys.stderr)
        return []
    seeds = [s.seed + SEED_OFFSET for s in sessions]
    env = make_env(exp.env, num_envs=episodes * len(sessions), seed=seeds if len(seeds) > 1 else seeds[0])
    stats = evaluate(lambda td: algo.act(td, explore=False), env, exp.info.gamma, seeds if len(seeds) > 1 else seeds[0])
    out = []
    for session, part in zip(sessions, stats.split(len(sessions)), strict=True):
        metrics = part.means()
        write_json(run / session.label / "final_eval.json", {"episodes": episodes, **metrics})
        out.append((f"{run.name}/{session.label}" if session.label else run.name, metrics))
    return out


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
        for name, metrics in evaluate_run(run, args.episodes):
            results.append(metrics)
            print(name, " ".join(f"{k}={v:.3f}" for k, v in metrics.items()))
    if not results:
        raise SystemExit(f"error: {args.path} holds no run of the standard training loop to replay.")
    for key in results[0]:
        mean, lo, hi = bootstrap_ci([m[key] for m in results])
        print(f"{key}: {mean:.3f} [{lo:.3f}, {hi:.3f}] over {len(results)} runs")


if __name__ == "__main__":
    main()
