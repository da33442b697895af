"""Cooperative driving on highway-env: the PettingZoo view, each car's own reward, episode ends, the batched domains,
their worker processes (cleaned up on exit, on a worker's exception, on SIGINT and when a worker dies), resume,
replays, videos and bad input."""

from __future__ import annotations

import copy
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import torch
from conftest import ROOT, run_cli, run_killed_in_checkpoint, smoke_config
from pettingzoo.test import parallel_api_test, parallel_seed_test

from dectl import checkpoint
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from envs.highway.parallel_env import MULTI_VEHICLE, HighwayParallelEnv
from envs.workers import ProcessWorkers, WorkerError
from runtime.config import validate
from runtime.run import run_experiment

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
INTERSECTION = {"name": "intersection", "duration": 4, "initial_vehicles": 3, "num_workers": 0}


def small_env(scenario: str, n: int = 2, **kwargs) -> HighwayParallelEnv:
    traffic = {"initial_vehicle_count": 4} if scenario == "intersection" else {"vehicles_count": 8}
    return HighwayParallelEnv(scenario, n, traffic=traffic, **kwargs)


def crash_into_traffic(env: HighwayParallelEnv, car: int) -> None:
    """Put a traffic vehicle onto controlled car ``car`` (which stays on its lane): the next step's collision check
    crashes both."""
    u = env.env.unwrapped
    vehicle = env.vehicles[car]
    other = next(v for v in u.road.vehicles if all(v is not c for c in env.vehicles))
    other.position = vehicle.position.copy()
    other.heading = vehicle.heading


@pytest.mark.parametrize("scenario", ["intersection", "highway-fast"])
def test_the_view_passes_pettingzoos_api_and_seed_tests(scenario):
    parallel_api_test(small_env(scenario), num_cycles=15)
    parallel_seed_test(lambda: small_env(scenario), num_cycles=10)


@pytest.mark.parametrize("scenario", ["intersection", "highway-fast"])
def test_a_crashed_car_alone_loses_reward_and_the_crash_ends_the_episode(scenario):
    env = small_env(scenario)
    env.reset(seed=3)
    idle = {"intersection": 1, "highway-fast": 1}[scenario]
    env.step({a: idle for a in env.agents})
    crash_into_traffic(env, 1)  # the second car: highway-env's own highway reward looks at the first only
    _, rewards, terms, truncs, infos = env.step({a: idle for a in env.agents})
    assert infos["car_1"]["crashed"] and not infos["car_0"]["crashed"]
    assert rewards["car_1"] < rewards["car_0"]
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    u = env.env.unwrapped
    if scenario == "intersection":  # the per-car reward is highway-env's own for that car
        assert rewards["car_1"] == pytest.approx(u._agent_reward(None, env.vehicles[1]))
        assert rewards["car_1"] <= u.config["collision_reward"] + u.config["high_speed_reward"]
    else:  # highway-env's reward still scores car_0 alone, and ends nothing
        assert rewards["car_0"] == pytest.approx(u._reward((idle, idle)))
        assert not u._is_terminated()


def test_highway_rewards_reproduce_highway_envs_own_for_the_first_car():
    env = small_env("highway-fast")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        joint = tuple(int(a) for a in rng.integers(0, 5, 2))
        _, rewards, _, _, _ = env.step(dict(zip(env.agents, joint, strict=True)))
        assert rewards["car_0"] == pytest.approx(env.env.unwrapped._reward(joint))
        if not env.agents:
            env.reset()


def test_an_episode_lasts_its_duration_in_decisions():
    env = HighwayParallelEnv("highway-fast", 1, duration=2, policy_frequency=3, traffic={"vehicles_count": 0})
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terms, truncs, _ = env.step({"car_0": 1})
        steps += 1
    assert steps == env.horizon == 6 and all(truncs.values()) and not any(terms.values())


