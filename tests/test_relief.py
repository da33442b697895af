"""The disaster relief mission (docs/SPEC.md §2.11): health dynamics, survey macro-observations from the perception
model, delivery rewards, lost vehicles, asynchronous decisions, determinism, resume and refused configs."""

from __future__ import annotations

import json
import math

import pytest
import torch
from conftest import (
    ROOT,
    assert_episode_state_replays,
    random_rollout,
    run_cli,
    run_killed_in_checkpoint,
    smoke_config,
)
from omegaconf import OmegaConf

from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import GROUP, env_config, make_env
from envs.relief import GO_BASE, likelihood_table
from experiments.relief_deploy import Heuristic, deploy_job, play, uniform
from runtime.config import validate
from runtime.run import run_experiment

EXACT = {"fixed_durations": True, "failure": [0.0, 0.0, 0.0], "degrade": 0.0}
"""No losses, no wear, every macro-action exactly its mean: flight 3 steps, home 3 + 2, survey 2, deliver 1."""
SITE0, SITE1, SURVEY = 1, 2, 3
DELIVER = (4, 5, 6)


def relief(num_envs: int = 4, seed: int = 0, **options):
    env = make_env({"name": "relief", **options}, num_envs=num_envs, seed=seed)
    env.reset()
    return env


def act(env, actions, steps: int = 1) -> torch.Tensor:
    """``steps`` steps with the same action for every vehicle (an int) or per vehicle (a list); the summed reward."""
    action = torch.as_tensor(actions).expand(env.batch_size[0], env.n_agents)
    total = torch.zeros(env.batch_size[0])
    for _ in range(steps):
        total += env.advance(action)[0]
    return total


def binomial_ok(hits: torch.Tensor, p: float) -> bool:
    n = hits.numel()
    return abs(hits.float().mean().item() - p) <= 3.3 * math.sqrt(p * (1 - p) / n) + 1e-9


def test_health_degrades_at_the_configured_rate_per_macro_action_and_the_base_restores_it():
    env = relief(num_envs=3000, seed=1, fixed_durations=True, failure=[0.0, 0.0, 0.0], degrade=0.2)
    act(env, SITE0, 3)
    assert env.decisions().all() and (env.location == 1).all()
    assert binomial_ok(env.health == 1, 0.2), "one flight: degraded with probability 0.2"
    act(env, SURVEY, 2)
    levels = torch.bincount(env.health.flatten(), minlength=3).float() / env.health.numel()
    assert levels.tolist() == pytest.approx([0.64, 0.32, 0.04], abs=0.015), "two macro-actions: Binomial(2, 0.2)"
    act(env, GO_BASE, 5)
    assert env.decisions().all() and (env.location == 0).all() and (env.health == 0).all(), "recharged"
    env = relief(num_envs=200, fixed_durations=True, failure=[0.0, 0.0, 0.0], degrade=1.0)
    for _ in range(4):
        act(env, SURVEY, 2)
    assert (env.health == 2).all(), "critical is the floor"


@pytest.mark.parametrize("health,p", [(0, 0.1), (1, 0.4), (2, 0.9)])
def test_a_macro_action_loses_the_vehicle_with_the_probability_of_its_health(health, p):
    env = relief(num_envs=3000, seed=2, fixed_durations=True, degrade=0.0, failure=[0.1, 0.4, 0.9])
    env.health[:] = health
    reward = act(env, SURVEY, 2)
    assert binomial_ok(env.lost, p)
    assert torch.equal(reward, -5.0 * env.lost.sum(-1).float()), "−failure_penalty per vehicle lost"
    assert torch.equal(env.decisions(), ~env.lost)


