"""External PettingZoo teams whose agents differ (docs/SPEC.md §2.6): padding and masks, per-agent action sets, the
controlled team and the fixed policy of the others, and one-sentence refusals of what cannot run."""

from __future__ import annotations

import logging

import mixed_pz
import numpy as np
import pytest
import torch
from conftest import smoke_config
from gymnasium import spaces

from dectl.schema import ConfigError
from envs import GROUP, make_env, pettingzoo_env
from envs.external import copy_seed
from runtime.config import validate
from runtime.run import run_experiment

MIXED = {"name": "pettingzoo", "factory": "mixed_pz:make", "horizon": 5}


def test_agents_of_different_observation_shapes_round_trip_exactly_with_padding_and_a_mask():
    env = make_env(MIXED, num_envs=2, seed=0)
    assert env.info.n_agents == 3 and env.info.n_actions == (2, 3, 5) and env.info.obs_dim == 6
    assert env.info.obs_cardinality is None  # not every observation space is Discrete
    reference = mixed_pz.Mixed()
    td = env.reset()
    for t in range(4):
        obs, mask = td.get((GROUP, "observation")), td.get((GROUP, "observation_mask"))
        assert obs.shape == mask.shape == (2, 3, 6) and mask.dtype == torch.bool
        assert mask[0].sum(-1).tolist() == [2, 6, 4]  # each agent's real features, then padding
        for i, agent in enumerate(mixed_pz.OBS):
            flat = spaces.flatten(mixed_pz.OBS[agent], reference.observe(agent, t)).astype(np.float32)
            assert torch.equal(obs[:, i, : flat.size], torch.from_numpy(flat).expand(2, -1))  # the env's own values
            assert (obs[:, i, flat.size:] == 0).all()
        td.set((GROUP, "action"), torch.tensor([[1, 2, 4], [0, 0, 0]]))
        out, td = env.step_and_maybe_reset(td)
        assert out.get(("next", GROUP, "reward"))[:, 0, 0].tolist() == pytest.approx([(1 + 2 + 14) / 3, 10 / 3])
    env.close()


def test_an_action_outside_an_agents_space_is_an_error_not_a_clamp():
    env = make_env(MIXED, num_envs=1, seed=0)
    td = env.reset()
    td.set((GROUP, "action"), torch.tensor([[2, 0, 0]]))  # scout_0 has two actions
    with pytest.raises(ValueError, match="scout_0 was sent action 2"):
        env.step_and_maybe_reset(td)


def test_the_controlled_team_acts_the_others_follow_the_fixed_policy_and_only_the_team_is_rewarded():
    env = make_env({**MIXED, "team": ["scout"], "others": "mixed_pz:always_last"}, num_envs=1, seed=0)
    assert env.info.n_agents == 2 and env.info.n_actions == (2, 3)
    td = env.reset()
    for _ in range(3):
        td.set((GROUP, "action"), torch.tensor([[1, 2]]))
        out, td = env.step_and_maybe_reset(td)
        assert out.get(("next", GROUP, "reward"))[0, 0, 0].item() == pytest.approx(1.5)  # base's 10 + 4 left out
    received = env.groups[0].raw[0].received
    assert [r["base"] for r in received] == [4, 4, 4] and [r["scout_1"] for r in received] == [2, 2, 2]


def test_random_others_are_seeded_per_copy():
    def base_actions(seed):
        env = make_env({**MIXED, "team": ["scout_0", "scout_1"]}, num_envs=2, seed=seed)
        td = env.reset()
        for _ in range(4):
            td.set((GROUP, "action"), torch.zeros(2, 2, dtype=torch.long))
            _, td = env.step_and_maybe_reset(td)
        return [[r["base"] for r in raw.received] for raw in env.groups[0].raw]

    first = base_actions(3)
    assert first == base_actions(3) and first[0] != first[1]


@pytest.mark.parametrize("algo", ["dec_hdrqn", "dec_drqn", "random"])
def test_learners_run_on_a_mixed_team_and_never_choose_an_action_its_agent_lacks(algo, tmp_path):
    # the environment raises on any action outside an agent's space, so a completed run is the check
    extra = {"num_envs": 4, "batch_size": 8, "buffer_episodes": 32, "warmup_episodes": 2, "updates_per_frame": 0.1} \
        if algo != "random" else {}
    summary = run_experiment(validate(smoke_config(MIXED, {"name": algo, **extra})), tmp_path).summary
    assert summary["status"] == "completed" and summary["frames"] >= 400


def test_tabular_learners_run_on_discrete_observations_of_different_sizes(tmp_path):
    env = make_env({**MIXED, "factory": "mixed_pz:discrete_team"}, num_envs=1, seed=0)
    assert env.info.obs_cardinality == 6  # the largest; each agent's index stays in its own range
    td = env.reset()
    for t in range(1, 5):
        td.set((GROUP, "action"), torch.zeros(1, 3, dtype=torch.long))
        _, td = env.step_and_maybe_reset(td)
        assert td.get((GROUP, "observation_index"))[0].tolist() == [t % 3, t % 6, t % 4]
    summary = run_experiment(validate(smoke_config({**MIXED, "factory": "mixed_pz:discrete_team"},
                                                   {"name": "iql"})), tmp_path).summary
    assert summary["status"] == "completed"