def test_an_arrived_car_earns_once_and_nothing_after():
    env = small_env("intersection")
    env.reset(seed=0)
    after_arrival, arrivals = [], 0
    arrived = {a: False for a in env.possible_agents}
    for _ in range(200):
        _, rewards, _, _, infos = env.step({a: 2 for a in env.agents})  # always FASTER
        for agent in env.possible_agents:
            if arrived[agent]:
                after_arrival.append(rewards[agent])
            elif infos[agent]["arrived"]:
                arrivals += 1
                assert rewards[agent] == env.env.unwrapped.config["arrived_reward"]
            arrived[agent] = infos[agent]["arrived"]
        if not env.agents:
            if all(infos[a]["arrived"] for a in env.possible_agents):
                assert all(infos[a]["success"] for a in env.possible_agents)
            env.reset()
            arrived = {a: False for a in env.possible_agents}
        if arrivals >= 2 and len(after_arrival) >= 2:
            break
    assert arrivals >= 2 and len(after_arrival) >= 2
    assert all(r == 0.0 for r in after_arrival)


def test_the_batched_domain_carries_team_reward_crashes_and_speed():
    env = make_env(INTERSECTION, num_envs=3, seed=1)
    try:
        td = env.reset()
        assert env.info.name == "intersection" and env.info.n_actions == (3, 3) and env.horizon == 4
        raw = env.groups[0].raw
        crash_into_traffic(raw[1], 0)
        td["agents", "action"] = torch.ones(3, 2, dtype=torch.long)
        nxt = env.step(td)["next"]
        assert nxt["crashed"].view(-1).tolist() == [False, True, False]
        assert nxt["done"].view(-1).tolist() == [False, True, False]
        assert (nxt["speed"] > 0).all()
        own = [raw[1].vehicle_rewards((1, 1))[i] for i in range(2)]
        assert nxt["agents", "reward"][1, 0, 0].item() == pytest.approx(sum(own) / 2, abs=1e-5)
        td = env.reset()
        crash_into_traffic(raw[2], 1)
        td["agents", "action"] = torch.ones(3, 2, dtype=torch.long)
        out, td = env.step_and_maybe_reset(td)
        assert out["next", "crashed"].view(-1).tolist() == [False, False, True]
        assert td["crashed"].view(-1).tolist() == [False, False, False], "a restarted episode starts uncrashed"
        assert td["speed"][2].item() == 0.0
    finally:
        env.close()


@pytest.mark.slow
def test_copies_play_the_same_episodes_in_workers_and_in_process():
    def play(workers):
        env = make_env({**INTERSECTION, "num_workers": workers}, num_envs=3, seed=4)
        try:
            td, g, seen = env.reset(), torch.Generator().manual_seed(0), []
            for _ in range(10):
                td["agents", "action"] = torch.randint(0, 3, (3, 2), generator=g)
                out, td = env.step_and_maybe_reset(td)
                seen.append(out["next", "agents", "observation"].clone())
            return torch.stack(seen)
        finally:
            env.close()

    assert torch.equal(play(0), play(2))


def _alive(pids):
    return [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]


def test_workers_end_on_close_and_a_workers_exception_reaches_the_parent():
    env = make_env({**INTERSECTION, "num_workers": 2}, num_envs=2, seed=0)
    pids = env.pids
    assert len(_alive(pids)) == 2
    env.reset()
    with pytest.raises(WorkerError, match=r"worker 1 .*failed:(.|\n)*outside its Discrete\(3\) action space"):
        env._call("step", [[[[0, 0]]], [[[7, 0]]]])
    with pytest.raises(WorkerError, match=r"worker 0 .*failed"):
        env._call("step", [[[[7, 0]]], [[[0, 0]]]])
    results = env._call("step", [[[[0, 0]]], [[[0, 0]]]])  # every answer was read: the pipes are still in step
    assert [r[0].shape for r in results] == [(1, 2, 35), (1, 2, 35)]
    env.close()
    assert _alive(pids) == []


class _Hangs:
    def ping(self):
        return os.getpid()

    def close(self):
        time.sleep(60)


def test_close_ends_a_worker_that_does_not_answer():
    workers = ProcessWorkers(_Hangs, [()], name="test")
    pid = workers.call("ping", [()])[0]
    start = time.time()
    workers.close(timeout=0.5)
    assert time.time() - start < 5 and _alive([pid]) == []


