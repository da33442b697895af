"""The environment contract every batched domain honours (docs/ARCHITECTURE.md data format, docs/SPEC.md §2)."""

from __future__ import annotations

import pytest
import torch
from conftest import DEVICES, SIMULATORS, env_test_config
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs

from envs import ENVS, GROUP, env_names, make_env

CONFIGS = [env_test_config(n) for n in ENVS] + [
    {"name": "mast", "one_hot": True, "wrap": True, "target_avoids_agents": True},
    {"name": "mamt", "n_agents": 3, "grid": 5},
    {"name": "repeated_game", "preset": "climbing"},
    {"name": "room", "n_agents": 4},
    {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "mast", "grid": 3}, "horizon": 12,
     "adapter": "torchrl"},
]
IDS = [str(sorted(c.items())) for c in CONFIGS]
CONFIGS = [pytest.param(c, marks=pytest.mark.slow) if c["name"] in SIMULATORS[1:] else c for c in CONFIGS]
"""Every registered environment (the driving domains' cells are slow: highway-env steps a few dozen times a
second), plus variants of the grid domains and TorchRL's own PettingZoo wrapper."""


def random_actions(env, generator=None):
    n = torch.tensor(env.info.n_actions, device=env.device)
    u = torch.rand(env.batch_size[0], env.n_agents, generator=generator, device=env.device)
    return (u * n).long()


def rollout(env, steps: int, seed: int = 0):
    g = torch.Generator(device=env.device).manual_seed(seed)
    td = env.reset()
    frames = []
    for _ in range(steps):
        td.set((GROUP, "action"), random_actions(env, g))
        out, td = env.step_and_maybe_reset(td)
        frames.append(out)
    return torch.stack(frames, 1)  # [B, T]


@pytest.mark.parametrize("config", CONFIGS, ids=IDS)
def test_specs_match_data(config):
    check_env_specs(make_env(config, num_envs=7, seed=0))


@pytest.mark.parametrize("config", CONFIGS, ids=IDS)
def test_layout_is_canonical(config):
    env = make_env(config, num_envs=5, seed=0)
    out = rollout(env, 3)
    n = env.n_agents
    assert out.get((GROUP, "observation")).shape[:3] == (5, 3, n)
    assert out.get((GROUP, "action")).shape == (5, 3, n)
    assert out.get(("next", GROUP, "reward")).shape == (5, 3, n, 1)
    for key in ("done", "terminated", "truncated"):
        assert out.get(("next", key)).shape == (5, 3, 1)
        assert torch.equal(out.get(("next", GROUP, key)), out.get(("next", key)).unsqueeze(2).expand(5, 3, n, 1))
    reward = out.get(("next", GROUP, "reward"))
    assert torch.equal(reward, reward[:, :, :1].expand_as(reward)), "the team reward is repeated per agent"


@pytest.mark.parametrize("config", CONFIGS, ids=IDS)
def test_seeding_is_reproducible(config):
    copies = 2 if config["name"] in SIMULATORS else 6  # a simulator steps slowly: two copies, past one reset
    a_env, b_env = make_env(config, num_envs=copies, seed=3), make_env(config, num_envs=copies, seed=3)
    steps = a_env.horizon + 2 if config["name"] in SIMULATORS else 40
    a, b = rollout(a_env, steps), rollout(b_env, steps)
    assert (a == b).all()


@pytest.mark.parametrize("name", ["mast", "mamt"])
def test_different_seeds_differ(name):
    a = rollout(make_env({"name": name}, num_envs=6, seed=1), 20)
    b = rollout(make_env({"name": name}, num_envs=6, seed=2), 20)
    assert not torch.equal(a.get((GROUP, "observation")), b.get((GROUP, "observation")))


@pytest.mark.parametrize("config", CONFIGS, ids=IDS)
def test_auto_reset_starts_fresh_episodes(config):
    copies = 4 if config["name"] in SIMULATORS else 16
    env = make_env(config, num_envs=copies, seed=0)
    out = rollout(env, 3 * env.horizon)
    done = out.get(("next", "done")).squeeze(-1)
    assert done.any(), "episodes end within three horizons"
    # the step after a done starts at t=0: its "next" can only be done again after a full new episode
    lengths = []
    for b in range(copies):
        ends = done[b].nonzero().squeeze(-1).tolist()
        lengths += [j - i for i, j in zip([-1] + ends, ends, strict=False)]
    assert max(lengths) <= env.horizon
    # after an auto-reset the root observation is a fresh start, and no done flag is carried over
    root_done = out.get("done").squeeze(-1)
    assert not root_done.any()


