"""The MuJoCo quadrotor domain: flight, macro-actions, crashes, the detector, determinism, bad input."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from conftest import run_killed_in_checkpoint, smoke_config

from dectl import checkpoint
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import GROUP, make_env, pettingzoo_env
from envs.quadrotor.control import quat_to_matrix
from envs.quadrotor.detector import NoisyDetector
from envs.quadrotor.env import EAST, HOVER, NORTH, SOUTH, WEST, QuadrotorConfig, QuadrotorEnv
from runtime.config import validate
from runtime.run import run_experiment

CENTRE = 4  # of the 3 × 3 lattice


def quadrotor(num_envs=1, seed=0, **options):
    return make_env({"name": "quadrotor", **options}, num_envs=num_envs, seed=seed)


def start_at(env, cells, target):
    """Put every world's vehicles over ``cells`` and the target on ``target``."""
    B = env.batch_size[0]
    env.cell[:] = torch.tensor(cells)
    env.target[:] = target
    env.physics.place(np.arange(B), env.cell.numpy())
    env.physics.set_targets(env.target.numpy())


def test_hover_holds_altitude_for_five_seconds():
    worlds = QuadrotorConfig().worlds(2)
    assert worlds.hover_check(5.0, kick=0.0) < 1e-6
    assert worlds.hover_check(5.0, kick=0.5) < 0.1  # a 0.5 m/s, 1 rad/s kick is absorbed within 10 cm
    assert worlds.hover_check(5.0, kick=0.5, settle=2.0) < 0.005
    # from a tilted, spinning start, the vehicle holds its position in 3-D, level, for 5 s of simulated time
    worlds.place(np.arange(2), np.zeros((2, 2), dtype=int))
    goal = worlds.qpos[:, :3].copy()
    worlds.qpos[:, 3:] = [0.985, 0.12, -0.1, 0.1] / np.linalg.norm([0.985, 0.12, -0.1, 0.1])
    worlds.qvel[:, 3:] = [1.0, -1.0, 0.5]
    worst = 0.0
    for step in range(int(5.0 / worlds.dt)):
        worlds.control(goal)
        mujoco.mj_step(worlds.model, worlds.data)
        if step * worlds.dt >= 2.0:
            worst = max(worst, float(np.linalg.norm(worlds.qpos[:, :3] - goal, axis=1).max()))
    tilt = np.arccos(1 - 2 * (worlds.qpos[:, 4] ** 2 + worlds.qpos[:, 5] ** 2))
    assert worst < 0.02 and tilt.max() < 0.01


@pytest.mark.parametrize("n_agents", [1, 2])
def test_every_macro_action_reaches_its_waypoint_before_the_timeout(n_agents):
    env = quadrotor(n_agents=n_agents, flicker=0.0)
    cfg = env.config
    expected = {NORTH: (0.0, 1.0), SOUTH: (0.0, -1.0), WEST: (-1.0, 0.0), EAST: (1.0, 0.0), HOVER: (0.0, 0.0)}
    for action, (dx, dy) in expected.items():
        start_at(env, [[CENTRE] * n_agents], target=0)
        before = env.physics.poses()[0][0].copy()
        env._transition(torch.full((1, n_agents), action))
        epoch = env.last_epoch
        after = env.physics.poses()[0][0]
        assert epoch.reached.all() and not epoch.crashed.any()
        assert 0 < epoch.duration[0] < cfg.ma_timeout
        np.testing.assert_allclose(after[:, :2] - before[:, :2], np.tile([dx, dy], (n_agents, 1)) * cfg.spacing,
                                   atol=cfg.tolerance)
        if action == HOVER:
            assert epoch.duration[0] == pytest.approx(cfg.hover_time, abs=cfg.timestep)
        else:
            assert epoch.duration[0] > cfg.spacing / cfg.max_speed


def test_early_finishers_hover_and_the_epoch_ends_with_the_slowest():
    env = quadrotor(flicker=0.0)
    start_at(env, [[CENTRE, CENTRE]], target=0)
    env._transition(torch.tensor([[HOVER, EAST]]))
    hover_only = quadrotor(flicker=0.0)
    start_at(hover_only, [[CENTRE, CENTRE]], target=0)
    hover_only._transition(torch.tensor([[HOVER, HOVER]]))
    assert env.last_epoch.duration[0] > hover_only.last_epoch.duration[0]
    position = env.physics.poses()[0][0, 0]
    np.testing.assert_allclose(position, [1.5, 1.5, env.config.altitude], atol=0.02)  # still over the centre