ORPHAN = """
import os, sys, time
sys.path.insert(0, {root!r}); sys.path.insert(0, {tests!r})
from envs.workers import ProcessWorkers
from test_highway import _Hangs
workers = ProcessWorkers(_Hangs, [(), ()], name="orphan")
print(*workers.call("ping", [(), ()]), flush=True)
time.sleep(60)
"""


@pytest.mark.slow
def test_workers_exit_when_their_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(ORPHAN.format(root=str(ROOT), tests=str(ROOT / "tests")))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(_alive(pids)) == 2
    proc.kill()
    proc.wait()
    deadline = time.time() + 10
    while _alive(pids) and time.time() < deadline:
        time.sleep(0.2)
    assert _alive(pids) == []


def _session_processes(sid: int) -> list[psutil.Process]:
    out = []
    for proc in psutil.process_iter(["pid"]):
        try:
            if os.getsid(proc.pid) == sid and proc.status() != psutil.STATUS_ZOMBIE:
                out.append(proc)
        except (ProcessLookupError, psutil.Error, PermissionError):
            pass
    return out


def _start_run(tmp_path, *args):
    """The CLI run in its own session, its output in ``tmp_path/out.txt`` (a file: waiting for the run is then
    waiting for its process, not for every process that holds its output open)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests"), "PYTHONWARNINGS": "ignore"}
    out = open(tmp_path / "out.txt", "w")  # noqa: SIM115 - the child writes it; read after it ends
    return subprocess.Popen(
        [sys.executable, str(ROOT / "experiments" / "run.py"), "algo=dec_hdrqn", "env=intersection",
         "env.num_workers=2", "env.duration=4", "env.initial_vehicles=3", "algo.num_envs=4",
         "algo.warmup_episodes=2", "algo.batch_size=4", "budget.frames=100000", "budget.eval_episodes=4",
         "budget.eval_every=40", "budget.checkpoint_every=40", "budget.progress=false", "hydra.run.dir=run", *args],
        cwd=tmp_path, env=env, start_new_session=True, stdout=out, stderr=subprocess.STDOUT, text=True,
        # a terminal's Ctrl-C handling: a test worker may ignore SIGINT, which its children would inherit
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _kill_session(proc) -> None:
    """Whatever the test's outcome, nothing of the run outlives it."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _wait_for_exit(proc, tmp_path, timeout: float = 120) -> str:
    """Wait for the run to exit and for every process of its session to be gone; the run's output."""
    proc.wait(timeout=timeout)
    deadline = time.time() + 20
    while _session_processes(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    return (tmp_path / "out.txt").read_text()


def _wait_for_checkpoint(proc, run: Path, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while not (run / "checkpoints" / "last.pt").is_file():
        assert proc.poll() is None, (run.parent / "out.txt").read_text()
        assert time.time() < deadline, "no checkpoint written"
        time.sleep(0.5)
    time.sleep(0.5)


@pytest.mark.slow
def test_sigint_stops_the_run_and_leaves_no_process_behind(tmp_path):
    proc = _start_run(tmp_path)
    try:
        _wait_for_checkpoint(proc, tmp_path / "run")
        workers = [p for p in _session_processes(proc.pid) if p.pid != proc.pid]
        assert len(workers) >= 4, "two workers for training, two for evaluation"
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole foreground process group
        output = _wait_for_exit(proc, tmp_path)
        assert "Process dectl-" not in output, "a worker was interrupted instead of closed by the run"
        assert "KeyboardInterrupt" in output
        assert _session_processes(proc.pid) == []
    finally:
        _kill_session(proc)
    checkpoint.load(tmp_path / "run" / "checkpoints" / "last.pt")


@pytest.mark.slow
def test_a_worker_that_dies_stops_the_run_with_its_error_and_the_checkpoint_intact(tmp_path):
    proc = _start_run(tmp_path)
    run = tmp_path / "run"
    try:
        _wait_for_checkpoint(proc, run)
        workers = psutil.Process(proc.pid).children()
        assert workers
        workers[0].kill()
        output = _wait_for_exit(proc, tmp_path)
        assert proc.returncode != 0
        assert "died (exit code -9)" in output
        state = checkpoint.load(run / "checkpoints" / "last.pt")
        assert state["procedure"]["counters"]["frames"] > 0
        assert _session_processes(proc.pid) == []
    finally:
        _kill_session(proc)


@pytest.mark.slow
def test_resume_restores_the_learner_and_starts_new_seeded_episodes(tmp_path, monkeypatch):
    algo = {"name": "dec_hdrqn", "num_envs": 4, "warmup_episodes": 2, "batch_size": 4, "updates_per_frame": 0.1}
    exp = validate(smoke_config(INTERSECTION, algo, frames=160, eval_every=80, checkpoint_every=40, eval_episodes=2))
    run_killed_in_checkpoint(exp, tmp_path / "a", monkeypatch, which=2)
    saved = checkpoint.load(tmp_path / "a" / "checkpoints" / "last.pt")["procedure"]
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    loaded = {}
    from runtime.training import TrainingLoop

    load = TrainingLoop._load

    def spy(self, state):
        load(self, state)
        loaded["state"] = copy.deepcopy(self.algo.state_dict())

    from envs.highway.domain import DrivingBatch

    salts, restart = [], DrivingBatch.restart_episodes

    def restarted(self, salt):
        salts.append(salt)
        return restart(self, salt)

    monkeypatch.setattr(TrainingLoop, "_load", spy)
    monkeypatch.setattr(DrivingBatch, "restart_episodes", restarted)
    run_experiment(exp, tmp_path / "a", resume=True)
    assert salts == [saved["counters"]["frames"]], "new episodes, seeded by the checkpoint"
    for part in ("loss", "buffer", "optimizer", "rngs"):  # the learner, its buffer and generators come back exactly
        assert_same(loaded["state"][part], saved["algo"][part])
    run_experiment(exp, tmp_path / "b", resume=True)
    rows_a, rows_b = read_metrics(tmp_path / "a" / "metrics.csv"), read_metrics(tmp_path / "b" / "metrics.csv")
    assert [r["frames"] for r in rows_a] == [0, 80, 160]
    same = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    np.testing.assert_equal(same(rows_a), same(rows_b))  # two resumes of one checkpoint: the same run


def assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b)
    else:
        assert a == b


def test_resumed_episodes_are_new_episodes():
    env = make_env(INTERSECTION, num_envs=2, seed=5)
    try:
        first = env.reset()["agents", "observation"].clone()
        env.restart_episodes(80)
        again = env.reset()["agents", "observation"]
        assert not torch.equal(first, again)
        env.restart_episodes(80)
        assert torch.equal(again, env.reset()["agents", "observation"])
        env.restart_episodes(120)
        assert not torch.equal(again, env.reset()["agents", "observation"])
    finally:
        env.close()


@pytest.mark.slow
def test_rerun_replays_the_road_scene_to_each_episodes_last_step(tmp_path, monkeypatch):
    import rerun as rr

    import runtime.loggers as loggers

    logged, boxes, log, vehicle_boxes = [], [], rr.log, loggers.vehicle_boxes

    def boxes_of(scene):
        boxes.append(scene)
        return vehicle_boxes(scene)

    def spy(path, entity, *args, **kwargs):
        if path.endswith("/vehicles"):
            logged.append((path, entity.strips.as_arrow_array().to_pylist(), entity.labels.as_arrow_array().to_pylist(),
                           boxes[-1]))
        return log(path, entity, *args, **kwargs)

    monkeypatch.setattr(loggers, "vehicle_boxes", boxes_of)
    monkeypatch.setattr(rr, "log", spy)
    cfg = {**smoke_config(INTERSECTION, {"name": "constant", "action": 2, "num_envs": 2}, frames=4, eval_every=4,
                          eval_episodes=1), "logger": {"name": "rerun"}}
    run_experiment(validate(cfg), tmp_path)
    first = read_metrics(tmp_path / "metrics.csv")[0]
    steps = [entry for entry in logged if entry[0] == "eval/frames_0/episode_0/vehicles"]
    assert len(steps) == first["eval_length"] + 1, "every decision step, and the state the last one led to"
    for _, strips, labels, scene in logged:
        assert labels == [f"car_{c}" if c >= 0 else "" for c in scene["car"].tolist()]
        assert {"car_0", "car_1"} <= set(labels)
        corners = np.array(strips)  # [N, 5, 2]: a closed outline per vehicle
        np.testing.assert_allclose(corners[:, 0], corners[:, 4])
        np.testing.assert_allclose(corners[:, :4].mean(1), scene["position"], atol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(corners[:, 0] - corners[:, 1], axis=-1), scene["length"], rtol=1e-5)
        front = (corners[:, 0] + corners[:, 3]) / 2 - scene["position"]  # the front edge lies along the heading
        np.testing.assert_allclose(np.arctan2(front[:, 1], front[:, 0]),
                                   np.angle(np.exp(1j * scene["heading"])), atol=1e-4)
    rerun = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")
    printed = subprocess.run([rerun, "rrd", "print", "-v", str(tmp_path / "run.rrd")], capture_output=True,
                             text=True, timeout=60).stdout
    for entity in ("lanes", "vehicles", "headings"):
        assert f"eval/frames_0/episode_0/{entity}" in printed


@pytest.mark.slow
def test_evaluate_records_a_video_of_the_trained_policy(tmp_path):
    from omegaconf import OmegaConf
    from PIL import Image, ImageSequence

    cfg = smoke_config(INTERSECTION, {"name": "constant", "action": 2, "num_envs": 2}, frames=4, eval_every=4,
                       eval_episodes=2)
    run_experiment(validate(cfg), tmp_path / "run")
    (tmp_path / "run" / ".hydra").mkdir()
    OmegaConf.save(cfg, tmp_path / "run" / ".hydra" / "config.yaml")  # what Hydra writes for a CLI run
    proc = run_cli("evaluate.py", "run", "--video", "policy.gif", "--video-episodes", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    suffixes = [".gif"] + ([".mp4"] if shutil.which("ffmpeg") else [])
    if ".mp4" in suffixes:
        sys.path.insert(0, str(ROOT / "experiments"))
        from evaluate import record_video

        record_video(tmp_path / "run", tmp_path / "policy.mp4", episodes=1)
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(tmp_path / "policy.gif"))]
    assert len(frames) >= 4 and all(f.mean() > 20 for f in frames)  # the road, not a blank surface
    assert len({f.tobytes() for f in frames}) == len(frames)  # the cars move
    if ".mp4" in suffixes:
        assert (tmp_path / "policy.mp4").stat().st_size > 1000


