"""Statistical and exact checks of each domain's dynamics against docs/SPEC.md §2."""

from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from envs import GROUP, make_env
from envs.capture import EAST, NORTH, STAY, WEST

B = 20_000


def binomial_ok(successes: int, trials: int, p: float, z: float = 5.0) -> bool:
    return abs(successes - trials * p) <= z * math.sqrt(trials * p * (1 - p)) + 1


def mast(**options):
    return make_env({"name": "mast", **options}, num_envs=B, seed=0)


def place(env, agents, targets):
    """Put every episode in the same state: cells as (x, y) lists."""
    m = env.m
    env.agents[:] = torch.tensor([x * m + y for x, y in agents])
    env.targets[:] = torch.tensor([x * m + y for x, y in targets])


@pytest.mark.parametrize("noise", [0.1, 0.35])
def test_slip_rate_matches_agent_noise_and_slips_are_perpendicular(noise):
    env = mast(grid=5, agent_noise=noise)
    place(env, [(2, 2), (2, 2)], [(0, 0)])
    env._transition(torch.full((B, 2), NORTH))
    xy = env.positions()["agents"].reshape(-1, 2)
    intended = (xy == torch.tensor([2, 3])).all(-1)
    west = (xy == torch.tensor([1, 2])).all(-1)
    east = (xy == torch.tensor([3, 2])).all(-1)
    assert bool((intended | west | east).all()), "a slip only ever goes to a perpendicular cell"
    slips = int((~intended).sum())
    assert binomial_ok(slips, 2 * B, noise)
    assert binomial_ok(int(west.sum()), slips, 0.5), "both perpendicular moves equally likely"


def test_stay_never_slips():
    env = mast(agent_noise=0.5)
    place(env, [(1, 1), (2, 2)], [(0, 0)])
    env._transition(torch.full((B, 2), STAY))
    assert torch.equal(env.positions()["agents"][:, 0], torch.tensor([1, 1]).expand(B, 2))


@pytest.mark.parametrize("flicker", [0.0, 0.3, 0.8])
def test_flicker_rate_matches_and_hides_the_target_as_minus_one(flicker):
    env = mast(flicker=flicker)
    obs, _ = env._observe()
    target = obs[..., 2:]
    hidden = (target == -1).all(-1)
    assert bool(((target >= 0).all(-1) | hidden).all())
    assert binomial_ok(int(hidden.sum()), 2 * B, flicker)


def test_flicker_is_independent_between_agents():
    env = mast(flicker=0.5)
    obs, _ = env._observe()
    hidden = (obs[..., 2:] == -1).all(-1).float()
    assert abs(float(torch.corrcoef(hidden.T)[0, 1])) < 0.05


def test_observation_is_own_and_target_position_scaled():
    env = make_env({"name": "mast", "grid": 5, "flicker": 0.0}, num_envs=3, seed=0)
    place(env, [(1, 2), (4, 0)], [(3, 3)])
    obs, index = env._observe()
    assert torch.allclose(obs[0, 0], torch.tensor([0.25, 0.5, 0.75, 0.75]))
    assert torch.allclose(obs[0, 1], torch.tensor([1.0, 0.0, 0.75, 0.75]))
    assert index[0, 0] != index[0, 1]


def test_target_moves_uniformly_over_five_actions():
    env = mast(grid=5)
    place(env, [(0, 0), (0, 0)], [(2, 2)])
    env._transition(torch.full((B, 2), STAY))
    d = env.positions()["targets"][:, 0] - torch.tensor([2, 2])
    codes = (d[:, 0] + 1) * 3 + (d[:, 1] + 1)
    counts = torch.bincount(codes, minlength=9)[[1, 3, 4, 5, 7]]  # S, W, stay, E, N
    assert int(counts.sum()) == B
    assert stats.chisquare(counts.numpy()).pvalue > 1e-4


def test_target_avoids_agents_when_asked():
    env = mast(grid=5, target_avoids_agents=True, agent_noise=0.0)
    place(env, [(2, 3), (3, 2)], [(2, 2)])  # agents north and east of the target, staying
    env._transition(torch.full((B, 2), STAY))
    t = env.positions()["targets"][:, 0]
    assert not ((t == torch.tensor([2, 3])).all(-1) | (t == torch.tensor([3, 2])).all(-1)).any()


def test_walls_keep_agents_on_the_grid_and_wrap_makes_a_torus():
    walls, torus = mast(grid=4, agent_noise=0.0), mast(grid=4, agent_noise=0.0, wrap=True)
    for env in (walls, torus):
        place(env, [(0, 0), (3, 3)], [(1, 1)])
    action = torch.tensor([WEST, EAST]).expand(B, 2)
    walls._transition(action)
    torus._transition(action)
    assert torch.equal(walls.positions()["agents"][0], torch.tensor([[0, 0], [3, 3]]))
    assert torch.equal(torus.positions()["agents"][0], torch.tensor([[3, 0], [0, 3]]))