def test_a_move_off_the_lattice_is_a_hover():
    env = quadrotor(flicker=0.0)
    start_at(env, [[0, 0]], target=8)
    env._transition(torch.tensor([[SOUTH, WEST]]))
    assert env.cell.tolist() == [[0, 0]]
    assert env.last_epoch.duration[0] == pytest.approx(env.config.hover_time, abs=env.config.timestep)


def test_capture_needs_every_vehicle_over_the_target_and_ends_the_episode():
    env = quadrotor(flicker=0.0)
    start_at(env, [[CENTRE, 5]], target=5)
    reward, terminated, success = env._transition(torch.tensor([[EAST, HOVER]]))
    assert reward.tolist() == [1.0] and terminated.all() and success.all()
    start_at(env, [[CENTRE, 5]], target=5)
    reward, terminated, success = env._transition(torch.tensor([[NORTH, HOVER]]))
    assert reward.tolist() == [0.0] and not terminated.any()


def test_capture_needs_the_vehicles_physically_over_the_target():
    env = quadrotor(flicker=0.0, ma_timeout=1.2, hover_time=0.5)
    start_at(env, [[CENTRE, 5]], target=5)
    env.physics.wind[0, 0] = -4.0  # a headwind holds vehicle 0 back: its move times out short of the waypoint
    reward, terminated, success = env._transition(torch.tensor([[EAST, HOVER]]))
    assert not env.last_epoch.reached[0, 0] and env.cell.tolist() == [[5, 5]]
    assert reward.tolist() == [0.0] and not success.any()


def test_a_crash_over_the_target_is_no_capture():
    env = quadrotor(flicker=0.0)
    start_at(env, [[5, 5]], target=5)
    env.physics.qpos[0, 3:] = [math.cos(math.radians(50)), math.sin(math.radians(50)), 0.0, 0.0]
    reward, terminated, success = env._transition(torch.tensor([[HOVER, HOVER]]))
    assert reward.tolist() == [-1.0] and not success.any() and terminated.all()


def test_vehicle_contact_crashes_both():
    env = quadrotor(flicker=0.0)
    start_at(env, [[CENTRE, CENTRE]], target=8)
    env.physics.qpos[1, 2] = env.physics.qpos[0, 2] + 0.05
    env._transition(torch.full((1, 2), HOVER))
    assert env.last_epoch.crashed.tolist() == [[True, True]]


def test_a_yawed_level_vehicle_is_not_tilted():
    env = quadrotor(flicker=0.0)
    start_at(env, [[CENTRE, 0]], target=8)
    env.physics.qpos[0, 3:] = [math.cos(math.radians(60)), 0.0, 0.0, math.sin(math.radians(60))]
    env._transition(torch.full((1, 2), HOVER))
    assert not env.last_epoch.crashed.any()


def test_a_fresh_episode_after_an_auto_reset_carries_fresh_step_entries():
    env = quadrotor(num_envs=2, flicker=0.0)
    td = env.reset()
    start_at(env, [[0, 1]] * 2, target=8)
    env.physics.qpos[0, 3:] = [math.cos(math.radians(50)), math.sin(math.radians(50)), 0.0, 0.0]
    td.set((GROUP, "action"), torch.full((2, 2), HOVER))
    out, carried = env.step_and_maybe_reset(td)
    assert out["next", "crashed"].view(-1).tolist() == [True, False]
    assert carried["crashed"].view(-1).tolist() == [False, False] and carried["is_init"].view(-1).tolist() == [True,
                                                                                                            False]
    assert carried["duration"].view(-1)[0] == 0 and carried["duration"].view(-1)[1] > 0


def test_forced_flip_is_a_crash_that_ends_the_episode_with_the_penalty():
    env = quadrotor(num_envs=2, flicker=0.0, crash_penalty=2.0)
    start_at(env, [[0, 1]], target=8)
    flipped = env.physics.qpos[0]  # world 0, vehicle 0: rolled 100°
    flipped[3:] = [math.cos(math.radians(50)), math.sin(math.radians(50)), 0.0, 0.0]
    reward, terminated, success = env._transition(torch.full((2, 2), HOVER))
    assert env.last_epoch.crashed.tolist() == [[True, False], [False, False]]
    assert reward.tolist() == [-2.0, 0.0] and terminated.tolist() == [True, False] and not success.any()
    assert env.step_values(False)["crashed"].tolist() == [True, False]