def test_fused_reset_matches_torchrl_reset_semantics():
    """Where an episode ends, the next root observation is an initial one; elsewhere it is the "next" one."""
    env = make_env({"name": "hallway", "length": 3}, num_envs=4, seed=0)
    td = env.reset()
    initial = td.get((GROUP, "observation")).clone()
    right = torch.full((4, 2), 2)
    right[0, 1] = 1  # episode 0: agent 1 stays, so only agent 0 reaches the goal (no reward, episode ends)
    for _ in range(2):
        td.set((GROUP, "action"), right)
        out, td = env.step_and_maybe_reset(td)
    assert out.get(("next", "done")).all()
    assert out.get(("next", GROUP, "reward"))[:, 0, 0].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert torch.equal(td.get((GROUP, "observation")), initial)
    assert not torch.equal(out.get(("next", GROUP, "observation")), initial), "terminal observation kept in next"


def test_batch_is_stepped_by_envbase_standard_path_too():
    env = make_env({"name": "mast"}, num_envs=4, seed=0)
    out = EnvBase.rollout(env, 120, break_when_any_done=False)
    assert out.batch_size == (4, 120)
    assert out.get(("next", "done")).any()


def test_episodes_in_a_batch_are_independent():
    """Target moves of different episodes are uncorrelated (one generator, independent draws)."""
    env = make_env({"name": "mast", "grid": 7, "agent_noise": 0.0, "flicker": 0.0}, num_envs=2, seed=0)
    env._restart(None)
    moves = []
    for _ in range(3000):
        before = env.positions()["targets"].clone()
        env._transition(torch.full((2, 2), 4))
        moves.append((env.positions()["targets"] - before)[:, 0].float())
    m = torch.stack(moves)  # [T, 2 episodes, 2 coords]
    corr = torch.corrcoef(torch.stack([m[:, 0, 0], m[:, 1, 0], m[:, 0, 1], m[:, 1, 1]]))
    assert abs(corr[0, 1]) < 0.08 and abs(corr[2, 3]) < 0.08


@pytest.mark.parametrize("name", ["mast", "hallway", "quadrotor"])
def test_episode_state_round_trips(name):
    env = make_env({"name": name}, num_envs=8, seed=0)
    rollout(env, 7)
    state = env.episode_state()
    td = env.reset()  # changes the state
    env.load_episode_state(state)
    td.set((GROUP, "action"), torch.ones(8, env.n_agents, dtype=torch.long))
    a, _ = env.step_and_maybe_reset(td.clone())
    env.load_episode_state(state)
    b, _ = env.step_and_maybe_reset(td.clone())
    assert (a == b).all()


@pytest.mark.skipif(len(DEVICES) < 2, reason="needs CUDA")
@pytest.mark.parametrize("name", [n for n in env_names(native=True) if n != "multitask"])
def test_cpu_and_gpu_agree_on_deterministic_dynamics(name):
    config = {"name": name}
    if name in ("mast", "mamt"):
        config.update(agent_noise=0.0, flicker=0.0)
    cpu, gpu = make_env(config, num_envs=32, seed=0), make_env(config, num_envs=32, device="cuda", seed=0)
    state = cpu.episode_state()
    gpu.load_episode_state({k: v if k == "physics" else v.cuda() if k != "rng" else gpu.rng.get_state()
                            for k, v in state.items()})  # MuJoCo physics state stays on the CPU
    action = random_actions(cpu)
    if name in ("mast", "mamt"):
        cpu._transition(action)
        gpu._transition(action.cuda())
        assert torch.equal(cpu.agents, gpu.agents.cpu())
    else:
        r1, d1, _ = cpu._transition(action)
        r2, d2, _ = gpu._transition(action.cuda())
        assert torch.equal(r1, r2.cpu()) and torch.equal(d1, d2.cpu())


def test_is_init_marks_exactly_the_first_observation_of_each_episode():
    env = make_env({"name": "hallway", "length": 3}, num_envs=4, seed=0)
    td = env.reset()
    assert td.get("is_init").all()
    for step in range(6):
        td.set((GROUP, "action"), torch.full((4, 2), 2))
        out, td = env.step_and_maybe_reset(td)
        assert torch.equal(td.get("is_init"), out.get(("next", "done"))), f"step {step}"
        assert not out.get(("next", "is_init")).any()
