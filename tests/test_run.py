"""End to end: the smoke matrix of algorithms × environments, the CLI, loggers, sweeps, resume after a kill.

The smoke matrix runs every algorithm but the teaching heuristics on every grid domain, on an external PettingZoo
environment and on a task family (``multitask``), and a few on the simulators (quadrotor, driving; ``slow``): random,
iql (refused on driving), dec_hdrqn (dec_drqn is its β = 1 subclass) and, on the quadrotor, lectr. The ten
teaching heuristics share one code path (``algorithms/teaching/baselines.py`` over the advising protocol), so each runs
on one grid domain, Hallway, and each other grid domain runs one of them, a different one per domain; every heuristic
still meets the external and the multitask environment, where it is refused (tabular learners) in one sentence."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import torch
from conftest import ROOT, env_test_config, run_cli, run_killed_in_checkpoint, smoke_config
from omegaconf import OmegaConf

from algorithms import ALGORITHMS
from algorithms.teaching.baselines import HEURISTICS
from dectl import checkpoint
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import env_names
from runtime.config import compose, validate
from runtime.run import run_experiment

EXTERNAL = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "hallway", "length": 3},
            "horizon": 6}
# the physics domain with a coarser step and shorter macro-actions, and only the algorithms that differ in how they
# drive an environment (the teaching heuristics share one code path: see above)
QUADROTOR = {"name": "quadrotor", "timestep": 0.02, "hover_time": 0.4, "spacing": 1.0, "horizon": 8}
QUADROTOR_ALGOS = ("random", "iql", "dec_hdrqn", "lectr")  # dec_drqn: dec_hdrqn at β = 1, on every grid domain
# the driving domains with short episodes and light traffic, one stepped in worker processes
DRIVING = [{"name": "intersection", "duration": 4, "initial_vehicles": 3, "num_workers": 2},
           {"name": "highway", "duration": 4, "vehicles": 6, "num_workers": 0}]
DRIVING_ALGOS = ("random", "iql", "dec_hdrqn")
DRIVING_BUDGET = {"frames": 64, "eval_every": 32, "eval_episodes": 2, "checkpoint_every": 32}  # a simulator's pace
# a family of two 3×3 MAST tasks (walls, torus): the simultaneous learners and distillation run on it
MULTITASK = {"name": "multitask", "tasks": [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 3, "wrap": True}]}
# the continuous nuclear domain through a 3 × 3 grid index, for the discrete-observation methods
NUCLEAR_GRID = {"name": "nuclear", "discretize": 3}
NUCLEAR_GRID_ALGOS = ("iql", "gdice", "mc_search")
ENVS = [env_test_config(n) for n in env_names(native=True) if n not in ("quadrotor", "multitask")] + [EXTERNAL,
                                                                                                   MULTITASK]
# every heuristic runs on the teaching domain; each other grid domain runs one, a different one each
HEURISTICS_DOMAIN = "hallway"
HEURISTIC_ON = {"mast": "early_advising", "mamt": "q_teaching", "repeated_game": "adhoc_td", "room": "correct_important"}
# small learner settings so that a smoke budget exercises learning, not only collection
SMOKE_ALGO = {name: {"num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
                     "updates_per_frame": 0.05} for name in ("dec_drqn", "dec_hdrqn")}
SMOKE_LECTR = {"sessions": 4, "rounds": 1, "session_frames": 60, "test_sessions": 2, "test_frames": 60,
               "eval_every": 20, "eval_episodes": 2}
SMOKE_ALGO["lectr"] = SMOKE_LECTR
TABULAR_TEAMS = {*HEURISTICS, "lectr"}
SMOKE_ALGO["distill"] = {"store_episodes": 8, "specialist": {"name": "dec_hdrqn", **SMOKE_ALGO["dec_hdrqn"]}}
# the tabular learners step 4 episodes at a time (the teaching algorithms as 4 independent sessions), not 1: the
# same 400 frames in a quarter of the steps
SMOKE_ALGO["iql"] = {"num_envs": 4}
SMOKE_ALGO.update({name: {"sessions": 4} for name in HEURISTICS})
SEARCHES = ("gdice", "mc_search", "epscko")
SMOKE_ALGO.update({name: {**ALGORITHMS[name].smoke, "final_rollouts": 200} for name in SEARCHES})


def _refusal(algo: str, env: dict) -> str | None:
    """The start-up error an algorithm × environment pair gets (None: it runs)."""
    if algo == "epscko" and env["name"] in ("pettingzoo", "multitask"):
        return "algo=epscko rolls its controllers out on DecTL's own batched domains"
    if algo == "epscko" and env["name"] not in ("nuclear", "classifier_streams"):
        return "algo=epscko learns controllers over continuous observations.* use algo=gdice"
    if algo == "hbni_filtering" and env["name"] != "classifier_streams":
        return "algo=hbni_filtering filters classifier output streams and needs env=classifier_streams"
    if algo in TABULAR_TEAMS and env["name"] == "classifier_streams":  # one observer by default
        return f"algo={algo} needs a team of at least 2 agents"
    tabular = ALGORITHMS[algo].needs_discrete_observations or algo in TABULAR_TEAMS  # teams: tabular by default
    continuous = ("pettingzoo", "highway", "intersection", "multitask", "classifier_streams", "nuclear")
    if tabular and env["name"] in continuous and not env.get("discretize"):
        return f"algo={algo} .*needs discrete observations"
    if algo == "distill" and env["name"] != "multitask":
        return "algo=distill distils a family of tasks"
    return None


def _runs_in_the_matrix(algo: str, env: dict) -> bool:
    if algo not in HEURISTICS or _refusal(algo, env):
        return True
    return env["name"] == HEURISTICS_DOMAIN or HEURISTIC_ON.get(env["name"], "early_advising") == algo


PAIRS = ([pytest.param(a, e, id=f"{a}-{e['name']}") for a in ALGORITHMS for e in ENVS if _runs_in_the_matrix(a, e)]
         + [pytest.param(a, NUCLEAR_GRID, id=f"{a}-nuclear_grid") for a in NUCLEAR_GRID_ALGOS]
         + [pytest.param(a, e, id=f"{a}-{e['name']}", marks=pytest.mark.slow)
            for a, e in [*((a, QUADROTOR) for a in QUADROTOR_ALGOS), *((a, e) for a in DRIVING_ALGOS for e in DRIVING)]])


def test_every_heuristic_and_every_grid_domain_is_in_the_smoke_matrix():
    cells = {(p.values[0], p.values[1]["name"]) for p in PAIRS}
    grids = [e["name"] for e in ENVS if e["name"] in env_names(native=True)]
    assert {a for a, e in cells if e == HEURISTICS_DOMAIN} >= set(HEURISTICS)
    assert all(any(a in HEURISTICS and e == grid for a, e in cells) for grid in grids)
    assert all((a, e["name"]) in cells for a in ALGORITHMS for e in ENVS if a not in HEURISTICS or _refusal(a, e))


@pytest.mark.parametrize("algo,env", PAIRS)
def test_smoke_matrix(algo, env, tmp_path):
    budget = DRIVING_BUDGET if env in DRIVING else {}
    cfg = smoke_config(env, {"name": algo, **SMOKE_ALGO.get(algo, {})}, **budget)
    refusal = _refusal(algo, env)
    if refusal:
        with pytest.raises(ConfigError, match=refusal):
            validate(cfg)
        return
    exp = validate(cfg)
    if algo == "distill":  # a specialist per task with its teacher store, then the students in the standard loop
        summary = run_experiment(exp, tmp_path).summary
        rows = read_metrics(tmp_path / "metrics.csv")
        assert summary["status"] == "completed" and rows[-1]["frames"] >= cfg["budget"]["frames"]
        assert rows[-1]["updates"] > 0 and {"eval_return[wrap=False]", "eval_success[wrap=True]"} <= set(rows[0])
        for task in ("wrap=False", "wrap=True"):
            specialist = tmp_path / "specialists" / task
            assert (specialist / "teacher_store.pt").is_file() and (specialist / ".hydra" / "config.yaml").is_file()
            assert read_metrics(specialist / "metrics.csv")[-1]["frames"] >= cfg["budget"]["frames"] // 2
        return
    if algo == "hbni_filtering":  # every filter's error per frame count, and the fitted model
        summary = run_experiment(exp, tmp_path).summary
        rows = read_metrics(tmp_path / "metrics.csv")
        assert summary["status"] == "completed" and rows[-1]["frames"] == exp.env.frames
        assert "error_hbni" in rows[0] and (tmp_path / "model.pt").is_file()
        return
    if algo in SEARCHES:  # a policy search: a row per iteration, the returned controller and its value
        summary = run_experiment(exp, tmp_path).summary
        rows = read_metrics(tmp_path / "metrics.csv")
        assert summary["status"] == "completed" and [r["iteration"] for r in rows] == [1, 2, 3]
        assert math.isfinite(summary["value"]) and (tmp_path / "policy.pt").is_file()
        return
    if exp.algorithm.procedure is not None:  # LeCTR: meta-training, then meta-testing against no teaching
        summary = run_experiment(exp, tmp_path).summary
        rows = read_metrics(tmp_path / "metrics.csv")
        assert summary["status"] == "completed" and rows[-1]["frames"] == SMOKE_LECTR["test_frames"]
        assert "no_teaching_eval_return" in rows[0] and (tmp_path / "advisers.pt").is_file()
        return
    summary = run_experiment(exp, tmp_path).summary
    rows = read_metrics(tmp_path / "metrics.csv")
    assert [r["frames"] for r in rows][0] == 0 and rows[-1]["frames"] >= cfg["budget"]["frames"]
    assert summary["status"] == "completed" and summary["frames"] == rows[-1]["frames"]
    for key in ("final_return", "final_success", "auc_return", "frames", "wall_time_s", "frames_per_s", "seed"):
        assert key in summary
    assert summary["versions"]["torch"] == torch.__version__
    assert (tmp_path / "curve.png").stat().st_size > 0
    assert checkpoint.load(tmp_path / "checkpoints" / "last.pt")["procedure"]["counters"]["frames"] == summary["frames"]
    if algo in ("dec_drqn", "dec_hdrqn"):
        assert rows[-1]["updates"] > 0, "the smoke budget reached the learning phase"
    if env["name"] == "quadrotor":  # the semi-Markov domain's own columns
        assert rows[-1]["eval_duration"] > 0 and 0 <= rows[-1]["eval_crashed"] <= 1
    if env["name"] in ("highway", "intersection"):  # the driving domains' own columns
        assert rows[-1]["eval_speed"] > 0 and 0 <= rows[-1]["eval_crashed"] <= 1


@pytest.mark.slow
def test_main_job_defaults_run_from_the_cli(tmp_path):
    small = [f"algo.{k}={v}" for k, v in SMOKE_LECTR.items()]
    proc = run_cli("run.py", "budget.progress=false", *small, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = tmp_path.glob("outputs/*/*")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo"] == "lectr" and summary["env"] == "hallway"
    assert (run_dir / ".hydra" / "config.yaml").is_file()
    table = proc.stdout
    assert "| lectr |" in table and "| no_teaching |" in table and "Welch test" in table
    for name in ("curve.png", "metrics.csv", "meta_train.csv", "advisers.pt"):
        assert (run_dir / name).stat().st_size > 0


@pytest.mark.parametrize("logger", ["tensorboard", pytest.param("wandb", marks=pytest.mark.slow),
                                    pytest.param("rerun", marks=pytest.mark.slow)])
def test_loggers_write_their_files(logger, tmp_path):
    if logger == "wandb":  # through the CLI: W&B's service process stays out of the test process
        proc = run_cli("run.py", "algo=iql", "budget=smoke", "env=mast", "logger=wandb", "hydra.run.dir=run",
                       cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    else:
        cfg = {**smoke_config({"name": "mast"}, {"name": "iql"}), "logger": {"name": logger}}
        run_experiment(validate(cfg), tmp_path / "run")
    run_dir = tmp_path / "run"
    if logger == "tensorboard":
        assert list(run_dir.glob("tensorboard/**/events.out.tfevents.*"))
    elif logger == "wandb":
        assert list(run_dir.glob("wandb/offline-run-*"))
    else:
        rrd = run_dir / "run.rrd"
        rerun = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")
        verify = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
        assert verify.returncode == 0, verify.stderr
        printed = subprocess.run([rerun, "rrd", "print", "-v", str(rrd)], capture_output=True, text=True,
                                 timeout=60).stdout
        assert "metrics/eval_return" in printed and "eval/frames_0/episode_0/targets" in printed


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_sweep_keeps_results_when_one_job_fails(launcher, tmp_path):
    proc = run_cli("run.py", "-m", "algo=iql", "budget=smoke", "env=mast", "env.grid=1,3", f"hydra/launcher={launcher}",
                   cwd=tmp_path)
    assert "env.grid must be ≥ 2 (got 1)" in proc.stderr
    sweep = next(tmp_path.glob("outputs/multirun/*/*"))
    assert not (sweep / "0" / "summary.json").exists()
    assert json.loads((sweep / "1" / "summary.json").read_text())["status"] == "completed"


def _rows_without_time(path):
    return [{k: (None if math.isnan(v) else v) for k, v in r.items() if k != "wall_time_s"}
            for r in read_metrics(path)]


@pytest.mark.slow
def test_resume_after_sigkill_continues_without_duplicates_and_reproduces_the_run(tmp_path):
    args = ["algo=iql", "algo.num_envs=4", "env.length=3", "budget.frames=4000", "budget.eval_every=250",
            "budget.eval_episodes=16", "budget.checkpoint_every=1000", "budget.progress=false"]
    killed_dir, full_dir = tmp_path / "killed", tmp_path / "full"
    cmd = [sys.executable, str(ROOT / "experiments" / "run.py"), *args]
    proc = subprocess.Popen(cmd + [f"hydra.run.dir={killed_dir}"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ckpt = killed_dir / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = read_metrics(killed_dir / "metrics.csv")
    assert not (killed_dir / "summary.json").exists(), "killed before the end"
    assert len(partial) >= 5

    resumed = run_cli("run.py", f"resume={killed_dir}", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    run_experiment(validate(compose(args)), full_dir)  # the same config, uninterrupted
    a, b = _rows_without_time(killed_dir / "metrics.csv"), _rows_without_time(full_dir / "metrics.csv")
    assert [r["frames"] for r in a] == sorted({r["frames"] for r in a}), "no duplicated rows"
    assert a == b, "the resumed run reproduces the uninterrupted one"


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """A finished smoke run of iql on MAMT made through the CLI; tests work on copies of its directory."""
    where = tmp_path_factory.mktemp("cli_run")
    proc = run_cli("run.py", "algo=iql", "env=mamt", "budget=smoke", "hydra.run.dir=run", cwd=where)
    assert proc.returncode == 0, proc.stderr
    return where / "run"


@pytest.mark.slow
def test_resume_refuses_a_corrupt_or_foreign_checkpoint(cli_run, tmp_path):
    shutil.copytree(cli_run, tmp_path / "run")
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:100])
    proc = run_cli("run.py", "resume=run", cwd=tmp_path)
    assert proc.returncode == 2
    assert "is not a readable DecTL checkpoint" in proc.stderr
    torch.save({"weights": torch.zeros(3)}, ckpt)
    with pytest.raises(checkpoint.CheckpointError, match="is not a DecTL checkpoint"):
        run_experiment(validate(OmegaConf.load(tmp_path / "run" / ".hydra" / "config.yaml")), tmp_path / "run",
                       resume=True)
    proc = run_cli("run.py", "resume=nowhere", cwd=tmp_path)
    assert proc.returncode == 2 and "is not a DecTL run directory" in proc.stderr


@pytest.mark.slow
def test_evaluate_replays_a_finished_run_on_more_episodes(cli_run, tmp_path):
    shutil.copytree(cli_run, tmp_path / "run")
    proc = run_cli("evaluate.py", "run", "--episodes", "64", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((tmp_path / "run" / "final_eval.json").read_text())
    assert result["episodes"] == 64 and 0.0 <= result["eval_success"] <= 1.0 and "eval_specialization" in result
    assert "over 1 runs" in proc.stdout


def test_checkpoint_of_another_environment_is_refused(tmp_path):
    run_experiment(validate(smoke_config({"name": "hallway"}, {"name": "iql"})), tmp_path)
    with pytest.raises(checkpoint.CheckpointError, match="does not match"):
        run_experiment(validate(smoke_config({"name": "mast"}, {"name": "iql"})), tmp_path, resume=True)


def test_max_seconds_stops_a_run_early_with_complete_outputs(tmp_path):
    cfg = smoke_config({"name": "mast"}, {"name": "iql"}, frames=10**9, eval_every=500, max_seconds=1.0)
    summary = run_experiment(validate(cfg), tmp_path).summary
    assert summary["status"] == "completed" and summary["frames"] < 10**9
    assert 1.0 <= summary["wall_time_s"] < 30


@pytest.mark.slow
def test_a_crash_while_checkpointing_resumes_to_the_uninterrupted_run(tmp_path, monkeypatch):
    """Killed inside its second checkpoint — its rows since the first already written — a Dec-HDRQN run resumes from
    the first checkpoint, drops those rows, and reproduces the uninterrupted run; the wall-clock carries on."""
    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.1, "target_update_every": 5}
    exp = validate(smoke_config({"name": "mast", "grid": 3}, algo, frames=1200, eval_every=200, checkpoint_every=400))
    run_experiment(exp, tmp_path / "whole")
    run_killed_in_checkpoint(exp, tmp_path / "split", monkeypatch)
    assert len(read_metrics(tmp_path / "split" / "metrics.csv")) == 5  # frames 0..800, 600 and 800 not covered
    run_experiment(exp, tmp_path / "split", resume=True)
    split = read_metrics(tmp_path / "split" / "metrics.csv")
    assert _rows_without_time(tmp_path / "split" / "metrics.csv") == _rows_without_time(tmp_path / "whole" / "metrics.csv")
    walls = [r["wall_time_s"] for r in split]
    assert walls == sorted(walls), "the resumed run's clock continues from the checkpoint's"
