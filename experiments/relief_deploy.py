"""Fly the policies of a relief sweep as deployed (claim C13, docs/SPEC.md §2.11): every survey through the HBNI
pipeline in the loop (``env.perception=filtered``), whatever perception model a policy was trained with.

    python experiments/relief_deploy.py outputs/multirun/<date>/<time> [--episodes 2000] [--main gdice_hbni]

For every run of the sweep — a G-DICE run's returned controller (``policy.pt``), a learner's final greedy policy
(``checkpoints/last.pt``, as ``experiments/evaluate.py`` replays it) — plays ``--episodes`` fresh episodes of its own
env config with the filtered perception (seeded by the run's seed + 3,000,017: the same episodes for every arm of a
seed) and writes ``deployed.json`` into the run's directory: ``value`` (mean discounted return), ``correct_rate``
(correct deliveries / deliveries), ``failure_rate`` (vehicles lost / vehicles), ``deliveries`` and ``lost`` per
episode. ``experiments/report.py --value KEY --file deployed.json`` then tabulates them per arm. The controls, which
nothing trains — uniformly random macro-actions and a scripted health-aware heuristic (fly to a site, survey,
deliver the reported supply, go home to recharge once degraded) — play the same episodes for each seed of the main
arm (``--main``, a substring of its name); ``controls.md`` in the sweep directory gives their mean [95%
bootstrap CI] over seeds and Welch tests against the main arm, ``c13_relief.png`` every arm's three metrics.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from algorithms.fsc.controllers import ControllerSpace, FSCBatch, FSCPolicy  # noqa: E402
from dectl.outputs import write_json, write_text  # noqa: E402
from dectl.stats import bootstrap_ci, welch_test  # noqa: E402
from envs import GROUP, make_env  # noqa: E402
from envs.evaluation import evaluate  # noqa: E402
from envs.relief import GO_BASE, ReliefEnv  # noqa: E402
from experiments.evaluate import load_policy  # noqa: E402
from runtime.config import validate  # noqa: E402

SEED_OFFSET = 3_000_017
METRICS = ("value", "correct_rate", "failure_rate")


def deployed(env_config):
    return dataclasses.replace(env_config, perception="filtered")


def metrics(stats, n_agents: int) -> dict[str, float]:
    """The deployed metrics of one run's episodes (module docstring)."""
    info = stats.info
    deliveries = info["correct"] + info["wrong"]
    return {"value": float(stats.discounted_return.mean()),
            "correct_rate": float(info["correct"].sum() / deliveries.sum().clamp(min=1)),
            "failure_rate": float(info["failed"].sum() / (n_agents * len(info["failed"]))),
            "deliveries": float(deliveries.mean()), "lost": float(info["failed"].mean()),
            "episodes": len(info["failed"])}


def index_policy(act, env: ReliefEnv):
    """A policy of ``evaluate`` from ``act(obs_index, is_init, decide) -> actions`` (a controller, a control)."""
    def policy(td):
        action = act(td.get((GROUP, "observation_index")), td.get("is_init").view(-1), env.decisions())
        td.set((GROUP, "action"), action)
        return td

    return policy


def play(env_config, seeds: list[int], episodes: int, make_act) -> list[dict[str, float]]:
    """Each seed's deployed metrics: ``episodes`` episodes per seed in one seed-batched batch, ``make_act(env)``
    the policy's ``act``."""
    env = make_env(deployed(env_config), num_envs=episodes * len(seeds), seed=[s + SEED_OFFSET for s in seeds])
    try:
        stats = evaluate(index_policy(make_act(env), env), env, env.info.gamma, [s + SEED_OFFSET for s in seeds])
    finally:
        env.close()
    return [metrics(part, env.n_agents) for part in stats.split(len(seeds))]


def controllers(job: Path, exp, runs) -> tuple[FSCBatch, list[Path]]:
    saved = [torch.load(job / run.label / "policy.pt", weights_only=False) for run in runs]
    space = ControllerSpace(exp.info.n_actions, exp.info.obs_cardinality, int(saved[0]["nodes"]),
                            saved[0]["controller"] == "mealy")
    return (FSCBatch(torch.stack([s["act"] for s in saved]), torch.stack([s["next"] for s in saved]), space),
            [job / run.label for run in runs])


def deploy_job(job: Path, episodes: int) -> dict[str, list[dict[str, float]]]:
    """Every run of one job flown as deployed; ``deployed.json`` written beside each run's results."""
    exp = validate(OmegaConf.load(job / ".hydra" / "config.yaml"))
    if exp.algo.name in ("gdice", "mc_search"):
        runs = exp.algorithm.runs_of(exp.algo, exp.top.seed, exp.top.seeds)
        batch, dirs = controllers(job, exp, runs)
        of = torch.arange(episodes * len(runs)) // episodes
        results = play(exp.env, [r.seed for r in runs], episodes, lambda env: FSCPolicy(batch, of).act)
    else:
        exp, runs, algo = load_policy(job)
        if algo is None:
            return {}
        dirs = [job / run.label for run in runs]
        env = make_env(deployed(exp.env), num_envs=episodes * len(runs), seed=[r.seed + SEED_OFFSET for r in runs])
        try:
            stats = evaluate(lambda td: algo.act(td, explore=False), env, exp.info.gamma,
                             [r.seed + SEED_OFFSET for r in runs])
        finally:
            env.close()
        results = [metrics(part, env.n_agents) for part in stats.split(len(runs))]
    for where, result in zip(dirs, results, strict=True):
        write_json(where / "deployed.json", result)
    return {job.name: results}