def test_a_lost_vehicle_stops_acting():
    env = relief(num_envs=1, **{**EXACT, "failure": [1.0, 0.0, 0.0]}, agents=2)
    env.health[:] = torch.tensor([[0, 1]])  # vehicle 0 breaks surely, vehicle 1 never
    act(env, SITE0, 3)
    assert env.lost.tolist() == [[True, False]] and env.location.tolist() == [[0, 1]], "lost where it started"
    frozen = {k: v[:, 0].clone() for k, v in env.state_tensors().items() if v.dim() == 2 and k != "need"}
    for action in (SITE1, SURVEY, DELIVER[0], GO_BASE, SITE0):
        for _ in range(6):
            assert env.decisions()[0, 0].item() is False
            assert act(env, [action, SURVEY]).item() == 0.0, "no further loss penalty, no delivery"
    for key, value in frozen.items():
        if key not in ("remaining", "macro_action"):
            assert torch.equal(env.state_tensors()[key][:, 0], value), key
    assert not env.lost[0, 1]
    env = relief(num_envs=3, **{**EXACT, "failure": [1.0, 1.0, 1.0]}, agents=2)
    terminated = [env.advance(torch.full((3, 2), SURVEY))[1] for _ in range(2)]
    assert not terminated[0].any() and terminated[1].all(), "the episode ends when every vehicle is lost"


def test_a_correct_delivery_pays_a_wrong_one_costs_and_a_served_site_asks_anew():
    env = relief(num_envs=2000, seed=3, **EXACT, agents=3)
    act(env, SITE0, 3)
    need = env.need[:, 0].clone()
    reward = act(env, [DELIVER[0], DELIVER[1], DELIVER[2]])
    right = sum((need == c).float() for c in range(3))
    assert torch.equal(right, torch.ones(2000)), "exactly one supply is right"
    assert reward.tolist() == [10.0 - 2 * 2.0] * 2000, "+10 for the right supply, −2 for each wrong one"
    assert abs((env.need[:, 0] == need).float().mean().item() - 1 / 3) < 0.04, "a new need, uniform over classes"
    env = relief(num_envs=50, **EXACT, agents=1)
    assert act(env, DELIVER[0]).tolist() == [0.0] * 50, "a delivery at the base wastes its time"
    env = relief(num_envs=600, seed=5, **EXACT, agents=3)
    act(env, SITE0, 3)
    need = env.need[:, 0].clone()
    supplies = [DELIVER[0], DELIVER[1], DELIVER[2]]
    both = act(env, [[supplies[c]] * 3 for c in need.tolist()])  # all three bring the right supply at once
    assert both.tolist() == [10.0] * 600, "one request is served once: the others find it served"


def test_a_survey_reports_from_the_configured_likelihood_table():
    for perception in ("true", "hbni", "ssbf"):
        env = relief(num_envs=6000, seed=4, **EXACT, agents=1, perception=perception)
        table = likelihood_table(env.config)
        act(env, SITE0, 3)
        act(env, SURVEY, 2)
        need, report = env.need[:, 0], env.report[:, 0]
        for c in range(3):
            mine = report[need == c]
            for r in range(3):
                assert binomial_ok(mine == r, float(table[c, r])), (perception, c, r)
        assert (env.observation_index()[:, 0] == 1 + 1 + report).all(), "event: at site 0 with report r (nominal)"
    ssbf = likelihood_table(env.config, "ssbf")
    assert (ssbf.argmax(-1) == (torch.arange(3) + 1) % 3).all(), "systematic noise fools the noise-agnostic filter"
    true = likelihood_table(env.config, "true")
    assert (true.diagonal() > 0.8).all(), "the HBNI pipeline reads the systematic noise right"


def test_the_filtered_perception_runs_the_pipeline_with_the_true_tables_frequencies():
    env = relief(num_envs=4000, seed=5, **EXACT, agents=1, perception="filtered")
    table = likelihood_table(env.config, "true")
    act(env, SITE0, 3)
    act(env, SURVEY, 2)
    need, report = env.need[:, 0], env.report[:, 0]
    for c in range(3):
        right = (report[need == c] == c).float().mean().item()
        assert abs(right - float(table[c, c])) < 0.035, c
    assert_seed_blocks_equal_lone_batches({"name": "relief", "perception": "filtered", "horizon": 12})


