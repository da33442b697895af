"""Every experiment preset composes into a valid config and sweeps what its claim compares."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from dectl.config import validate

CONF = Path(__file__).resolve().parents[1] / "conf"
PRESETS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
SWEEPS = {
    "c1_hysteresis": {"algo": "dec_drqn,dec_hdrqn", "env.grid": "3,4,5,6", "seed": "range(10)"},
    "c2_cert": {"algo.concurrent": "true,false", "seed": "range(10)"},
    "c3_beta": {"algo.beta": "0.1,0.2,0.4,0.6,0.8,1.0", "seed": "range(10)"},
}


@pytest.fixture(autouse=True)
def resolvers():
    for name, fn in (("dectl_run_dir", lambda r, d: r or d), ("dectl_output_subdir", lambda r: None)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)


def test_every_preset_is_listed():
    assert set(PRESETS) == set(SWEEPS)


@pytest.mark.parametrize("preset", PRESETS)
def test_preset_composes_validates_and_sweeps_its_comparison(preset):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"+experiment={preset}"], return_hydra_config=True)
    params = {k: str(v) for k, v in cfg.hydra.sweeper.params.items()}
    assert params == SWEEPS[preset]
    exp = validate(cfg)
    assert exp.env.name == "mast" and exp.algo.name == "dec_hdrqn" and exp.budget.name == "paper"