class Heuristic:
    """The scripted health-aware control: vehicle i flies to site i mod m; at a site it delivers the reported
    supply, surveys where it has no report, and goes home once degraded; from the base it flies out again."""

    def __init__(self, env: ReliefEnv):
        self.env = env
        self.K, self.m, self.E = env.config.classes, env.config.sites, env.events
        self.home_site = 1 + torch.arange(env.n_agents, device=env.device) % self.m

    def act(self, index: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor) -> torch.Tensor:
        health, event = index // self.E, index % self.E
        report = (event - 1) % (self.K + 1) - 1
        supply = self.env.survey + 1 + report.clamp(min=0)  # the deliver macro-action of the reported class
        at_site = torch.where(report >= 0, supply, torch.where(health > 0, GO_BASE, self.env.survey))
        return torch.where(event == 0, self.home_site.expand_as(index), at_site)


def uniform(seed: int):
    def make(env):
        g = torch.Generator(device=env.device).manual_seed(seed)
        return lambda index, is_init, decide: torch.randint(0, env.info.max_actions, index.shape, generator=g,
                                                            device=env.device)
    return make


def controls(main_job: Path, episodes: int) -> dict[str, list[dict[str, float]]]:
    exp = validate(OmegaConf.load(main_job / ".hydra" / "config.yaml"))
    seeds = [r.seed for r in exp.algorithm.runs_of(exp.algo, exp.top.seed, exp.top.seeds)]
    return {"uniform random macro-actions": play(exp.env, seeds, episodes, uniform(0)),
            "scripted health-aware heuristic": play(exp.env, seeds, episodes, lambda env: Heuristic(env).act)}


def ci(values: list[float]) -> str:
    mean, lo, hi = bootstrap_ci(values)
    return f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def table(arms: dict[str, list[dict[str, float]]], main: str) -> str:
    """Markdown: each arm's metrics, mean [95% bootstrap CI] over seeds, and Welch p against the main arm."""
    lines = ["| arm | n | " + " | ".join(f"{m} | p vs {main}" for m in METRICS) + " |",
             "|---|---|" + "---|---|" * len(METRICS)]
    for name, results in arms.items():
        cells = []
        for key in METRICS:
            values = [r[key] for r in results]
            p = "—" if name == main else f"{welch_test(values, [r[key] for r in arms[main]])[1]:.3g}"
            cells += [ci(values), p]
        lines.append(f"| {name} | {len(results)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(arms: dict[str, list[dict[str, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 4.2))
    names = list(arms)
    for ax, key in zip(axes, METRICS, strict=True):
        stats = [bootstrap_ci([r[key] for r in arms[a]]) for a in names]
        means = np.array([s[0] for s in stats])
        err = np.array([[s[0] - s[1] for s in stats], [s[2] - s[0] for s in stats]])
        ax.barh(range(len(names)), means, xerr=err, color="tab:blue", alpha=0.8)
        ax.set_yticks(range(len(names)), names if ax is axes[0] else [""] * len(names), fontsize=8)
        ax.invert_yaxis()
        ax.set_title(key.replace("_", " "), fontsize=10)
    fig.suptitle("C13 relief, flown with the HBNI-filtered perception (mean, 95% CI over seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory of c13_relief (or one job's directory)")
    parser.add_argument("--episodes", type=int, default=2000, help="deployed episodes per run")
    parser.add_argument("--main", default="gdice_hbni", help="the main arm: a substring of its name (its c13_arm, else its job directory's name)")
    args = parser.parse_args(argv)
    jobs = [args.sweep] if (args.sweep / ".hydra").is_dir() else sorted(
        p for p in args.sweep.iterdir() if (p / ".hydra").is_dir() and (p / "summary.json").is_file())
    if not jobs:
        raise SystemExit(f"error: {args.sweep} holds no finished job (no */.hydra and summary.json).")
    arms, job_of = {}, {}
    for job in jobs:
        overrides = " ".join(OmegaConf.load(job / ".hydra" / "overrides.yaml"))
        name = next((o.split("=", 1)[1] for o in overrides.split() if o.startswith("c13_arm=")), job.name)
        for results in deploy_job(job, args.episodes).values():
            arms[name], job_of[name] = results, job
            print(name, " ".join(f"{k} {ci([r[k] for r in results])}" for k in METRICS), flush=True)
    main_arm = next((a for a in arms if args.main in a), None)
    if main_arm is None:
        raise SystemExit(f"error: no job of {args.sweep} matches --main {args.main!r} (arms: {', '.join(arms)}).")
    arms.update(controls(job_of[main_arm], args.episodes))
    text = (f"# C13: every arm flown as deployed ({args.episodes} episodes per seed, HBNI-filtered perception)\n\n"
            + table(arms, main_arm))
    write_text(args.sweep / "controls.md", text)
    write_json(args.sweep / "deployed.json", arms)
    plot(arms, args.sweep / "c13_relief.png")
    print(text)


if __name__ == "__main__":
    main()