def test_only_the_vehicles_whose_macro_action_ended_decide():
    env = relief(num_envs=2, **EXACT, agents=2)
    assert env.asynchronous and env.decisions().all()
    act(env, [SITE0, SURVEY])  # a 3-step flight and a 2-step survey at the base
    assert env.decisions().tolist() == [[False, False]] * 2
    act(env, [SITE1, SITE0])  # both ignored
    assert env.decisions().tolist() == [[False, True]] * 2 and env.macro_action[:, 0].tolist() == [SITE0] * 2
    assert env.report[:, 1].tolist() == [-1, -1], "a survey at the base reports nothing"
    act(env, [SITE1, SITE0])  # vehicle 0 lands at site 0; vehicle 1 starts its flight
    assert env.decisions().tolist() == [[True, False]] * 2 and env.location[:, 0].tolist() == [1, 1]
    act(env, [SITE0, SITE1], 1)  # vehicle 0 stays: one step
    assert env.decisions().tolist() == [[True, False]] * 2
    env.reset()
    assert env.decisions().all()


def test_hidden_health_leaves_it_out_of_the_observation():
    seen = relief(num_envs=64, seed=6, degrade=1.0, fixed_durations=True, failure=[0.0, 0.0, 0.0])
    blind = relief(num_envs=64, seed=6, degrade=1.0, fixed_durations=True, failure=[0.0, 0.0, 0.0],
                   health_observed=False)
    assert seen.info.obs_cardinality == 27 and blind.info.obs_cardinality == 9
    for env in (seen, blind):
        act(env, SITE0, 3)
    assert (seen.health == 1).all() and torch.equal(seen.health, blind.health)
    assert torch.equal(seen.observation_index(), blind.observation_index() + 9)
    assert (blind.observation()[..., -3:] == 0).all() and (seen.observation()[..., -3:].argmax(-1) == 1).all()


def rollout(env, steps: int, seed: int = 0) -> list[torch.Tensor]:
    return random_rollout(env, steps, lambda out, td: torch.cat([
        out.get(("next", GROUP, "observation_index")).float(), out.get(("next", GROUP, "reward"))[:, :, 0],
        out.get(("next", "failed")), out.get(("next", "correct"))], 1), seed)


def test_seeding_is_deterministic_and_seed_blocks_equal_lone_batches():
    cfg = {"name": "relief", "horizon": 12}
    a, b = rollout(make_env(cfg, num_envs=6, seed=3), 30), rollout(make_env(cfg, num_envs=6, seed=3), 30)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, rollout(make_env(cfg, num_envs=6, seed=4), 30), strict=True))
    assert_seed_blocks_equal_lone_batches(cfg)


def assert_seed_blocks_equal_lone_batches(cfg: dict, steps: int = 30) -> None:
    both = make_env(cfg, num_envs=8, seed=[3, 5])
    lone = [make_env(cfg, num_envs=4, seed=s) for s in (3, 5)]
    g = torch.Generator().manual_seed(7)
    both.reset()
    for env in lone:
        env.reset()
    surveyed = 0
    for _ in range(steps):
        action = torch.randint(0, 7, (8, 3), generator=g)
        joint = both.advance(action)
        surveyed += int(((both.report >= 0) & both.decisions()).sum())
        for k, env in enumerate(lone):
            single = env.advance(action[4 * k:4 * k + 4])
            assert all(torch.equal(x[4 * k:4 * k + 4], y) for x, y in zip(joint, single, strict=True))
            for name, value in env.state_tensors().items():
                assert torch.equal(both.state_tensors()[name][4 * k:4 * k + 4], value), name
    assert surveyed > 0, "the comparison covers surveys"


def test_episode_state_round_trips():
    env = make_env({"name": "relief"}, num_envs=8, seed=0)
    rollout(env, 9)
    action = torch.randint(0, 7, (8, 3), generator=torch.Generator().manual_seed(1))
    assert_episode_state_replays(env, action, 6, lambda e: e.observation_index())


