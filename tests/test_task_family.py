"""Per-session task families of the teaching domains (envs/task_family.py): hidden and applied permutations, mirrored
layouts, sizes, disjoint splits, optimal actions, and the errors for families a domain cannot hold."""

from __future__ import annotations

import pytest
import torch

from dectl.schema import ConfigError
from envs import env_config, make_env
from envs.base import GROUP

FAMILY = {"permute_actions": True, "mirror": True, "sizes": [3, 7], "test_sizes": [5]}


def hallway(num_envs=8, seed=0, **family):
    return make_env({"name": "hallway", "family": family}, num_envs=num_envs, seed=seed)


def step(env, td, action):
    td.set((GROUP, "action"), torch.as_tensor(action).expand(env.batch_size[0], env.n_agents).clone())
    out, nxt = env.step_and_maybe_reset(td)
    return out, nxt


def test_the_permutation_is_hidden_from_every_policy_input():
    """Two batches that differ only in their permutation show the same observations, indices and keys — at the
    start and after moves that are the same moves in the domain."""
    a, b = hallway(2, permute_actions=True), hallway(2, permute_actions=True)
    for env, perm in ((a, [0, 1, 2]), (b, [2, 1, 0])):
        env.assign_tasks({"perm": torch.tensor([perm] * 2), "mirror": torch.zeros(2, dtype=torch.long),
                          "size": torch.full((2,), 6)})
    ta, tb = a.reset(), b.reset()
    assert set(ta.keys(True, True)) == set(tb.keys(True, True))
    for _ in range(3):  # "right" is label 2 in a and label 0 in b
        for key in ((GROUP, "observation"), (GROUP, "observation_index")):
            assert torch.equal(ta.get(key), tb.get(key))
        _, ta = step(a, ta, 2)
        _, tb = step(b, tb, 0)
    assert torch.equal(a.agents, b.agents) and int(a.agents[0, 0, 0]) == 3


def test_the_same_label_moves_differently_under_two_permutations():
    env = hallway(2, permute_actions=True)
    env.assign_tasks({"perm": torch.tensor([[0, 1, 2], [2, 1, 0]]), "mirror": torch.zeros(2, dtype=torch.long),
                      "size": torch.full((2,), 6)})
    td = env.reset()
    _, td = step(env, td, 2)
    assert env.agents[:, 0, 0].tolist() == [1, 0]  # slot 1's label 2 is "left": it stays at the wall


def test_mirrored_hallways_swap_start_and_goal_and_the_jump_points_to_the_goal():
    env = make_env({"name": "hallway", "jumpers": [1], "family": {"mirror": True}}, num_envs=2)
    env.assign_tasks({"perm": torch.arange(4).expand(2, 4), "mirror": torch.tensor([0, 1]),
                      "size": torch.full((2,), 6)})
    assert env.agents[:, 0, 0].tolist() == [0, 5] and env.positions()["goals"][:, 0, 0].tolist() == [5, 0]
    td = env.reset()
    td.set((GROUP, "action"), torch.tensor([[1, 3], [1, 3]]))  # agent 0 stays, agent 1 jumps
    env.step_and_maybe_reset(td)
    assert env.agents[:, 1, 0].tolist() == [2, 3]


def test_sizes_splits_and_draws():
    """Every slot's task lies in its split; train and test share no task; the test split holds only held-out
    permutations or held-out sizes; draws cover the split."""
    train = hallway(400, split="train", held_out=0.34, **FAMILY)
    test = hallway(400, split="test", held_out=0.34, **FAMILY)
    family = train.family
    held_perms = {tuple(p) for p in family.perms.tolist()} - {tuple(p) for p in train.task["perm"].tolist()}
    assert len(held_perms) == 2  # ⌊0.34 · 3!⌋
    key = lambda env: {(tuple(p), m, s) for p, m, s in zip(env.task["perm"].tolist(), env.task["mirror"].tolist(),  # noqa: E731
                                                           env.task["size"].tolist(), strict=True)}
    assert not key(train) & key(test)
    assert all(s != 5 for s in train.task["size"].tolist()) and set(train.task["size"].tolist()) == {3, 4, 6, 7}
    assert all(s == 5 or tuple(p) in held_perms for (p, _, s) in key(test))
    assert set(train.task["mirror"].tolist()) == {0, 1}
    assert train.info.obs_dim == 7 == test.info.obs_dim  # observations sized for the longest hallway
    goals = train.positions()["goals"][:, 0, 0]
    assert torch.equal(goals, torch.where(train.task["mirror"] == 1, 0, train.task["size"] - 1))