@pytest.mark.parametrize("factory, message", [
    ("continuous_actions", r"agent scout_1 has a continuous Box\(2,\) action space"),
    ("composite_actions", r"agent base has a composite Tuple action space"),
    ("unflattenable_observations", r"agent scout_0 has a Sequence observation space, which does not flatten"),
    ("intruder", r"agent intruder appeared at step 2 but is not one of the environment's possible_agents"),
    ("deserter", r"agent scout_1 left the episode at step 2 while the others went on"),
])
def test_what_cannot_run_is_refused_before_training_in_one_sentence(factory, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config({**MIXED, "factory": f"mixed_pz:{factory}"}, {"name": "dec_hdrqn"}))


def test_a_continuous_agent_outside_the_team_is_fine():
    exp = validate(smoke_config({**MIXED, "factory": "mixed_pz:continuous_actions", "team": ["scout_0", "base"]},
                                {"name": "random"}))
    assert exp.info.n_actions == (2, 5)


def test_a_team_naming_no_agent_is_refused_listing_the_agents():
    with pytest.raises(ConfigError, match=r"env.team names 'pilot', which matches none of the environment's agents "
                                          r"\(scout_0, scout_1, base\)"):
        validate(smoke_config({**MIXED, "team": ["scout", "pilot"]}, {"name": "random"}))


def test_the_torchrl_adapter_refuses_a_team_it_cannot_batch():
    with pytest.raises(ConfigError, match="env.adapter=torchrl needs agents with one observation size"):
        validate(smoke_config({**MIXED, "adapter": "torchrl"}, {"name": "random"}))
    with pytest.raises(ConfigError, match="env.team needs env.adapter=dectl"):
        validate(smoke_config({**MIXED, "adapter": "torchrl", "team": ["base"]}, {"name": "random"}))


def test_a_mixed_environment_with_every_agent_controlled_says_so_in_the_log(caplog):
    zero_sum = {"name": "pettingzoo", "factory": "mixed_pz:zero_sum", "horizon": 20}
    with caplog.at_level(logging.WARNING, logger="dectl"):
        validate(smoke_config(zero_sum, {"name": "random"}))
    assert "averages agents with different goals" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="dectl"):
        validate(smoke_config({**zero_sum, "team": ["red"]}, {"name": "random"}))  # a chosen team
        validate(smoke_config(MIXED, {"name": "random"}))  # rewards that do not move against each other
    assert "different goals" not in caplog.text


def test_speaker_listener_trains_with_dec_hdrqn(tmp_path):
    pytest.importorskip("mpe2")
    config = {"name": "pettingzoo", "factory": "mpe2.simple_speaker_listener_v4:parallel_env", "horizon": 25,
              "kwargs": {"continuous_actions": False, "max_cycles": 25}}
    env = make_env(config, num_envs=2, seed=0)
    td = env.reset()
    assert env.info.n_actions == (3, 5) and env.info.obs_dim == 11
    assert td.get((GROUP, "observation_mask"))[0].sum(-1).tolist() == [3, 11]
    assert (td.get((GROUP, "observation"))[:, 0, 3:] == 0).all()  # the speaker's padding
    env.close()
    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 32, "warmup_episodes": 4,
            "updates_per_frame": 0.1}
    summary = run_experiment(validate(smoke_config(config, algo, frames=400)), tmp_path).summary
    assert summary["status"] == "completed"


def assert_copies_follow_their_own_env(num_workers: int = 0, batch: int = 5, steps: int = 120) -> None:
    """Each copy of a batch (episodes ending at different times) sees exactly what one env stepped alone with the
    same seed and actions sees: a reset touches only the copies whose episodes ended."""
    config = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "mast", "grid": 3},
              "horizon": 50, "probe_steps": 0, "num_workers": num_workers}
    env = make_env(config, num_envs=batch, seed=7)
    alone = [pettingzoo_env("mast", grid=3) for _ in range(batch)]
    agents = alone[0].possible_agents
    for b in range(batch):  # the batch resets each copy once when it is built (seeded), then at env.reset()
        alone[b].reset(seed=copy_seed(7, b))
    expected = [alone[b].reset()[0] for b in range(batch)]

    def flat(observations):
        return np.stack([np.asarray(observations[a], dtype=np.float32).reshape(-1) for a in agents])

    td = env.reset()
    rng = np.random.default_rng(0)
    resets = 0
    try:
        for _ in range(steps):
            for b in range(batch):
                assert np.array_equal(td.get((GROUP, "observation"))[b].numpy(), flat(expected[b]))
            action = rng.integers(0, 5, size=(batch, len(agents)))
            td.set((GROUP, "action"), torch.from_numpy(action))
            out, td = env.step_and_maybe_reset(td)
            done = out.get(("next", "done")).view(-1)
            for b in range(batch):
                obs, _, terms, truncs, _ = alone[b].step(dict(zip(agents, action[b].tolist(), strict=True)))
                assert np.array_equal(out.get(("next", GROUP, "observation"))[b].numpy(), flat(obs))
                if any(terms.values()):
                    assert done[b]
                expected[b] = alone[b].reset()[0] if done[b] else obs
            resets += int(done.sum()) * (int(done.sum()) < batch)
    finally:
        env.close()
    assert resets > 0, "some copies reset while others went on"


def test_each_copy_of_a_batch_follows_its_own_episodes_through_resets():
    assert_copies_follow_their_own_env()
