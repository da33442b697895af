"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dectl.context import RunContext
from envs import GROUP
from runtime.run import run_experiment

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")

WORKER_THREADS = 1 if os.environ.get("PYTEST_XDIST_WORKER") else None
"""One torch thread per test worker: the workers share the cores."""
if WORKER_THREADS:
    torch.set_num_threads(WORKER_THREADS)


@pytest.fixture(autouse=True)
def worker_threads_stay_one():
    """TorchRL's batched envs set torch's thread count when they close (``SerialEnv.close`` raises it towards the
    machine's): put it back, or every later test of the worker runs oversubscribed (≈10× its CPU time on 2 cores)."""
    yield
    if WORKER_THREADS and torch.get_num_threads() != WORKER_THREADS:
        torch.set_num_threads(WORKER_THREADS)

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])

EXTERNAL_HALLWAY = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "hallway", "length": 3},
                    "horizon": 6}
"""A DecTL domain reached back through the external PettingZoo adapter."""
ENV_TEST_CONFIGS: dict[str, dict] = {
    "multitask": {"name": "multitask", "tasks": [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 5, "horizon": 20}],
                  "proportions": [2, 1]},
    "pettingzoo": EXTERNAL_HALLWAY,
    "highway": {"name": "highway", "duration": 4, "vehicles": 6, "num_workers": 0},
    "intersection": {"name": "intersection", "duration": 4, "initial_vehicles": 3, "num_workers": 0},
    "dpomdp": {"name": "dpomdp", "path": str(ROOT / "tests" / "data" / "tiger.dpomdp"), "horizon": 4},
    "recycling": {"name": "recycling", "horizon": 10},  # its sampling cut-off of 100 steps outlasts a smoke budget
}
"""A small config of each registered environment whose defaults alone do not make a quick test environment (the
others are tested at their defaults); the contract tests iterate the whole registry through :func:`env_test_config`."""
SIMULATORS = ("quadrotor", "highway", "intersection")
"""Environments that step a physics or traffic simulator (slow per step: their test cells are marked ``slow``)."""


def env_test_config(name: str) -> dict:
    return ENV_TEST_CONFIGS.get(name, {"name": name})


def run_cli(*args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run ``experiments/<script>`` with the test interpreter (the tests' helper modules importable, as in the
    tests); returns the completed process."""
    script, *rest = args
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT / "tests"), os.environ.get("PYTHONPATH")]))}
    return subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), *rest],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env,
    )


def smoke_config(env: dict, algo: dict, **budget) -> dict:
    return {
        "seed": 0,
        "env": env,
        "algo": algo,
        "budget": {"frames": 400, "eval_every": 200, "eval_episodes": 8, "checkpoint_every": 200,
                   "progress": False, **budget},
        "logger": {"name": "csv"},
    }


def run_killed_in_checkpoint(exp, run_dir: Path, monkeypatch, which: int = 2) -> None:
    """Run ``exp`` in ``run_dir`` until a KeyboardInterrupt raised inside its ``which``-th checkpoint save (the save
    not made), as a kill mid-checkpoint would leave it."""
    save, calls = RunContext.save_checkpoint, {"n": 0}

    def crash(self, state):
        calls["n"] += 1
        if calls["n"] == which:
            raise KeyboardInterrupt("killed")
        save(self, state)

    with monkeypatch.context() as patch:
        patch.setattr(RunContext, "save_checkpoint", crash)
        with pytest.raises(KeyboardInterrupt):
            run_experiment(exp, run_dir)


@pytest.fixture
def tmp_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def assert_episode_state_replays(env, action: torch.Tensor, steps: int, observe) -> None:
    """From one ``episode_state()``, ``steps`` steps of the same ``action`` twice give the same rewards, flags,
    ``observe(env)`` and decisions (an asynchronous domain's exact resume)."""
    state = env.episode_state()
    runs = []
    for _ in range(2):
        env.load_episode_state(state)
        runs.append([(*env.advance(action), observe(env), env.decisions()) for _ in range(steps)])
    for x, y in zip(*runs, strict=True):
        assert all(torch.equal(p, q) for p, q in zip(x, y, strict=True))


def random_rollout(env, steps: int, frame, seed: int = 0) -> list[torch.Tensor]:
    """``steps`` auto-resetting steps of uniformly random actions (seeded); ``frame(out, td)`` of each step."""
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    frames = []
    for _ in range(steps):
        td.set((GROUP, "action"), torch.randint(0, env.info.max_actions, (env.batch_size[0], env.n_agents),
                                                generator=g))
        out, td = env.step_and_maybe_reset(td)
        frames.append(frame(out, td))
    return frames
