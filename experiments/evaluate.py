"""Evaluate the final greedy policy of finished runs again, on more episodes (docs/SPEC.md §3.6 metrics).

    python experiments/evaluate.py outputs/multirun/<date>/<time> [--episodes 1000]   # every run of a sweep
    python experiments/evaluate.py outputs/<date>/<time>                               # one run
    python experiments/evaluate.py outputs/<date>/<time> --video policy.mp4 [--video-episodes 2]   # or .gif

Loads each run's composed config and ``checkpoints/last.pt``, plays ``--episodes`` fresh greedy episodes (seeded by
the run's seed, different from its training and evaluation episodes) and writes ``final_eval.json`` into the run
directory; prints one row per run and the mean [95% bootstrap CI] over runs. It replays runs of the standard training
loop; a run of an algorithm with a procedure of its own (LeCTR) evaluates its policies in that run (``report.md``)
and is skipped with a note. A seed-batched job (``seeds`` > 1, ``algo.vary``) replays all its runs in one batch
and writes each run's ``final_eval.json`` into that run's directory.

``--probe`` reads a LeCTR run's ``advisers.pt`` and prints how its request and advice depend on the student's
observation, its own values and the teacher's (``algorithms/teaching/lectr/probe.py``; also ``probe.json``).

``--maps`` draws, for a G-DICE or EPSCKO run on a domain with 2-D bounded observations (``env=nuclear``; a
seed-batched job: each run's directory), where agent 0 of the returned controller decides in each node and which
node it moves to from each point (thesis Figs 4-3 and 4-5; ``algorithms/fsc/maps.py``; ``maps.png`` in the run
directory).

``--video`` records the greedy policy of one run (of a seed-batched job: its first run) on fresh episodes as a
GIF or MP4, for a domain that renders frames (the driving domains, rendered by highway-env; the quadrotors, where
MuJoCo's offscreen rendering works).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402
from torchrl.envs.utils import step_mdp  # noqa: E402

from algorithms.fsc.maps import draw_maps, node_maps  # noqa: E402
from algorithms.teaching.lectr.policies import make_policies  # noqa: E402
from algorithms.teaching.lectr.probe import probe, probe_table  # noqa: E402
from algorithms.teaching.lectr.procedure import load_advisers  # noqa: E402
from dectl import checkpoint  # noqa: E402
from dectl.outputs import write_json  # noqa: E402
from dectl.schema import ConfigError  # noqa: E402
from dectl.stats import bootstrap_ci  # noqa: E402
from dectl.video import write_video  # noqa: E402
from envs import make_env  # noqa: E402
from envs.capabilities import RendersFrames  # noqa: E402
from envs.evaluation import evaluate  # noqa: E402
from runtime.config import validate  # noqa: E402

SEED_OFFSET = 2_000_003


def load_policy(run: Path):
    """The run's validated config, its runs and its trained algorithm (None where its checkpoint does not fit
    this version, or its procedure evaluates itself)."""
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    if exp.algorithm.procedure is not None and not getattr(exp.algorithm, "replays_policy", False):
        print(f"{run.name}: a run of algo={exp.algo.name}, whose own procedure evaluates its policies (see its "
              "report.md): skipped", file=sys.stderr)
        return exp, [], None
    runs = exp.algorithm.runs_of(exp.algo, exp.top.seed, exp.top.seeds)
    cpu = torch.device("cpu")
    if len(runs) > 1:
        algo = exp.algorithm(exp.algo, exp.info, cpu, exp.top.seed, runs=runs)
    else:
        algo = exp.algorithm(runs[0].config, exp.info, cpu, exp.top.seed)
    try:
        algo.load_state_dict(checkpoint.load(run / "checkpoints" / "last.pt")["procedure"]["algo"])
    except (KeyError, ValueError, RuntimeError) as err:
        print(f"{run.name}: its checkpoint does not fit this version's {exp.algo.name} ({err}): skipped",
              file=sys.stderr)
        return exp, runs, None
    return exp, runs, algo


def evaluate_run(run: Path, episodes: int) -> list[tuple[str, dict[str, float]]]:
    """The final greedy policy of the run (of each run of a seed-batched job) on ``episodes`` fresh episodes
    (``final_eval.json``): (name, metrics) per run; none for a run whose procedure evaluates itself."""
    exp, runs, algo = load_policy(run)
    if algo is None:
        return []
    seeds = [r.seed + SEED_OFFSET for r in runs]
    env = make_env(exp.env, num_envs=episodes * len(runs), seed=seeds if len(seeds) > 1 else seeds[0])
    try:
        stats = evaluate(lambda td: algo.act(td, explore=False), env, exp.info.gamma,
                         seeds if len(seeds) > 1 else seeds[0])
    finally:
        env.close()
    out = []
    for one, part in zip(runs, stats.split(len(runs)), strict=True):
        metrics = part.means()
        write_json(run / one.label / "final_eval.json", {"episodes": episodes, **metrics})
        out.append((f"{run.name}/{one.label}" if one.label else run.name, metrics))
    return out


def rendering_config(env_config):
    """The env config with frames switched on (and no worker processes: one episode is rendered at a time)."""
    fields = {f.name for f in dataclasses.fields(env_config)}
    changes = {k: v for k, v in (("render", True), ("num_workers", 0)) if k in fields}
    return dataclasses.replace(env_config, **changes)


def record_video(run: Path, path: Path, episodes: int = 1, fps: float = 4.0) -> Path:
    """The greedy policy of ``run`` (its first run) on ``episodes`` fresh episodes, written to ``path``."""
    exp, runs, algo = load_policy(run)
    if algo is None:
        raise SystemExit(f"error: {run} has no policy of the standard training loop to record.")
    seeds = [r.seed + SEED_OFFSET for r in runs]
    env = make_env(rendering_config(exp.env), num_envs=len(runs), seed=seeds if len(seeds) > 1 else seeds[0])
    try:
        if not isinstance(env, RendersFrames):
            raise SystemExit(f"error: env={exp.info.name} renders no frames (the driving and quadrotor domains do).")
        frames = []
        for _ in range(episodes):
            td = env.reset()
            frames.append(env.render_frame(0))
            for _ in range(env.horizon):
                with torch.no_grad():
                    out = env.step(algo.act(td, explore=False))
                frames.append(env.render_frame(0))
                if bool(out.get(("next", "done"))[0]):
                    break
                td = step_mdp(out, keep_other=True)
        frames = [f for f in frames if f is not None]
        if not frames:
            raise SystemExit(f"error: env={exp.info.name} rendered no frame here (no offscreen rendering).")
        return write_video(frames, path, fps)
    finally:
        env.close()


def probe_run(run: Path) -> str:
    """The probe table of a LeCTR run's advisers (written to ``probe.json`` beside them)."""
    if not (run / ".hydra").is_dir() or not (run / "advisers.pt").is_file():
        raise SystemExit(f"error: --probe reads one LeCTR run; {run} holds no .hydra/ and advisers.pt.")
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    policies = make_policies(exp.algo, exp.info, torch.device("cpu"))
    try:
        load_advisers(run, policies, option="--probe")
    except ConfigError as err:
        raise SystemExit(f"error: {err}") from None
    rows = probe(policies, exp.info.n_actions)
    write_json(run / "probe.json", {"pairs": rows})
    return probe_table(rows)