@pytest.mark.parametrize("env,message", [
    ({"name": "intersection", "scenario": "city"}, "unknown scenario 'city'"),
    ({"name": "highway", "scenario": "merge"}, "'merge' creates one ego vehicle only.*" + ", ".join(MULTI_VEHICLE)),
    ({"name": "highway", "scenario": "intersection"}, "env=highway drives highway or highway-fast"),
    ({"name": "intersection", "n_agents": 0}, "env.n_agents=0 must be at least 1"),
    ({"name": "highway", "features": ["presence", "speed"]}, "'speed' is not a normalised Kinematics feature"),
    ({"name": "highway", "features": ["x", "heading"]}, "'heading' is not a normalised Kinematics feature"),
    ({"name": "intersection", "extra": {"controlled_vehicles": 3}}, "extra.controlled_vehicles is set by the adapter"),
    ({"name": "highway", "extra": {"lane_count": 3}}, "extra.lane_count is not a highway-env option of 'highway-fast'"),
    ({"name": "intersection", "policy_frequency": 5, "simulation_frequency": 2}, "must be at least"),
])
def test_bad_driving_configs_are_refused_in_one_sentence(env, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config(env, {"name": "random"}))


def test_tabular_learners_and_a_constant_outside_the_actions_are_refused():
    with pytest.raises(ConfigError, match="needs discrete observations"):
        validate(smoke_config(INTERSECTION, {"name": "iql"}))
    with pytest.raises(ConfigError, match=r"algo.action=3 is outside an agent's actions"):
        validate(smoke_config(INTERSECTION, {"name": "constant", "action": 3}))