def test_step_entries_count_losses_and_deliveries():
    env = make_env({"name": "relief", **EXACT, "agents": 2}, num_envs=3, seed=0)
    td = env.reset()
    assert td.get("failed").shape == (3, 1) and not td.get("correct").any()
    for action in [SITE0] * 3 + [DELIVER[0]]:
        td.set((GROUP, "action"), torch.full((3, 2), action))
        out, td = env.step_and_maybe_reset(td)
    nxt = out.get("next")
    right = (nxt.get("correct") > 0).view(-1)
    assert torch.equal(nxt.get("correct") + nxt.get("wrong"), torch.full((3, 1), 2.0))
    assert torch.equal(nxt.get("success").view(-1), right) and not nxt.get("failed").any()
    env = make_env({"name": "relief", **EXACT, "failure": [1.0, 1.0, 1.0], "agents": 3}, num_envs=2, seed=0)
    td = env.reset()
    action = torch.tensor([[SURVEY, SITE0, SURVEY]] * 2)
    td.set((GROUP, "action"), action)
    out, td = env.step_and_maybe_reset(td)
    assert out.get(("next", "failed")).view(-1).tolist() == [0.0, 0.0]
    td.set((GROUP, "action"), action)
    out, _ = env.step_and_maybe_reset(td)
    assert out.get(("next", "failed")).view(-1).tolist() == [2.0, 2.0], "two vehicles lost at the step"


@pytest.mark.parametrize("bad,message", [
    ({"agents": 0}, "env.agents=0: a relief team needs at least one quadrotor"),
    ({"sites": 0}, "env.sites=0: the mission needs at least one relief site"),
    ({"perception_model": None}, "env.perception=true needs a fitted HBNI perception model"),
    ({"perception": "filtered", "perception_model": "outputs/none/model.pt"}, "is not a fitted perception model"),
    ({"supplies": [0, 3]}, "env.supplies lists class 3, outside the sites' classes 0…2"),
    ({"failure": [0.0, 0.5, 1.5]}, r"every probability must lie in \[0, 1\]"),
    ({"failure": [0.0, 0.5]}, "must list 3 probabilities"),
    ({"degrade": -0.1}, "env.degrade"),
    ({"perception": "oracle"}, "env.perception"),
])
def test_bad_configs_are_refused(bad, message):
    with pytest.raises(ConfigError, match=message):
        env_config({"name": "relief", **bad})
    env_config({"name": "relief", "perception": "ssbf", "perception_model": None})  # SSBF fits nothing


def test_an_unfitted_perception_model_stops_the_cli_in_one_sentence_pointing_to_the_c12_preset(tmp_path):
    done = run_cli("run.py", "env=relief", "algo=random", "budget=smoke", "env.perception=hbni",
                   f"env.perception_model={tmp_path / 'missing.pt'}", f"hydra.run.dir={tmp_path / 'run'}", cwd=ROOT)
    assert done.returncode == 2
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "+experiment=c12_hbni_filtering" in lines[0] and "not a fitted perception model" in \
        lines[0]
    assert not (tmp_path / "run" / "metrics.csv").exists()


def test_the_scripted_heuristic_beats_uniform_macro_actions_as_deployed():
    config = env_config({"name": "relief"})
    heuristic = play(config, [0, 1], 300, lambda env: Heuristic(env).act)
    random = play(config, [0, 1], 300, uniform(0))
    for smart, blind in zip(heuristic, random, strict=True):
        assert smart["value"] > blind["value"] + 20 and smart["correct_rate"] > 0.75 > 0.4 > blind["correct_rate"]
        assert smart["failure_rate"] < blind["failure_rate"] and smart["episodes"] == 300


def test_a_searched_controller_is_flown_as_deployed_per_seed(tmp_path):
    """A seed-batched G-DICE job: each seed's deployed.json, from the filtered perception."""
    cfg = {"seed": 0, "seeds": 2, "env": {"name": "relief", "perception": "ssbf"},
           "algo": {"name": "gdice", "controller": "mealy", "nodes": 2, "iterations": 2, "samples": 6, "elites": 2,
                    "rollouts": 5, "final_rollouts": 20},
           "budget": {"progress": False}, "logger": {"name": "csv"}}
    exp = validate(cfg)
    run_experiment(exp, tmp_path)
    (tmp_path / ".hydra").mkdir(exist_ok=True)
    OmegaConf.save(OmegaConf.create(cfg), tmp_path / ".hydra" / "config.yaml")
    results = deploy_job(tmp_path, 50)[tmp_path.name]
    assert len(results) == 2
    for seed, result in enumerate(results):
        saved = json.loads((tmp_path / f"seed={seed}" / "deployed.json").read_text())
        assert saved == result and saved["episodes"] == 50
        assert 0 <= saved["correct_rate"] <= 1 and 0 <= saved["failure_rate"] <= 1