def maps_run(run: Path) -> Path:
    """``maps.png`` of a policy search's returned controller (module docstring)."""
    if not (run / ".hydra").is_dir() or not (run / "policy.pt").is_file():
        raise SystemExit(f"error: --maps reads one G-DICE or EPSCKO run; {run} holds no .hydra/ and policy.pt.")
    exp = validate(OmegaConf.load(run / ".hydra" / "config.yaml"))
    try:
        maps = node_maps(exp, run)
    except ValueError as err:
        raise SystemExit(f"error: {err}.") from None
    grid = f", {exp.env.discretize} × {exp.env.discretize} grid" if getattr(exp.env, "discretize", 0) else ""
    return draw_maps(maps, run / "maps.png", f"{exp.algo.name} on {exp.info.name}{grid}, seed {exp.top.seed}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="a run directory or a sweep directory")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--video", type=Path, default=None, help="record the greedy policy to this .gif or .mp4")
    parser.add_argument("--video-episodes", type=int, default=1)
    parser.add_argument("--fps", type=float, default=4.0)
    parser.add_argument("--probe", action="store_true", help="probe a LeCTR run's advising policies")
    parser.add_argument("--maps", action="store_true",
                        help="per-node decision and transition maps of a G-DICE or EPSCKO run (maps.png)")
    args = parser.parse_args(argv)
    if args.probe:
        print(probe_run(args.path))
        return
    if args.maps:
        print(maps_run(args.path))
        return
    if args.video is not None:
        if not (args.path / ".hydra").is_dir():
            raise SystemExit(f"error: --video records one run; {args.path} is not a run directory.")
        print(record_video(args.path, args.video, args.video_episodes, args.fps))
        return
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
