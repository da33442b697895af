"""Render the sbatch script a SLURM sweep would submit, without a cluster: a dry run of ``hydra/launcher=submitit_slurm``.

    python experiments/sbatch.py hydra.launcher.partition=gpu hydra.launcher.gpus_per_node=1 \
        hydra.launcher.timeout_min=240 algo=dec_hdrqn env=mast

Composes the experiment config with the submitit SLURM launcher (``pip install -e '.[slurm]'``) and the given
overrides (one job's: no sweep values), checks the launcher parameters the way submitit does when it submits, and
prints the sbatch script of a job (submitit adds ``--array`` when it submits a sweep as a job array);
``python experiments/run.py -m hydra/launcher=submitit_slurm <the same overrides> seed='range(10)'`` on a login
node submits the sweep.
"""

from __future__ import annotations

import sys
from pathlib import Path
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydra.errors import HydraException  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from runtime.config import compose  # noqa: E402


def launcher_parameters(overrides: list[str]) -> dict:
    """The composed ``hydra.launcher`` node of a SLURM sweep with these overrides, resolved."""
    cfg = compose(["hydra/launcher=submitit_slurm", *overrides], with_hydra=True)
    cfg.hydra.job.name = "run"  # what experiments/run.py's jobs are called
    params = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    params.pop("_target_")
    return params


def sbatch_script(overrides: list[str]) -> str:
    """The script submitit would pass to sbatch for a sweep with these overrides (ValueError for a bad parameter)."""
    import submitit  # the slurm extra
    from submitit.slurm.slurm import SlurmExecutor

    params = launcher_parameters(overrides)
    # the mapping of hydra_submitit_launcher's SlurmLauncher.launch: init keys, then base or slurm_-prefixed keys
    folder = params.pop("submitit_folder")
    with mock.patch.object(SlurmExecutor, "affinity", classmethod(lambda cls: 1)):  # no srun here: a dry run
        executor = submitit.AutoExecutor(cluster="slurm", folder=folder,
                                         slurm_max_num_timeout=params.pop("max_num_timeout"))
    base = {"timeout_min", "cpus_per_task", "gpus_per_node", "tasks_per_node", "mem_gb", "nodes", "name",
            "stderr_to_stdout"}
    executor.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in params.items()})
    slurm = executor._executor  # submitit renders the file in SlurmExecutor, which has no public dry run
    return slurm._make_submission_file_text(slurm._submitit_command_str, uid="dry-run")


def main(argv: list[str]) -> int:
    try:
        print(sbatch_script(argv))
    except ImportError:
        print("error: the SLURM launcher is not installed: pip install -e '.[slurm]'", file=sys.stderr)
        return 2
    except HydraException as err:  # an unknown key or a value of the wrong type
        cause = str(err.__cause__).splitlines()[0] if err.__cause__ else ""
        print(f"error: {str(err).splitlines()[0]}{f' ({cause})' if cause else ''}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as err:  # submitit's own check of the parameters
        print(f"error: hydra.launcher: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