def test_ground_contact_is_a_crash():
    env = quadrotor(flicker=0.0)
    start_at(env, [[0, 1]], target=8)
    env.physics.qpos[1, 2] = 0.03  # vehicle 1 on the ground
    env._transition(torch.full((1, 2), HOVER))
    assert env.last_epoch.crashed.tolist() == [[False, True]]


def test_detector_miss_and_confusion_rates_match_their_parameters():
    cells, flicker, confusion, N = 9, 0.3, 0.2, 400_000
    g = torch.Generator().manual_seed(0)
    true = torch.randint(0, cells, (N, 1), generator=g)
    reported = NoisyDetector(cells, flicker, confusion).observe(true, lambda *s: torch.rand(s, generator=g))
    missed = reported == cells
    seen = ~missed
    wrong = (reported != true) & seen
    assert abs(missed.float().mean() - flicker) < 4 * math.sqrt(flicker * (1 - flicker) / N)
    p_wrong = wrong.sum() / seen.sum()
    assert abs(p_wrong - confusion) < 4 * math.sqrt(confusion * (1 - confusion) / seen.sum())
    offset = ((reported - true) % cells)[wrong]  # wrong reports are uniform over the other cells
    counts = torch.bincount(offset, minlength=cells)[1:].float()
    assert counts.min() > 0 and (counts.max() - counts.min()) / counts.mean() < 0.05


