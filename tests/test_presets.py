"""Every experiment preset composes into a valid config and sweeps what its claim compares."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import runtime.config
from envs import env_config
from runtime.config import validate

CONF = Path(__file__).resolve().parents[1] / "conf"
PRESETS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
SWEEPS = {  # preset: (env, algo, budget, sweeper params)
    "c1_hysteresis": ("mast", "dec_hdrqn", "paper", {"algo": "dec_drqn,dec_hdrqn", "env.grid": "3,4,5,6"}),
    "c1_grids": ("mast", "dec_hdrqn", "paper", {"env": "mast,mast_reference", "env.grid": "3,4,5,6,7,8",
                                                 "env.n_agents": "2,3"}),
    "c2_cert": ("mast", "dec_hdrqn", "paper", {}),
    "c3_beta": ("mast", "dec_hdrqn", "paper", {}),
    "c3_beta_schedule": ("mast", "dec_hdrqn", "paper", {}),
    "c4_specialization": ("mamt", "dec_hdrqn", "paper", {"seed": "range(10)"}),
    "c5_distillation": ("multitask", "distill", "default", {"algo": "distill,dec_hdrqn"}),
    "teaching_baselines": ("hallway", "no_teaching", "teaching", {
        "algo": "no_teaching,ask_important,ask_uncertain,early_advising,importance_advising,early_correcting,"
                "correct_important,q_teaching,adhoc_visit,adhoc_td",
        "env": "hallway,room,repeated_game"}),
    "c6_lectr_vs_baselines": ("hallway", "lectr", "default", {"env": "hallway,room,repeated_game",
                                                               "seed": "0,1,2"}),
    "c6_knowledge": ("hallway", "lectr", "default", {"scenario": "informed_peer,split_knowledge,fresh",
                                                     "algo.shared_sampling": "true,false", "seed": "0,1,2"}),
    "c7_meta_rewards": ("hallway", "lectr", "default", {"algo.meta_reward": "veg,jvg,qtr,tdg,svg",
                                                        "seed": "0,1,2"}),
    "c8_transfer_heterogeneous": ("hallway", "lectr", "default",
                                  {"scenario": "same,transfer,heterogeneous_learners,heterogeneous_actions",
                                   "seed": "0,1,2"}),
    "c9_comm_cost": ("hallway", "lectr", "default", {"algo.cost": "0.0,0.2,1.0", "seed": "0,1,2"}),
    "quadrotor_capture": ("quadrotor", "dec_hdrqn", "default", {"algo": "random,dec_drqn,dec_hdrqn", "seed": "range(5)"}),
    "highway_coop": ("intersection", "dec_hdrqn", "default", {"algo": "dec_drqn,dec_hdrqn", "seed": "range(4)"}),
    "highway_coop_controls": ("intersection", "random", "default", {"seed": "range(4)"}),
    "c10_entropy_injection": ("namo", "gdice", "default",
                              {"gdice_arm": "fixed_0.5,fixed_0.15,dynamic,linear_noise,maxent"}),
    "c11_discretization": ("nuclear", "epscko", "default", {"c11_arm": "epscko," + ",".join(
        f"gdice_d{d}" for d in range(2, 11)) + ",dec_hdrqn"}),
    "gdice_known_answers": ("dectiger", "gdice", "default",
                            {"known_answer": "tiger_h2,tiger_h3_tree,tiger_h3_graph,recycling_n2,recycling_n3"}),
    "c12_hbni_filtering": ("classifier_streams", "hbni_filtering", "default",
                           {"stream_noise": "mild,systematic,blur,relabel"}),
    "c13_relief": ("relief", "gdice", "default", {"c13_arm": "gdice_true,gdice_hbni,gdice_ssbf,gdice_unaware,"
                                                  "dec_hdrqn_true,dec_hdrqn_hbni,dec_hdrqn_ssbf,dec_hdrqn_unaware,gdice_physics"}),
}


SEED_BATCHED = {  # preset: the arms of each job's runs
    "c1_hysteresis": [{}], "c1_grids": [{"beta": 0.4}, {"beta": 1.0}],
    "c2_cert": [{"concurrent": True}, {"concurrent": False}],
    "c3_beta": [{"beta": b} for b in (0.1, 0.2, 0.4, 0.6, 0.8, 1.0)], "c3_beta_schedule": [{}],
    "c5_distillation": [{}],
}


@pytest.fixture(autouse=True, scope="module")
def env_info_once():
    """validate() builds a one-episode environment to read its spaces (highway-env, a MuJoCo scene); the presets
    validate one environment under many swept options, so each environment's spaces are read once."""
    info, read = {}, runtime.config.env_info

    def once(config):
        key = repr(env_config(config))
        if key not in info:
            info[key] = read(config)
        return info[key]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runtime.config, "env_info", once)
        yield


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
    env, algo, budget, sweep = SWEEPS[preset]
    params = {k: str(v) for k, v in (cfg.hydra.sweeper.params or {}).items()}
    assert params == sweep
    exp = validate(cfg)
    assert (exp.env.name, exp.algo.name, exp.budget.name) == (env, algo, budget)
    if preset in SEED_BATCHED:  # their seeds are the runs of each job
        assert exp.top.seeds == 10
        runs = exp.algorithm.runs_of(exp.algo, exp.top.seed, exp.top.seeds)
        assert [r.values for r in runs[::10]] == SEED_BATCHED[preset]
    for key, values in sweep.items():  # every swept option of a config group composes with the preset
        for name in values.split(",") if "." not in key and key != "seed" else []:
            with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
                validate(compose("config", overrides=[f"+experiment={preset}", f"{key}={name}"]))


def test_the_driving_controls_compose_with_a_constant_action():
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        exp = validate(compose("config", overrides=["+experiment=highway_coop_controls", "algo=constant",
                                                     "algo.action=2"]))
    assert (exp.algo.name, exp.algo.action, exp.env.num_workers) == ("constant", 2, 2)


def test_the_distillation_preset_gives_specialists_and_baseline_the_same_frames():
    """C5: four specialists of budget.frames / 4 each, and the simultaneous learner on budget.frames."""
    from algorithms.distillation.distill import specialist_frames

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        distill = validate(compose("config", overrides=["+experiment=c5_distillation"]))
        baseline = validate(compose("config", overrides=["+experiment=c5_distillation", "algo=dec_hdrqn"]))
    assert [t["grid"] for t in distill.env.tasks] == [3, 4, 5, 6]
    assert 4 * specialist_frames(distill) == baseline.budget.frames == distill.budget.frames
    assert (baseline.env, baseline.top.seeds) == (distill.env, 10)


def test_the_c11_grid_arms_run_gdice_on_their_own_grid():
    for d in range(2, 11):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            exp = validate(compose("config", overrides=["+experiment=c11_discretization", f"c11_arm=gdice_d{d}"]))
        assert (exp.algo.name, exp.env.discretize, exp.algo.nodes, exp.info.obs_cardinality) == ("gdice", d, 6, d * d)