def test_rerun_replays_the_team_on_the_map(tmp_path, monkeypatch):
    """The vehicles drawn at the base or their site, the sites and the base, at every evaluation step."""
    import rerun as rr

    logged, log = [], rr.log

    def spy(path, entity, *args, **kwargs):
        if "/episode_0/" in path:
            logged.append((path.rsplit("/", 1)[1], entity.positions.as_arrow_array().to_pylist()))
        return log(path, entity, *args, **kwargs)

    monkeypatch.setattr(rr, "log", spy)
    cfg = {**smoke_config({"name": "relief", "horizon": 10}, {"name": "random"}, frames=20, eval_every=20,
                          eval_episodes=2), "logger": {"name": "rerun"}}
    run_experiment(validate(cfg), tmp_path)
    groups = {name for name, _ in logged}
    assert groups == {"agents", "goals", "targets"} and (tmp_path / "run.rrd").is_file()
    places = {tuple(round(v, 3) for v in p) for name, points in logged if name != "agents" for p in points}
    assert len(places) == 3, "the base and two sites"
    assert all(tuple(round(v, 3) for v in p) in places for name, points in logged if name == "agents" for p in points)


def test_the_physical_layer_draws_flights_from_the_recorded_quadrotor_flights():
    env = relief(num_envs=4000, seed=8, physics="quadrotor", physics_wind=1.0, degrade=0.0,
                 failure=[0.0, 0.0, 0.0], agents=2)
    library, crashed = env.flights
    assert library.shape == (3, 3, 64) and (library[0, 2].float().mean() > library[0, 1].float().mean() + 1), \
        "site 1 is twice as far from the base as site 0"
    p = float(crashed[0, 1:].float().mean())
    assert 0.0 < p < 0.5, "wind of 1 N loses some flights"
    ended = torch.zeros(4000, 2, dtype=torch.long)
    for step in range(1, 12):
        act(env, [SITE0, SITE1])
        ended = torch.where((ended == 0) & (env.decisions() | env.lost), step, ended)
    for vehicle, site in enumerate((1, 2)):
        flown = ended[:, vehicle][~env.lost[:, vehicle]].float()
        expected = library[0, site][~crashed[0, site]].float()
        assert abs(flown.mean() - expected.mean()) < 4 * expected.std() / math.sqrt(len(flown)) + 1e-6
        assert binomial_ok(env.lost[:, vehicle], float(crashed[0, site].float().mean())), "a crash loses the vehicle"
    assert_seed_blocks_equal_lone_batches({"name": "relief", "physics": "quadrotor", "horizon": 12})


def test_a_killed_learner_resumes_mid_episode_to_the_uninterrupted_run(tmp_path, monkeypatch):
    """Dec-HDRQN on relief (the in-flight episodes, with their macro-actions and healths, checkpointed)."""
    cfg = smoke_config({"name": "relief", "horizon": 30}, {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8,
                                                          "buffer_episodes": 16, "warmup_episodes": 2,
                                                          "updates_per_frame": 0.05}, frames=240, eval_every=80,
                       eval_episodes=4, checkpoint_every=80)
    run_experiment(validate(cfg), tmp_path / "whole")
    run_killed_in_checkpoint(validate(cfg), tmp_path / "cut", monkeypatch, which=2)
    run_experiment(validate(cfg), tmp_path / "cut", resume=True)

    def rows(run):
        return [{k: v for k, v in r.items() if "wall" not in k and "per_s" not in k and "time" not in k}
                for r in read_metrics(run / "metrics.csv")]

    assert len(rows(tmp_path / "whole")) == 4 and repr(rows(tmp_path / "cut")) == repr(rows(tmp_path / "whole"))
