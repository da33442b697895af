"""Bad configs fail before any work with one sentence naming the key (docs/ARCHITECTURE.md principles)."""

from __future__ import annotations

import pytest
from conftest import run_cli, smoke_config
from hydra.errors import MissingConfigException

from algorithms.teaching.lectr.procedure import Lectr
from dectl.schema import ConfigError
from runtime.config import compose, validate

HALLWAY = {"name": "hallway"}
IQL = {"name": "iql"}


@pytest.mark.parametrize(
    "env,algo,message",
    [
        ({"name": "mast", "grid": 1}, IQL, r"env.grid must be ≥ 2 \(got 1\)"),
        ({"name": "mast", "n_agents": 0}, IQL, r"env.n_agents must be ≥ 1"),
        ({"name": "mast", "flicker": 1.5}, IQL, r"env.flicker must be ≥ 0.0 and ≤ 1.0"),
        ({"name": "mast", "agent_noise": -0.1}, IQL, r"env.agent_noise must be ≥ 0.0"),
        ({"name": "mast", "horizon": 0}, IQL, r"env.horizon must be ≥ 1"),
        ({"name": "hallway", "length": 1}, IQL, r"env.length must be ≥ 2"),
        ({"name": "room", "n_agents": 5}, IQL, r"env.n_agents must be .*≤ 4"),
        ({"name": "mast", "gridd": 4}, IQL, r"env.gridd is not an option of 'env' \(allowed: .*grid"),
        ({"name": "mast", "grid": "big"}, IQL, r"env.grid has the wrong type"),
        ({"name": "maze"}, IQL, r"env.name 'maze' is not a known environment"),
        ({"name": "repeated_game", "preset": "chicken"}, IQL, r"env.preset must be one of coordination"),
        ({"name": "repeated_game", "preset": "custom", "payoff": [[1, 2], [3]]}, IQL, r"rectangular"),
        (HALLWAY, {"name": "iql", "lr": 0.0}, r"algo.lr must be > 0.0"),
        (HALLWAY, {"name": "iql", "beta": 1.2}, r"algo.beta must be > 0.0 and ≤ 1.0"),
        (HALLWAY, {"name": "iql", "epsilon_end": 2}, r"algo.epsilon_end must be"),
        (HALLWAY, {"name": "iql", "num_envs": 6, "sessions": 4}, r"algo.sessions \(4\) must divide"),
        (HALLWAY, {"name": "dqn"}, r"algo.name 'dqn' is not a known algorithm"),
        (HALLWAY, {"name": "iql", "lr": "fast"}, r"algo.lr has the wrong type"),
    ],
)
def test_invalid_value_is_refused_with_the_key_and_range(env, algo, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config(env, algo))


def test_budget_and_top_level_are_checked():
    with pytest.raises(ConfigError, match=r"budget.frames must be ≥ 1"):
        validate(smoke_config(HALLWAY, IQL, frames=0))
    with pytest.raises(ConfigError, match=r"seed must be ≥ 0"):
        validate({**smoke_config(HALLWAY, IQL), "seed": -1})
    with pytest.raises(ConfigError, match=r"device must be"):
        validate({**smoke_config(HALLWAY, IQL), "device": "tpu"})
    with pytest.raises(ConfigError, match=r"colour is not an option of the top-level config"):
        validate({**smoke_config(HALLWAY, IQL), "colour": "red"})


def test_tabular_learner_on_continuous_observations_is_refused():
    external = {"name": "pettingzoo", "factory": "envs:pettingzoo_env", "kwargs": {"name": "hallway"}}
    with pytest.raises(ConfigError, match=r"algo=iql is tabular and needs discrete observations"):
        validate(smoke_config(external, IQL))


def test_valid_config_gives_typed_groups():
    exp = validate(smoke_config({"name": "mast", "grid": 3}, {"name": "iql", "beta": 0.5}))
    assert exp.env.grid == 3 and exp.algo.beta == 0.5 and exp.info.n_actions == (5, 5)


@pytest.mark.slow
def test_cli_prints_one_sentence_and_exits_2(tmp_path):
    proc = run_cli("run.py", "env=mast", "env.grid=1", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: env.grid must be ≥ 2 (got 1)."
    assert not list(tmp_path.glob("outputs/*/*/metrics.csv")), "nothing ran"


def test_an_unknown_group_option_is_refused_by_name():
    with pytest.raises(MissingConfigException, match="Could not find 'algo/nope'"):
        compose(["algo=nope"])


def test_the_smoke_budget_makes_every_algorithm_run_for_seconds():
    main = validate(compose(["budget=smoke"]))  # the main job, algo=lectr, whose lengths are its own options
    assert {k: getattr(main.algo, k) for k in Lectr.smoke} == Lectr.smoke
    assert validate(compose([])).algo.rounds == 4, "only the smoke budget shortens it"
    assert validate(compose(["budget=smoke", "algo=iql"])).budget.frames == 400