@pytest.mark.parametrize("capture_first", [True, False])
def test_capture_gives_plus_one_and_terminates_only_when_all_agents_are_on_the_target(capture_first):
    env = make_env({"name": "mast", "agent_noise": 0.0, "capture_before_target_moves": capture_first},
                   num_envs=2, seed=0)
    td = env.reset()
    hits = {0: 0, 1: 0}
    for _ in range(200):
        # target in corner (0,0); episode 0: both agents adjacent; episode 1: only agent 0 adjacent
        env.agents[:] = torch.tensor([[1, 4], [1, 15]])
        env.targets[:] = 0
        td.set((GROUP, "action"), torch.tensor([[1, 2], [1, 4]]))  # south onto (0,0); west onto (0,0)
        out = env.step(td.clone())["next"]
        reward = out.get((GROUP, "reward"))[:, 0, 0]
        captured = (env.agents == env.targets).all(-1)
        assert torch.equal(reward, captured.float())
        assert torch.equal(out.get("terminated").squeeze(-1), captured)
        for b in (0, 1):
            hits[b] += int(captured[b])
    assert hits[1] == 0
    if capture_first:  # agents reach the target's cell before it moves: always a capture, target stays
        assert hits[0] == 200
    else:  # simultaneous moves: captured only when the target stayed or bumped into the walls
        assert 0 < hits[0] < 200


def test_target_can_walk_into_the_agents_and_be_captured():
    env = make_env({"name": "mast", "agent_noise": 0.0}, num_envs=B, seed=0)
    place(env, [(1, 1), (1, 1)], [(1, 2)])  # both agents just south of the target, staying
    reward, terminated, _ = env._transition(torch.full((B, 2), STAY))
    # the target steps south onto them with probability 1/5
    assert binomial_ok(int(reward.sum()), B, 0.2)
    assert torch.equal(terminated, reward.bool())


def test_mamt_needs_every_target_covered():
    env = make_env({"name": "mamt", "n_agents": 2}, num_envs=1, seed=0)
    a = torch.tensor([[0, 5]])
    assert env._captured(a, torch.tensor([[0, 5]])).item()
    assert env._captured(a, torch.tensor([[5, 0]])).item()
    assert env._captured(a, torch.tensor([[0, 0]])).item()  # both targets on cell 0, covered by agent 0
    assert not env._captured(a, torch.tensor([[0, 6]])).item()


def test_initial_states_are_never_captures():
    env = make_env({"name": "mast", "grid": 2}, num_envs=B, seed=0)
    assert not env._captured(env.agents, env.targets).any()


def test_episode_truncates_at_the_horizon():
    env = make_env({"name": "mast", "horizon": 7}, num_envs=64, seed=0)
    td = env.reset()
    for _ in range(7):
        td.set((GROUP, "action"), torch.full((64, 2), STAY))
        out, td = env.step_and_maybe_reset(td)
    nxt = out.get("next")
    survived = ~nxt.get("terminated").squeeze(-1)
    assert survived.any()
    assert nxt.get("truncated").squeeze(-1)[survived].all()


def test_hallway_rewards_only_simultaneous_arrival():
    env = make_env({"name": "hallway", "length": 4}, num_envs=3, seed=0)
    td = env.reset()
    schedule = [  # episode 0: both walk right; 1: agent 1 waits one step; 2: both wait
        [[2, 2], [2, 1], [1, 1]],
        [[2, 2], [2, 2], [1, 1]],
        [[2, 2], [2, 2], [1, 1]],
    ]
    rewards, dones = [], []
    for actions in schedule:
        td.set((GROUP, "action"), torch.tensor(actions))
        out, td = env.step_and_maybe_reset(td)
        rewards.append(out.get(("next", GROUP, "reward"))[:, 0, 0].tolist())
        dones.append(out.get(("next", "done")).squeeze(-1).tolist())
    assert rewards[2] == [1.0, 0.0, 0.0] and dones[2] == [True, True, False]
    assert env.horizon == 8


def test_room_agents_start_in_distinct_corners_with_opposite_goals():
    env = make_env({"name": "room", "n_agents": 4, "width": 5, "height": 3}, num_envs=1, seed=0)
    pos = env.positions()
    starts = {tuple(p) for p in pos["agents"][0].tolist()}
    assert starts == {(0, 0), (4, 0), (4, 2), (0, 2)}
    for (sx, sy), (gx, gy) in zip(pos["agents"][0].tolist(), pos["goals"][0].tolist(), strict=True):
        assert (gx, gy) == (4 - sx, 2 - sy)
    assert env.horizon == 16


@pytest.mark.parametrize("preset,best", [("coordination", (0, 0)), ("climbing", (0, 0)), ("penalty", (0, 0))])
def test_repeated_game_pays_the_matrix_entry(preset, best):
    env = make_env({"name": "repeated_game", "preset": preset}, num_envs=9, seed=0)
    rows, cols = env.payoff.shape
    a = torch.tensor([[i % rows, j % cols] for i in range(3) for j in range(3)])
    td = env.reset()
    td.set((GROUP, "action"), a)
    out = env.step(td)["next"]
    assert torch.equal(out.get((GROUP, "reward"))[:, 0, 0], env.payoff[a[:, 0], a[:, 1]])
    assert out.get("terminated").all()
    assert bool(out.get("success")[0]) == (env.payoff[best] == env.payoff.max()).item()
