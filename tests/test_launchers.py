"""Sweeps beyond joblib: the Ray launcher (a real local Ray instance, results equal to the basic launcher's, a
failing job isolated, the Ray processes gone afterwards), its refusals, and the SLURM dry run."""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import ROOT, run_cli, smoke_config
from test_external import assert_copies_follow_their_own_env

from dectl.cluster import ClusterError, check_resources, init_ray
from dectl.outputs import read_metrics
from runtime.config import validate
from runtime.run import run_experiment

sys.path.insert(0, str(ROOT / "experiments"))

SWEEP = ["-m", "algo=iql", "budget=smoke", "env=mast", "env.grid=1,3,4", "seed=0,1"]  # 6 jobs, grid=1 is refused
TIMING = {"wall_time_s", "frames_per_s", "rss_mb", "peak_rss_mb"}


def processes_mentioning(text: str) -> int:
    """Processes whose command line mentions ``text`` (a Ray session's temporary directory)."""
    count = 0
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            count += text.encode() in cmdline.read_bytes()
        except OSError:
            continue
    return count


def untimed(path: Path) -> list[dict]:
    """metrics.csv rows without their timings, NaN as None (so that equal rows compare equal)."""
    return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items() if k not in TIMING}
            for r in read_metrics(path)]


def results(sweep: Path) -> dict[str, tuple]:
    """Each finished job's summary and metrics rows, timings left out."""
    out = {}
    for summary in sorted(sweep.glob("*/summary.json")):
        fields = {k: v for k, v in json.loads(summary.read_text()).items() if k not in TIMING | {"versions"}}
        rows = untimed(summary.parent / "metrics.csv")
        overrides = (summary.parent / ".hydra" / "overrides.yaml").read_text()
        out[overrides] = (fields, rows)
    return out


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_ray_sweep_reproduces_the_basic_launcher_and_isolates_a_failing_job(tmp_path):
    pytest.importorskip("ray", reason="needs the ray extra: pip install -e '.[ray]'")
    session = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths live below it
    on_ray = run_cli("run.py", *SWEEP, "hydra/launcher=ray", "hydra.launcher.ray.init.num_cpus=2",
                     f"+hydra.launcher.ray.init._temp_dir={session}", "hydra.sweep.dir=ray", cwd=tmp_path, timeout=600)
    log = on_ray.stdout + on_ray.stderr
    assert "a local Ray instance" in log, log[-3000:]
    assert "job #0 (algo=iql budget=smoke env=mast env.grid=1 seed=0) failed: env.grid must be ≥ 2" in log
    assert on_ray.returncode != 0, "the sweep reports its failed jobs"
    basic = run_cli("run.py", *SWEEP, "hydra.sweep.dir=basic", cwd=tmp_path)
    expected = results(tmp_path / "basic")
    assert len(expected) == 4 and all(f["status"] == "completed" for f, _ in expected.values())
    assert results(tmp_path / "ray") == expected, "the same jobs, the same numbers, wherever they ran"
    assert sorted(p.name for p in (tmp_path / "ray").iterdir() if p.is_dir()) == [str(i) for i in range(6)]
    assert basic.returncode != 0
    assert any(Path(session).iterdir()), "the sweep ran its own Ray instance"
    assert processes_mentioning(session) == 0, "the local Ray instance ends with the sweep"


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_job_asking_for_more_than_any_node_has_is_refused_before_it_waits_forever(tmp_path):
    pytest.importorskip("ray", reason="needs the ray extra: pip install -e '.[ray]'")
    proc = run_cli("run.py", "-m", "algo=random", "budget=smoke", "seed=0,1", "hydra/launcher=ray",
                   "hydra.launcher.ray.init.num_cpus=1", "hydra.launcher.ray.remote.num_gpus=1", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == (
        "error: hydra.launcher.ray.remote.num_gpus=1 asks each job for more GPUs than any node of the Ray cluster "
        "has (at most 0); lower it or add nodes with more GPUs.")


def test_ray_refuses_what_cannot_run_in_one_sentence(monkeypatch):
    key = "hydra.launcher.ray.remote"
    two_nodes = [{"CPU": 2.0}, {"CPU": 2.0, "GPU": 1.0}]
    with pytest.raises(ClusterError, match=r"remote.num_gpus=2 asks each job for more GPUs than any node .*at most 1"):
        check_resources({"num_cpus": 1, "num_gpus": 2}, two_nodes, key)
    with pytest.raises(ClusterError, match=r"remote.num_cpus=3 asks each job for more CPUs than any node .*at most 2"):
        check_resources({"num_cpus": 3}, two_nodes, key)  # 4 CPUs in all, but no job spans nodes
    check_resources({"num_cpus": 2, "num_gpus": 1}, two_nodes, key)

    class NeverStarted:
        @staticmethod
        def is_initialized():
            return False

        @staticmethod
        def init(**kwargs):
            raise AssertionError("an unreachable address is refused before ray.init")

    monkeypatch.setitem(sys.modules, "ray", NeverStarted)
    with pytest.raises(ClusterError, match=r"init.address=127.0.0.1:9: no Ray cluster answers there .*ray start --head"):
        init_ray("hydra/launcher=ray", "hydra.launcher.ray.init", address="127.0.0.1:9")
    monkeypatch.setitem(sys.modules, "ray", None)  # the extra not installed
    with pytest.raises(ClusterError, match=r"env.num_workers needs Ray, which is not installed: pip install -e '.\[ray\]'"):
        init_ray("env.num_workers", "env.ray")


def test_the_slurm_dry_run_renders_the_sbatch_script(capsys):
    pytest.importorskip("submitit", reason="needs the slurm extra: pip install -e '.[slurm]'")
    import sbatch

    script = sbatch.sbatch_script(["hydra.launcher.partition=gpu", "hydra.launcher.gpus_per_node=1",
                                   "hydra.launcher.timeout_min=240", "hydra.sweep.dir=sweeps/c1", "algo=dec_hdrqn"])
    for line in ("#SBATCH --partition=gpu", "#SBATCH --gpus-per-node=1", "#SBATCH --time=240",
                 "#SBATCH --job-name=run", "-m submitit.core._submit"):
        assert line in script
    assert "sweeps/c1/.submitit" in script
    assert sbatch.main(["hydra.launcher.partitio=gpu"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: Could not override 'hydra.launcher.partitio'. (Key 'partitio' not in 'SlurmQueueConf')")


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_simulator_copies_on_ray_workers_train_exactly_as_in_process(tmp_path):
    ray = pytest.importorskip("ray", reason="needs the ray extra: pip install -e '.[ray]'")
    external = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "mast", "grid": 3},
                "horizon": 20}
    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.05}
    rows = {}
    try:
        for workers in (0, 2):
            cfg = smoke_config({**external, "num_workers": workers, "ray": {"num_cpus": 2}}, algo)
            run_experiment(validate(cfg), tmp_path / str(workers))
            rows[workers] = untimed(tmp_path / str(workers) / "metrics.csv")
        assert ray.is_initialized(), "the copies ran on Ray workers"
        assert_copies_follow_their_own_env(num_workers=2, batch=5)  # 3 + 2 copies, episodes ending apart
    finally:
        ray.shutdown()
    assert rows[2] == rows[0] and rows[0][-1]["updates"] > 0