def test_a_fixed_hallway_is_unchanged_and_draws_nothing():
    env, plain = hallway(4), make_env({"name": "hallway"}, num_envs=4)
    assert env.info == plain.info and env.rng.get_state().equal(plain.rng.get_state())
    assert env.task["perm"].tolist() == [[0, 1, 2]] * 4 and env.info.obs_dim == 6


@pytest.mark.parametrize("options", [
    {"name": "hallway", "n_agents": 3, "family": FAMILY},
    {"name": "hallway", "jumpers": [1], "family": {"mirror": True, "sizes": [3, 8]}},
    {"name": "room", "n_agents": 4, "family": {"permute_actions": True, "mirror": True, "sizes": [2, 5]}},
    {"name": "room", "family": {"mirror": True}, "width": 6, "height": 3},
])
def test_playing_the_optimal_actions_solves_every_task_in_the_fewest_steps(options):
    """The domain's optimal actions (by label): random choices among them always succeed, at the step the slowest
    agent needs (sizes, mirrors, permutations and a jumper included)."""
    env = make_env(options, num_envs=64, seed=1)
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    dist = (env.agents - env.positions()["goals"]).abs().sum(-1)
    fewest = torch.where(env.jumper, (dist + 1) // 2, dist).max(1).values
    finished = torch.zeros(64, dtype=torch.long)  # the step of each slot's first episode end
    for t in range(1, env.info.horizon + 1):
        mask = env.optimal_actions()
        assert mask.any(-1).all()
        scores = torch.rand(mask.shape, generator=g) + mask.float()
        out, td = step(env, td, scores.argmax(-1))
        first = out.get(("next", "done")).view(-1) & (finished == 0)
        assert out.get(("next", "success")).view(-1)[first].all()
        finished[first] = t
    assert torch.equal(finished, fewest)


def test_the_repeated_game_permutes_rows_and_columns_alike():
    env = make_env({"name": "repeated_game", "family": {"permute_actions": True}}, num_envs=2)
    env.assign_tasks({"perm": torch.tensor([[0, 1], [1, 0]])})
    td = env.reset()
    out, _ = step(env, td, 1)  # label 1: the domain's action 1 in slot 0 (payoff 0.5), action 0 in slot 1 (1.0)
    assert out.get(("next", GROUP, "reward"))[:, 0, 0].tolist() == [0.5, 1.0]
    assert env.optimal_actions()[:, :, 0].tolist() == [[True, True], [False, False]]


def test_resume_restores_each_slots_task():
    env = hallway(6, seed=3, **FAMILY)
    state = env.episode_state()
    fresh = hallway(6, seed=4, **FAMILY)
    assert not all(torch.equal(env.task[k], fresh.task[k]) for k in env.task)
    fresh.load_episode_state(state)
    assert all(torch.equal(env.task[k], fresh.task[k]) for k in env.task)
    assert torch.equal(fresh.positions()["goals"], env.positions()["goals"])


@pytest.mark.parametrize("options, message", [
    ({"name": "hallway", "family": {"sizes": [1, 4]}}, "cannot hold the agents: length 1 is below 2"),
    ({"name": "room", "family": {"sizes": [1, 3]}}, "cannot hold the agents: a room side of 1 is below 2"),
    ({"name": "hallway", "family": {"sizes": [5, 3]}}, r"must be \[lo, hi\] with lo ≤ hi"),
    ({"name": "hallway", "family": {"sizes": [3, 5], "test_sizes": [9]}}, "lie outside"),
    ({"name": "hallway", "family": {"sizes": [3, 4], "test_sizes": [3, 4]}}, "train split would be empty"),
    ({"name": "hallway", "jumpers": [1], "family": {"permute_actions": True}}, "action spaces differ"),
    ({"name": "repeated_game", "family": {"mirror": True}}, "no mirrored layouts"),
    ({"name": "repeated_game", "preset": "custom", "payoff": [[1, 0, 0], [0, 1, 0]],
      "family": {"permute_actions": True}}, "action spaces differ"),
    ({"name": "hallway", "family": {"split": "dev"}}, "env.family.split must be one of all, train, test"),
    ({"name": "hallway", "family": {"held_out": 1.0}}, "env.family.held_out must be"),
])
def test_families_a_domain_cannot_hold_are_refused_in_one_sentence(options, message):
    with pytest.raises(ConfigError, match=message):
        env_config(options)
