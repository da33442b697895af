"""The Ray launcher: config (``hydra.launcher.ray.init`` → ``ray.init``, ``hydra.launcher.ray.remote`` → each job's
``ray.remote`` options) and the launch itself.

    python experiments/run.py -m hydra/launcher=ray seed='range(10)'                        # a local Ray instance
    python experiments/run.py -m hydra/launcher=ray hydra.launcher.ray.init.address=auto ...   # a running cluster

Each job runs Hydra's ``run_job`` in a Ray worker, so its directory, ``.hydra/`` and outputs are those of any other
launcher (``<sweep dir>/<job num>/``). A job that raises, or whose worker dies, is logged and returned as failed; the
others run to the end and keep their results (Hydra then reports the first failure).
"""

import logging
import sys
from collections.abc import Sequence  # annotations are evaluated: Hydra execs this module outside sys.modules
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

from dectl.cluster import ClusterError, check_resources, init_ray, node_resources

log = logging.getLogger(__name__)


@dataclass
class RayConf:
    # ray.init arguments: address null starts a local instance (num_cpus/num_gpus size it); "auto" or "host:port"
    # joins a running cluster (`ray start --head` prints its address)
    init: dict[str, Any] = field(default_factory=lambda: {"address": None, "num_cpus": None, "num_gpus": None})
    # ray.remote options of every job: the resources one job holds while it runs
    # (max_retries 0: a job whose worker dies is reported, not re-run into the same directory)
    remote: dict[str, Any] = field(default_factory=lambda: {"num_cpus": 1, "num_gpus": 0, "max_retries": 0})


@dataclass
class RayLauncherConf:
    _target_: str = "hydra_plugins.dectl_ray_launcher.ray_launcher.RayLauncher"
    ray: RayConf = field(default_factory=RayConf)


ConfigStore.instance().store(group="hydra/launcher", name="ray", node=RayLauncherConf, provider="dectl")


def _run_job(hydra_context: HydraContext, sweep_config: DictConfig, task_function: TaskFunction,
             singleton_state: dict[Any, Any]) -> JobReturn:
    """One job inside a Ray worker: Hydra's own run_job, with the driver's Hydra state."""
    setup_globals()
    Singleton.set_state(singleton_state)
    HydraConfig.instance().set_config(sweep_config)
    return run_job(hydra_context=hydra_context, task_function=task_function, config=sweep_config,
                   job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")


class RayLauncher(Launcher):
    def __init__(self, ray: DictConfig) -> None:
        self.ray_cfg = ray
        self.hydra_context: HydraContext | None = None
        self.task_function: TaskFunction | None = None
        self.config: DictConfig | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.hydra_context, self.task_function, self.config = hydra_context, task_function, config

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        setup_globals()
        assert self.config is not None and self.hydra_context is not None and self.task_function is not None
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        init = OmegaConf.to_container(self.ray_cfg.init, resolve=True)
        remote = OmegaConf.to_container(self.ray_cfg.remote, resolve=True)
        try:
            ray = init_ray("hydra/launcher=ray", "hydra.launcher.ray.init", **init)
            check_resources(remote, node_resources(ray), "hydra.launcher.ray.remote")
        except ClusterError as err:  # one sentence, as for a bad config (experiments/run.py)
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        sweep_dir = Path(str(self.config.hydra.sweep.dir)).resolve()  # jobs run in the workers' own directories
        sweep_dir.mkdir(parents=True, exist_ok=True)
        log.info("Ray launcher: %d jobs on %s, %s each; sweep output dir: %s", len(job_overrides),
                 init.get("address") or "a local Ray instance", remote, sweep_dir)
        task = ray.remote(**remote)(_run_job) if remote else ray.remote(_run_job)
        pending = []
        for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
            log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
            sweep_config = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
            with open_dict(sweep_config):
                sweep_config.hydra.job.id = f"job_id_for_{idx}"
                sweep_config.hydra.job.num = idx
                sweep_config.hydra.sweep.dir = str(sweep_dir)
            ref = task.remote(hydra_context=self.hydra_context, sweep_config=sweep_config,
                              task_function=self.task_function, singleton_state=Singleton.get_state())
            pending.append((idx, list(overrides), ref))
        return [self._collect(ray, *job) for job in pending]

    @staticmethod
    def _collect(ray, idx: int, overrides: list[str], ref) -> JobReturn:
        """The job's JobReturn; a worker lost by Ray becomes a failed job, not a failed sweep."""
        try:
            result = ray.get(ref)
        except Exception as err:  # worker died, task cancelled, object lost: Ray's errors, not the job's
            result = JobReturn(overrides=overrides, status=JobStatus.FAILED, _return_value=err)
        if result.status == JobStatus.FAILED:
            log.error("job #%d (%s) failed: %s", idx, " ".join(filter_overrides(overrides)), result._return_value)
        return result
