"""The schemas are the defaults: every option YAML starts from its schema and holds only what differs from it."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from algorithms import ALGORITHMS
from envs import ENVS
from runtime.config import schemas, validate

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("algo", "env", "budget", "logger")
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF / g).glob("*.yaml"))]


@pytest.fixture(autouse=True)
def resolvers():
    for name, fn in (("dectl_run_dir", lambda r, d: r or d), ("dectl_output_subdir", lambda r: None)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)


def option(group: str, name: str) -> tuple[str, dict]:
    """(the schema the option starts from, the values it sets)."""
    raw = yaml.safe_load((CONF / group / f"{name}.yaml").read_text()) or {}
    first = raw.pop("defaults", [None])[0]
    assert isinstance(first, str) and first.startswith("/schema/") and first.endswith("@_here_"), (
        f"conf/{group}/{name}.yaml must start from its schema (defaults: [/schema/{group}/...@_here_, _self_])")
    return first.removeprefix("/").removesuffix("@_here_"), raw


def differences(values: dict, defaults: dict, prefix: str = "") -> list[str]:
    """Keys of ``values`` that the schema lacks or that only repeat its default."""
    bad = []
    for key, value in values.items():
        name = f"{prefix}{key}"
        if key not in defaults:
            bad.append(f"{name} is not a field of the schema")
        elif isinstance(value, dict) and isinstance(defaults[key], dict) and defaults[key]:
            bad += differences(value, defaults[key], f"{name}.")
        elif value == defaults[key]:
            bad.append(f"{name}: {value!r} repeats the schema's default")
    return bad


@pytest.mark.parametrize("group,name", OPTIONS, ids=[f"{g}/{n}" for g, n in OPTIONS])
def test_option_yaml_holds_only_what_differs_from_its_schema(group, name):
    schema, values = option(group, name)
    registered = schemas()
    assert schema in registered, f"{schema} is not a registered schema"
    assert differences(values, registered[schema]) == []


@pytest.mark.parametrize("group,name", OPTIONS, ids=[f"{g}/{n}" for g, n in OPTIONS])
def test_composed_option_is_its_schema_updated_by_its_yaml(group, name):
    schema, values = option(group, name)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"{group}={name}"])
    expected = OmegaConf.merge(schemas()[schema], values)
    assert OmegaConf.to_container(cfg[group]) == OmegaConf.to_container(expected)


def test_every_algorithm_and_environment_has_an_option_and_the_top_level_its_schema():
    assert {p.stem for p in (CONF / "algo").glob("*.yaml")} == set(ALGORITHMS)
    assert set(ENVS) <= {p.stem for p in (CONF / "env").glob("*.yaml")}
    top = yaml.safe_load((CONF / "config.yaml").read_text())
    assert "schema/top@_here_" in top["defaults"]
    assert not set(top) & set(schemas()["schema/top"]), "config.yaml repeats the top-level schema's defaults"


def test_a_schema_default_reaches_the_composed_config_without_any_yaml_line():
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["algo=dec_hdrqn", "env=mast", "algo.burn_in=2"])
    exp = validate(cfg)
    assert exp.algo.lr == 1e-3 and exp.algo.burn_in == 2 and exp.env.grid == 4 and exp.top.seed == 0


@pytest.mark.parametrize("group,name", [(g, n) for g, n in OPTIONS if f"schema/{g}/{n}" in schemas()])
def test_an_option_composes_the_algorithm_or_environment_it_is_named_after(group, name):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"{group}={name}"])
    assert cfg[group]["name"] == name