def test_environment_observations_go_through_the_detector():
    env = quadrotor(num_envs=256, flicker=0.5, confusion=0.0)
    obs = env.reset().get((GROUP, "observation"))
    missed = (obs[..., 2:] == -1).all(-1)
    assert abs(missed.float().mean() - 0.5) < 0.05
    index = env.reset().get((GROUP, "observation_index"))  # own cell + 9 · reported cell (9: missed)
    assert ((index % 9) == env.cell).all() and (index // 9).max() <= 9


def run(env, actions):
    td = env.reset()
    frames = []
    for action in actions:
        td.set((GROUP, "action"), action)
        out, td = env.step_and_maybe_reset(td)
        frames.append(out["next"].clone())
    return frames, env.physics.qpos.copy()


def test_determinism_under_a_seed():
    g = torch.Generator().manual_seed(1)
    actions = [torch.randint(0, 5, (3, 2), generator=g) for _ in range(6)]
    (a, qa), (b, qb) = run(quadrotor(3, seed=7, wind=0.3), actions), run(quadrotor(3, seed=7, wind=0.3), actions)
    (c, _) = run(quadrotor(3, seed=8, wind=0.3), actions)
    assert all((x == y).all() for x, y in zip(a, b, strict=True)) and np.array_equal(qa, qb)
    assert not all((x == y).all() for x, y in zip(a, c, strict=True))


def test_a_world_flies_the_same_whatever_the_others_do():
    single, batch = quadrotor(1, flicker=0.0), quadrotor(3, flicker=0.0)
    start_at(single, [[CENTRE, 0]], target=8)
    start_at(batch, [[CENTRE, 0]] * 3, target=8)
    single._transition(torch.tensor([[EAST, NORTH]]))
    batch._transition(torch.tensor([[EAST, NORTH], [HOVER, HOVER], [WEST, EAST]]))
    np.testing.assert_allclose(single.physics.poses()[0][0], batch.physics.poses()[0][0], atol=1e-9)
    assert single.last_epoch.duration[0] == batch.last_epoch.duration[0]


def test_an_early_finishing_world_is_frozen_while_a_slower_one_flies():
    single, batch = quadrotor(1, flicker=0.0), quadrotor(2, flicker=0.0)
    start_at(single, [[CENTRE, CENTRE]], target=8)
    start_at(batch, [[CENTRE, CENTRE]] * 2, target=8)
    batch.physics.wind[2:, 0] = 2.0  # world 1 flies west into a headwind: it finishes last
    single._transition(torch.tensor([[EAST, NORTH]]))
    batch._transition(torch.tensor([[EAST, NORTH], [WEST, WEST]]))
    assert batch.last_epoch.duration[1] > batch.last_epoch.duration[0]
    np.testing.assert_array_equal(single.physics.qpos, batch.physics.qpos[:2])
    np.testing.assert_array_equal(single.physics.qvel, batch.physics.qvel[:2])
    assert single.last_epoch.duration[0] == batch.last_epoch.duration[0]


def test_wrench_actuation_flies_like_the_mjcf_thrust_motors():
    cfg = QuadrotorConfig()
    paths = []
    for actuation in ("forces", "motors"):
        worlds = cfg.worlds(1, actuation=actuation)
        worlds.place(np.zeros(1, int), np.array([[0, 0]]))
        epoch = worlds.fly(worlds.waypoints(np.zeros(1, int), np.array([[4, 1]])), np.zeros((1, 2), bool), 6.0)
        paths.append((worlds.qpos.copy(), epoch.duration[0]))
    assert worlds.model.nu == 8  # the MJCF's four motors per vehicle
    np.testing.assert_allclose(paths[0][0], paths[1][0], atol=1e-4)  # summation order only
    assert paths[0][1] == paths[1][1]


def test_wrench_and_motors_agree_step_by_step_after_a_3d_kick():
    """Frame conventions: from a tilted vehicle spinning about all three axes, five physics steps with the body wrench
    equal five with the MJCF motors (torque rotated to the world frame, body-frame rates into the controller)."""
    states = []
    for actuation in ("forces", "motors"):
        worlds = QuadrotorConfig(n_agents=1).worlds(1, actuation=actuation)
        worlds.place(np.zeros(1, int), np.zeros((1, 1), int))
        q = np.array([0.95, 0.2, -0.15, 0.1])
        worlds.qpos[0, 3:] = q / np.linalg.norm(q)
        worlds.qvel[0, 3:] = [1.5, -2.0, 3.0]
        goal = worlds.waypoints(np.zeros(1, int), np.ones((1, 1), int)).reshape(-1, 3)
        for _ in range(5):
            worlds.control(goal)
            mujoco.mj_step(worlds.model, worlds.data)
        states.append(worlds.data.qvel.copy())
    np.testing.assert_allclose(states[0], states[1], atol=1e-9)


def test_the_controller_damps_body_frame_rates():
    """On a pitched vehicle, adding a body roll rate changes the commanded body torque by −k_rate·J·x̂ only."""
    cfg = QuadrotorConfig(n_agents=1)
    worlds = cfg.worlds(1)
    torques = []
    for rate in (0.0, 1.0):
        worlds.place(np.zeros(1, int), np.zeros((1, 1), int))
        worlds.qpos[0, 3:] = [math.cos(0.2), 0.0, math.sin(0.2), 0.0]  # pitched 0.4 rad
        worlds.qvel[0, 3:] = [rate, 0.0, 0.0]
        worlds.control(worlds.qpos[:, :3].copy())
        R = quat_to_matrix(worlds.qpos[:, 3:])[0]
        torques.append(R.T @ worlds.data.xfrc_applied[worlds.bodies[0], 3:])
    np.testing.assert_allclose(torques[1] - torques[0], -cfg.rate_gain * worlds.controller.J[:, 0], atol=2e-3)


def test_wind_is_drawn_per_vehicle_only_when_asked():
    calm, windy = quadrotor(flicker=0.0), quadrotor(flicker=0.0, wind=1.5, seed=3)
    assert np.abs(windy.physics.wind).max() > 0 and not np.abs(calm.physics.wind).any()


@pytest.mark.parametrize("options,match", [
    ({"n_agents": 0}, "n_agents must be ≥ 1"),
    ({"rows": 1}, "at least 2 × 2"),
    ({"cols": 1, "rows": 4}, "at least 2 × 2"),
    ({"spacing": 20.0}, "cannot reach the neighbouring waypoint"),
    ({"altitude": 0.2}, "outside the 0.5–30 m"),
    ({"n_agents": 3, "altitude": 29.0}, "outside the 0.5–30 m"),
    ({"timestep": 0.08}, "cannot stabilise hover"),
    ({"layer_gap": 0.1}, "layer_gap"),
    ({"spacing": 0.2}, "twice"),
    ({"crash_tilt": 0.3}, "must exceed the controller's commanded tilt limit"),
    ({"tolerance": 0.001}, "tighter than the hover"),
    ({"wind": 50.0}, "horizontal force the controller may command"),
])
def test_bad_configs_are_refused_in_one_sentence(options, match):
    with pytest.raises(ConfigError, match=match) as err:
        quadrotor(**options)
    assert str(err.value).count(". ") == 0


def test_rerun_logs_vehicle_poses_per_physics_step(tmp_path, monkeypatch):
    import rerun as rr

    logged_rotations, log, replay = [], rr.log, QuadrotorEnv.replay

    def recorded_replay(self):  # the quaternions the environment hands to the logger, in order
        epochs = replay(self)
        expected.extend(q for epoch in epochs for q in epoch["quaternion"][:, 0, 0])
        return epochs

    def spy(path, entity, *args, **kwargs):
        if path.endswith("episode_0/quadrotor_0") and isinstance(entity, rr.Transform3D):
            logged_rotations.append((expected[len(logged_rotations)],
                                     entity.quaternion.as_arrow_array().to_pylist()[0]))
        return log(path, entity, *args, **kwargs)

    expected = []
    monkeypatch.setattr(QuadrotorEnv, "replay", recorded_replay)
    monkeypatch.setattr(rr, "log", spy)
    cfg = {**smoke_config({"name": "quadrotor", "horizon": 3}, {"name": "random"}, frames=8, eval_every=8,
                          eval_episodes=2), "logger": {"name": "rerun"}}
    run_experiment(validate(cfg), tmp_path)
    rerun = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")
    printed = subprocess.run([rerun, "rrd", "print", "-v", str(tmp_path / "run.rrd")], capture_output=True,
                             text=True, timeout=60).stdout
    assert logged_rotations, "Transform3D logged"
    for wxyz, xyzw in logged_rotations:  # MuJoCo's w-first quaternion, in rerun's xyzw order
        np.testing.assert_allclose(xyzw, [*wxyz[1:], wxyz[0]], atol=1e-6)
    for entity in ("quadrotor_0", "quadrotor_1/body", "lattice", "waypoints", "target"):
        assert f"eval/frames_0/episode_0/{entity}" in printed
    rows = [int(line.split(" with ")[1].split()[0]) for line in printed.splitlines()
            if line.endswith("quadrotor_0@Transform3D:translation]")]
    assert sum(rows) > 50  # poses at every physics step, not once per decision epoch


@pytest.mark.slow
def test_camera_frames_only_where_a_gl_backend_is_set():
    env = quadrotor()
    if "MUJOCO_GL" not in os.environ:
        assert env.render_frame() is None
    code = ("from envs import make_env; f = make_env({'name': 'quadrotor'}).render_frame(); "
            "print('none' if f is None else f'{f.shape[0]} {f.shape[1]} {f.std():.1f}')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "MUJOCO_GL": "egl"}, cwd=Path(__file__).parents[1])
    out = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "none"
    if out == "none":
        pytest.skip("no EGL backend on this machine")
    height, width, std = out.split()
    assert (int(height), int(width)) == (240, 320) and float(std) > 1.0


def test_pettingzoo_view_reports_epoch_duration_and_crashes():
    env = pettingzoo_env("quadrotor", flicker=0.0)
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step({a: HOVER for a in env.agents})
    info = infos["agent_0"]
    assert info["duration"] == pytest.approx(1.0, abs=0.011) and info["crashed"] is False
    assert set(rewards) == {"agent_0", "agent_1"}


@pytest.mark.slow
def test_a_killed_run_resumes_mid_episode_to_the_uninterrupted_run(tmp_path, monkeypatch):
    """A Dec-HDRQN run killed inside a checkpoint (physics state saved as tensors, loaded weights-only) resumes to
    exactly the rows and final state of the uninterrupted run. (Resets re-place vehicles exactly, so a run-level
    test forgives a lost mid-flight state; test_episode_state_round_trips[quadrotor] pins that one.)"""
    env = {"name": "quadrotor", "timestep": 0.02, "hover_time": 0.4, "spacing": 1.0, "horizon": 8, "wind": 0.5}
    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 4, "buffer_episodes": 8, "warmup_episodes": 2,
            "updates_per_frame": 0.05, "target_update_every": 5}
    exp = validate(smoke_config(env, algo, frames=240, eval_every=80, eval_episodes=2, checkpoint_every=80))
    run_experiment(exp, tmp_path / "whole")
    run_killed_in_checkpoint(exp, tmp_path / "split", monkeypatch)
    run_experiment(exp, tmp_path / "split", resume=True)
    rows = [read_metrics(tmp_path / d / "metrics.csv") for d in ("whole", "split")]
    strip = [[{k: v for k, v in r.items() if k != "wall_time_s" and v == v} for r in table] for table in rows]
    assert strip[0] == strip[1] and len(strip[0]) == 4
    physics = [checkpoint.load(tmp_path / d / "checkpoints" / "last.pt")["procedure"]["env"]["physics"]
               for d in ("whole", "split")]
    assert all(torch.equal(physics[0][key], physics[1][key]) for key in ("qpos", "qvel", "wind"))
