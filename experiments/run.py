"""DecTL entry point: compose a config with Hydra, validate it, train, evaluate and write the run directory.

    python experiments/run.py algo=iql env=hallway                       # one run
    python experiments/run.py -m algo=iql,random env=hallway seed='range(10)'   # a sweep
    python experiments/run.py resume=outputs/2026-12-12/10-00-00         # continue a killed run
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import hydra  # noqa: E402
import torch  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from hydra.types import RunMode  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from dectl.checkpoint import CheckpointError  # noqa: E402
from dectl.cluster import ClusterError  # noqa: E402
from dectl.schema import ConfigError  # noqa: E402
from envs import ENVS  # noqa: E402
from runtime.config import validate  # noqa: E402
from runtime.run import run_experiment  # noqa: E402

log = logging.getLogger("dectl")
CONFIG = Path(__file__).resolve().parents[1] / "conf" / "config.yaml"

OmegaConf.register_new_resolver("dectl_run_dir", lambda resume, default: resume or default, replace=True)
OmegaConf.register_new_resolver("dectl_output_subdir", lambda resume: None if resume else ".hydra", replace=True)


def resolve_run(cfg: DictConfig) -> tuple[Path, DictConfig, bool]:
    """(run directory, the config to run, whether this is a resume)."""
    if cfg.get("resume"):
        run_dir = Path(str(cfg.resume))
        saved = run_dir / ".hydra" / "config.yaml"
        if not saved.is_file():
            raise ConfigError(f"resume={run_dir} is not a DecTL run directory (it has no .hydra/config.yaml).")
        return run_dir, OmegaConf.load(saved), True
    return Path(HydraConfig.get().runtime.output_dir), cfg, False


def run(cfg: DictConfig) -> dict:
    run_dir, cfg, resume = resolve_run(cfg)
    exp = validate(cfg)
    multirun = HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    if exp.top.threads or multirun:
        torch.set_num_threads(exp.top.threads or 1)
    name = f"{exp.algo.name}-{exp.info.name}-seed{exp.top.seed}"
    log.info("%s %s in %s", "resuming" if resume else "running", name, run_dir)
    outcome = run_experiment(exp, run_dir, name, resume=resume)
    if outcome.report:
        print(outcome.report)
    log.info("%s", outcome.headline)
    log.info("outputs: %s", run_dir)
    return outcome.summary


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float:
    try:
        return run(cfg).get("final_return", math.nan)  # a sweeper's objective (a policy search has none)
    except (ConfigError, CheckpointError, ClusterError) as err:
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            raise  # the sweep records this job as failed and carries on with the others
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


def check_discretize(argv: list[str]) -> None:
    """``env.discretize`` on a domain without bounded continuous observations: one sentence and exit 2 here, where
    Hydra would stop with its own multi-line "not in struct" error."""
    keys = [a.split("=", 1)[0].lstrip("+~") for a in argv]
    if "env.discretize" not in keys or {"experiment", "c11_arm"} & set(keys):  # a preset may choose the domain
        return
    chosen = [a.split("=", 1)[1] for a in argv if a.split("=", 1)[0] == "env"]
    default = next(d["env"] for d in OmegaConf.load(CONFIG)["defaults"] if isinstance(d, DictConfig) and "env" in d)
    names = chosen[-1].split(",") if chosen else [str(default)]
    offered = [n for n, spec in ENVS.items() if "discretize" in {f.name for f in dataclasses.fields(spec.schema)}]
    for name in names:
        if name in ENVS and name not in offered:
            print(f"error: env.discretize grids a domain's bounded continuous observations, and env={name} has none "
                  f"(the domains that offer it: {', '.join(offered)}).", file=sys.stderr)
            sys.exit(2)


if __name__ == "__main__":
    check_discretize(sys.argv[1:])
    main()
