"""Ecosystem both ways: our domains as PettingZoo envs, and external PettingZoo envs in our layout."""

from __future__ import annotations

import pytest
import torch
from conftest import env_test_config
from pettingzoo.test import parallel_api_test, parallel_seed_test

from dectl.schema import ConfigError
from envs import GROUP, env_names, make_env, pettingzoo_env

EXTERNAL = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "hallway", "length": 3}}


VIEWS = env_names(pettingzoo_view=True)


def view(name: str):
    return pettingzoo_env(**env_test_config(name))


@pytest.mark.parametrize("name", VIEWS)
def test_view_passes_parallel_api_test(name):
    parallel_api_test(view(name), num_cycles=300)


@pytest.mark.parametrize("name", VIEWS)
def test_view_passes_parallel_seed_test(name):
    parallel_seed_test(lambda: view(name))


def test_view_reports_team_reward_and_ends_the_episode_for_all():
    env = pettingzoo_env("hallway", length=2)
    env.reset(seed=0)
    obs, rewards, terms, truncs, infos = env.step({"agent_0": 2, "agent_1": 2})
    assert rewards == {"agent_0": 1.0, "agent_1": 1.0}
    assert all(terms.values()) and env.agents == []
    assert infos["agent_0"]["success"]


@pytest.mark.parametrize("adapter", ["dectl", "torchrl"])
def test_external_env_runs_in_the_canonical_layout(adapter):
    env = make_env({**EXTERNAL, "adapter": adapter}, num_envs=3, seed=0)
    td = env.reset()
    assert td.get((GROUP, "observation")).shape == (3, 2, 3)
    for _ in range(10):
        td.set((GROUP, "action"), torch.full((3, 2), 2))
        out, td = env.step_and_maybe_reset(td)
    assert out.get(("next", GROUP, "reward")).shape == (3, 2, 1)
    assert out.get(("next", "done")).shape == (3, 1)
    env.close()


@pytest.mark.parametrize("adapter", ["dectl", "torchrl"])
def test_external_env_matches_the_native_env_step_for_step(adapter):
    native = make_env({"name": "hallway", "length": 3}, num_envs=1, seed=0)
    external = make_env({**EXTERNAL, "adapter": adapter}, num_envs=1, seed=0)
    a, b = native.reset(), external.reset()
    for actions in ([2, 2], [2, 1], [1, 2], [2, 2]):
        action = torch.tensor([actions])
        a.set((GROUP, "action"), action)
        b.set((GROUP, "action"), action)
        out_a, a = native.step_and_maybe_reset(a)
        out_b, b = external.step_and_maybe_reset(b)
        assert torch.equal(out_a.get(("next", GROUP, "observation")), out_b.get(("next", GROUP, "observation")))
        assert torch.equal(out_a.get(("next", GROUP, "reward")), out_b.get(("next", GROUP, "reward")))
        assert torch.equal(out_a.get(("next", "done")), out_b.get(("next", "done")))
    external.close()


def test_bad_factory_is_a_clear_error():
    with pytest.raises(ConfigError, match="cannot be imported"):
        make_env({**EXTERNAL, "factory": "no_such_module:make"})
    with pytest.raises(ConfigError, match="module:callable"):
        make_env({**EXTERNAL, "factory": "no colon"})
    with pytest.raises(ConfigError, match="env.factory must be set"):
        make_env({**EXTERNAL, "factory": ""})


def test_thin_adapter_batches_independent_seeded_copies():
    config = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "mast"}}
    a, b = make_env(config, num_envs=4, seed=7), make_env(config, num_envs=4, seed=7)
    ta, tb = a.reset(), b.reset()
    obs = ta.get((GROUP, "observation"))
    assert torch.equal(obs, tb.get((GROUP, "observation")))
    assert not torch.equal(obs[0], obs[1]), "copies are seeded differently"
    for _ in range(60):
        action = torch.randint(0, 5, (4, 2))
        ta.set((GROUP, "action"), action)
        tb.set((GROUP, "action"), action)
        out_a, ta = a.step_and_maybe_reset(ta)
        out_b, tb = b.step_and_maybe_reset(tb)
        assert (out_a == out_b).all()
    assert out_a.get(("next", GROUP, "reward")).shape == (4, 2, 1)


def test_thin_adapter_gives_discrete_observations_an_index():
    config = {"name": "pettingzoo", "factory": "discrete_pz:make"}
    env = make_env(config, num_envs=2, seed=0)
    td = env.reset()
    assert env.info.obs_cardinality == 3
    assert td.get((GROUP, "observation_index")).tolist() == [[0, 0], [0, 0]]
    assert td.get((GROUP, "observation"))[0, 0].tolist() == [1.0, 0.0, 0.0]
