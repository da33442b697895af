"""Finite-state controllers, their exact and Monte Carlo values, and G-DICE (docs/SPEC.md §3.7-3.8): known answers
first (Dec-Tiger's published values, the recycling robots' brute-force optimum), then the update algebra, the
threshold and injection semantics, decentralized sampling and the refusals."""

from __future__ import annotations

import itertools
import json
import math

import pytest
import torch
from conftest import run_cli, run_killed_in_checkpoint, smoke_config

from algorithms.fsc.controllers import (
    ControllerSpace,
    FSCBatch,
    FSCDistribution,
    FSCPolicy,
    StochasticFSC,
    categorical_draws,
)
from algorithms.fsc.evaluation import RolloutEvaluator, exact_value, exact_value_stochastic
from algorithms.fsc.gdice import GDiceProcedure, alphas, converged, noise_level, select_elites
from dectl.context import RunContext
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import env_info, make_env
from envs.base import GROUP
from envs.evaluation import discounted_returns, evaluate
from envs.explicit import DecTigerConfig, RecyclingConfig
from runtime.config import validate
from runtime.run import run_experiment

LISTEN, OPEN_LEFT, OPEN_RIGHT = range(3)


def moore(actions: list[list[int]], nexts: list[list[list[int]]], observations: int) -> FSCBatch:
    """One joint Moore controller from per-agent action lists and next-node tables."""
    act = torch.tensor(actions).unsqueeze(-1).unsqueeze(0)  # [1, n, N, 1]
    nxt = torch.tensor(nexts).unsqueeze(0)  # [1, n, N, O]
    return FSCBatch(act, nxt, ControllerSpace((3, 3), observations, act.shape[2]))


def tiger_tree() -> FSCBatch:
    """The optimal 3-step Dec-Tiger tree of each agent: listen twice, then open the other door iff both times it
    heard the tiger on the same side (nodes: 0 root, 1-2 after one observation, 3-6 after two)."""
    actions = [LISTEN, LISTEN, LISTEN, OPEN_RIGHT, LISTEN, LISTEN, OPEN_LEFT]
    nexts = [[1, 2, 0], [3, 4, 0], [5, 6, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]
    return moore([actions, actions], [nexts, nexts], 3)


# ---------------------------------------------------------------------------------------------- known answers
def test_dectiger_listen_listen_over_two_steps_is_minus_four():
    fsc = moore([[LISTEN], [LISTEN]], [[[0, 0, 0]], [[0, 0, 0]]], 3)
    assert exact_value(DecTigerConfig(horizon=2).model(), fsc).item() == pytest.approx(-4.0, abs=1e-12)


def test_the_optimal_three_step_dectiger_tree_has_the_published_value():
    assert exact_value(DecTigerConfig(horizon=3).model(), tiger_tree()).item() == pytest.approx(5.190812, abs=1e-6)


def test_listening_forever_at_gamma_09_is_minus_twenty():
    model = DecTigerConfig(finite=False, gamma=0.9).model()
    fsc = moore([[LISTEN], [LISTEN]], [[[0, 0, 0]], [[0, 0, 0]]], 3)
    assert exact_value(model, fsc).item() == pytest.approx(-20.0, abs=1e-9)


def every_two_node_moore_pair() -> FSCBatch:
    """All 20,736 joint 2-node Moore controllers of the recycling robots (144 per agent)."""
    per_agent = [(a, n) for a in itertools.product(range(3), repeat=2) for n in itertools.product(range(2), repeat=4)]
    acts = torch.tensor([a for a, _ in per_agent]).view(-1, 2, 1)
    nexts = torch.tensor([n for _, n in per_agent]).view(-1, 2, 2)
    pairs = torch.cartesian_prod(torch.arange(len(per_agent)), torch.arange(len(per_agent)))
    act = torch.stack([acts[pairs[:, 0]], acts[pairs[:, 1]]], 1)  # [K, 2, N, 1]
    nxt = torch.stack([nexts[pairs[:, 0]], nexts[pairs[:, 1]]], 1)  # [K, 2, N, 2]
    nxt = torch.cat([nxt, torch.zeros_like(nxt[..., :1])], -1)  # the start-symbol column (never a transition)
    return FSCBatch(act, nxt, ControllerSpace((3, 3), 3, 2))


def test_brute_force_over_all_two_node_moore_controllers_finds_the_recycling_optimum():
    values = exact_value(RecyclingConfig().model(), every_two_node_moore_pair())
    best = values.max().item()
    assert values.numel() == 20_736
    assert best == pytest.approx(31.496063, abs=1e-6)
    assert int((values > best - 1e-9).sum()) == 4
    assert values[values < best - 1e-9].max().item() == pytest.approx(29.921260, abs=1e-6)


@pytest.mark.parametrize("name,mealy", [("dectiger", False), ("dectiger", True), ("recycling", False),
                                        ("recycling", True)])
def test_monte_carlo_values_lie_within_four_standard_errors_of_the_exact_ones(name, mealy):
    cfg = DecTigerConfig(horizon=4) if name == "dectiger" else RecyclingConfig(horizon=100)  # 0.9^100 ≈ 3·10⁻⁵
    info = env_info(cfg)
    space = ControllerSpace(info.n_actions, info.obs_cardinality, 3, mealy)
    fsc = FSCDistribution.uniform(space, 1).sample(5, [torch.Generator().manual_seed(1)])
    model = cfg.model()
    exact = exact_value(model, fsc)
    mean, se = RolloutEvaluator(cfg, 5, 20_000, [3], info.gamma)(fsc, salt=0)
    # an infinite-horizon rollout cut at H steps misses at most γ^H·max|R|/(1 − γ) (a deterministic one has se 0)
    cut = 0.0 if model.finite else model.gamma ** cfg.horizon * model.R.abs().max().item() / (1 - model.gamma)
    assert ((mean[0] - exact).abs() <= 4 * se[0] + cut + 1e-9).all(), (mean, exact, se, cut)
    assert len(set(exact.round(decimals=6).tolist())) > 2, "random controllers of different values"


CASES = [(DecTigerConfig(horizon=3), True), (DecTigerConfig(horizon=3), False), (RecyclingConfig(horizon=100), False),
         (RecyclingConfig(horizon=100), True)]


@pytest.mark.parametrize("cfg,mealy", CASES)
def test_deterministic_controllers_as_one_hot_stochastic_ones_keep_their_values(cfg, mealy):
    info = env_info(cfg)
    space = ControllerSpace(info.n_actions, info.obs_cardinality, 2, mealy)
    fsc = FSCDistribution.uniform(space, 1).sample(6, [torch.Generator().manual_seed(1)])
    values = exact_value(cfg.model(), fsc)
    assert len(set(values.round(decimals=6).tolist())) > 2
    assert torch.allclose(exact_value_stochastic(cfg.model(), StochasticFSC.of(fsc)), values, rtol=0, atol=1e-10)


def test_one_step_of_stochastic_controllers_is_the_expected_reward_of_agents_that_draw_independently():
    cfg = DecTigerConfig(horizon=1)
    info, model = env_info(cfg), cfg.model()
    space = ControllerSpace(info.n_actions, info.obs_cardinality, 1)
    p = torch.tensor([[0.5, 0.3, 0.2], [0.1, 0.6, 0.3]], dtype=torch.float64)
    fsc = StochasticFSC(p.view(1, 2, 1, 1, 3), torch.ones(1, 2, 1, space.O, 1, dtype=torch.float64), space)
    expected = sum(p[0, a] * p[1, b] * (model.b0 @ model.R[:, a * 3 + b]) for a, b in itertools.product(range(3), repeat=2))
    assert exact_value_stochastic(model, fsc).item() == pytest.approx(expected.item(), abs=1e-12)


@pytest.mark.parametrize("cfg,mealy", CASES)
def test_monte_carlo_values_of_stochastic_controllers_lie_within_four_standard_errors_of_the_exact_ones(cfg, mealy):
    info, model = env_info(cfg), cfg.model()
    space = ControllerSpace(info.n_actions, info.obs_cardinality, 2, mealy)
    fsc = FSCDistribution.uniform(space, 3).noised(0.5, [torch.Generator().manual_seed(s) for s in range(3)])
    controllers = fsc.controllers()
    exact = exact_value_stochastic(model, controllers)
    mean, se = RolloutEvaluator(cfg, 3, 20_000, [4], info.gamma)(controllers, salt=0)
    cut = 0.0 if model.finite else model.gamma ** cfg.horizon * model.R.abs().max().item() / (1 - model.gamma)
    assert ((mean[0] - exact).abs() <= 4 * se[0] + cut + 1e-9).all(), (mean, exact, se)
    assert (se[0] > 0).all(), "stochastic controllers: returns vary"


def test_a_seed_batched_stochastic_evaluation_gives_each_run_the_value_it_gets_alone():
    cfg = DecTigerConfig(horizon=3)
    info = env_info(cfg)
    space = ControllerSpace(info.n_actions, info.obs_cardinality, 2)
    dist = FSCDistribution.uniform(space, 2).noised(0.5, [torch.Generator().manual_seed(s) for s in range(2)])
    together = RolloutEvaluator(cfg, 1, 500, [4, 5], info.gamma)(dist.controllers(), salt=1)[0]
    alone = RolloutEvaluator(cfg, 1, 500, [5], info.gamma)(dist.controllers().select(slice(1, 2)), salt=1)[0]
    assert together[1, 0].item() == alone[0, 0].item()


def test_stochastic_rows_off_the_simplex_or_on_missing_actions_are_refused():
    space = ControllerSpace((2, 3), 3, 1)
    act, nxt = torch.zeros(1, 2, 1, 1, 3, dtype=torch.float64), torch.ones(1, 2, 1, 3, 1, dtype=torch.float64)
    act[..., 0] = 1.0
    StochasticFSC(act, nxt, space).check()
    with pytest.raises(ValueError, match="summing to 1"):
        StochasticFSC(act * 0.5, nxt, space).check()
    beyond = act.clone()
    beyond[0, 0, 0, 0] = torch.tensor([0.5, 0.0, 0.5], dtype=torch.float64)  # agent 0 has 2 actions
    with pytest.raises(ValueError, match="beyond an agent's own count"):
        StochasticFSC(beyond, nxt, space).check()


def test_the_fast_rollouts_equal_the_general_evaluation_episode_by_episode():
    for cfg in ({"name": "namo"}, {"name": "dectiger", "horizon": 5}):
        info = env_info(cfg)
        space = ControllerSpace(info.n_actions, info.obs_cardinality, 4, True)
        fsc = FSCDistribution.uniform(space, 1).sample(6, [torch.Generator().manual_seed(2)])
        env = make_env(cfg, num_envs=6 * 50, seed=0)
        ids = torch.arange(6).repeat_interleave(50)
        fast = discounted_returns(FSCPolicy(fsc, ids).act, env, info.gamma, 7)
        policy = FSCPolicy(fsc, ids)

        def act(td, policy=policy):
            td.set((GROUP, "action"), policy.act(td.get((GROUP, "observation_index")), td.get("is_init")))
            return td

        general = evaluate(act, env, info.gamma, 7).discounted_return
        assert torch.allclose(fast.float(), general, atol=1e-5)


# ---------------------------------------------------------------------------------------------- G-DICE
def gdice_cfg(env: dict, **algo) -> dict:
    return smoke_config(env, {"name": "gdice", **algo}, progress=False)


def read_json(path):
    return json.loads(path.read_text())


def run_gdice(tmp_path, env: dict, seed: int = 0, **algo) -> dict:
    cfg = gdice_cfg(env, **algo)
    cfg["seed"] = seed
    return run_experiment(validate(cfg), tmp_path / f"seed{seed}").summary


def run_seeds(tmp_path, env: dict, seeds: int, **algo) -> list[float]:
    """The returned controllers' values of a seed-batched search over seeds 0 .. seeds − 1."""
    cfg = gdice_cfg(env, **algo)
    cfg["seeds"] = seeds
    summary = run_experiment(validate(cfg), tmp_path).summary
    return summary["values"]


def test_gdice_with_two_nodes_reaches_the_recycling_optimum_in_every_seed(tmp_path):
    values = run_seeds(tmp_path, {"name": "recycling"}, 3, nodes=2, iterations=50, samples=200, elites=10, alpha=0.1)
    assert values == pytest.approx([31.496063] * 3, abs=1e-6)


def test_cross_entropy_on_the_three_step_policy_tree_finds_the_dectiger_optimum(tmp_path):
    values = run_seeds(tmp_path, {"name": "dectiger", "horizon": 3}, 10, structure="tree", iterations=50,
                       samples=100, elites=10, alpha=0.2)
    assert sum(v == pytest.approx(5.190812, abs=1e-6) for v in values) >= 9


@pytest.mark.parametrize("env", [{"name": "recycling"}, {"name": "namo"}])
def test_a_seed_batched_search_equals_each_seeds_own_run(tmp_path, env):
    algo = dict(nodes=3, iterations=4, samples=10, elites=3, rollouts=30, final_rollouts=500, controller="mealy",
                inject="maxent", inject_patience=1, inject_tol=1.0)
    batched = gdice_cfg(env, **algo)
    batched["seeds"] = 2
    run_experiment(validate(batched), tmp_path / "batched")
    for seed in (0, 1):
        alone = run_gdice(tmp_path, env, seed, **algo)
        rows = read_metrics(tmp_path / f"seed{seed}" / "metrics.csv")
        together = read_metrics(tmp_path / "batched" / f"seed={seed}" / "metrics.csv")
        strip = lambda rs: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rs]  # noqa: E731
        assert repr(strip(together)) == repr(strip(rows))
        assert alone["value"] == read_json(tmp_path / "batched" / f"seed={seed}" / "summary.json")["value"]


def test_smoothing_towards_identical_elites_gives_one_minus_one_minus_alpha_to_the_k():
    space = ControllerSpace((3, 3), 3, 2)
    dist = FSCDistribution.uniform(space, 1)
    elite = dist.sample(1, [torch.Generator().manual_seed(0)])
    weight = torch.ones(1, 1)
    alpha, start = 0.3, dist.act.clone()
    chosen = torch.nn.functional.one_hot(elite.act[0, 0], 3).double().unsqueeze(0)  # [1, n, N, 1, A]
    for k in range(1, 6):
        dist = dist.smoothed(dist.frequencies(elite, weight), alpha)
        expected = chosen * (1 - (1 - alpha) ** k) + (1 - alpha) ** k * start
        assert torch.allclose(dist.act, expected, atol=1e-12)
        assert torch.allclose(dist.act.sum(-1), torch.ones(1, 2, 2, 1, dtype=torch.float64))
        assert torch.allclose(dist.next.sum(-1), torch.ones(1, 2, 2, 3, dtype=torch.float64))


def test_alpha_one_gives_the_elite_frequencies_and_alpha_zero_leaves_the_distribution():
    space = ControllerSpace((3, 3), 3, 2)
    dist = FSCDistribution.uniform(space, 1)
    elites = dist.sample(4, [torch.Generator().manual_seed(1)])
    weight = torch.tensor([[1.0, 1.0, 1.0, 0.0]])  # the last sample is no elite
    freq = torch.nn.functional.one_hot(elites.act[0, :3], 3).double().mean(0)
    assert torch.allclose(dist.smoothed(dist.frequencies(elites, weight), 1.0).act[0], freq)
    same = dist.smoothed(dist.frequencies(elites, weight), 0.0)
    assert torch.equal(same.act, dist.act) and torch.equal(same.next, dist.next)
    none = dist.frequencies(elites, torch.zeros(1, 4))  # no elite: nothing to move towards
    assert torch.equal(none.act, dist.act)


def test_only_samples_at_least_the_previous_worst_elite_become_elites():
    values = torch.tensor([[3.0, 7.0, 5.0, 1.0, 6.0]], dtype=torch.float64)
    order, elite = select_elites(values, torch.tensor([5.0], dtype=torch.float64), 3)
    assert order.tolist() == [[1, 4, 2]] and elite.tolist() == [[True, True, True]]
    order, elite = select_elites(values, torch.tensor([6.5], dtype=torch.float64), 3)
    assert order[0, 0].item() == 1 and elite.tolist() == [[True, False, False]]
    order, elite = select_elites(values, torch.tensor([-math.inf], dtype=torch.float64), 2)
    assert order.tolist() == [[1, 4]] and elite.all()


def procedure(tmp_path, env: dict, **algo) -> GDiceProcedure:
    exp = validate(gdice_cfg(env, **algo))
    return GDiceProcedure(exp, RunContext(tmp_path, progress=False))


def test_the_worst_elite_threshold_best_so_far_and_injection_follow_the_algorithm(tmp_path, monkeypatch):
    """With stubbed values: V_w is −∞ at first, then the lowest elite; samples below it are no elites; the best
    value is the running maximum; an injection resets V_w to −∞."""
    proc = procedure(tmp_path, {"name": "dectiger", "horizon": 2}, samples=4, elites=2, inject="maxent",
                     inject_patience=2, inject_tol=0.0, inject_threshold=None)
    scripted = iter([[1.0, 4.0, 2.0, 3.0], [5.0, 2.5, 2.0, 0.0], [1.0, 1.0, 1.0, 1.0], *[[5.0] * 4] * 3,
                     [0.0, 9.0, 0.0, 0.0]])
    monkeypatch.setattr(proc, "values", lambda fsc, salt: torch.tensor([next(scripted)], dtype=torch.float64))
    assert proc.worst.item() == -math.inf
    stats = proc.step()
    assert proc.worst.item() == 3.0 and proc.best.item() == 4.0 and stats["elite_mean"].item() == 3.5
    proc.step()  # only 5.0 reaches 3.0: the only elite
    assert proc.worst.item() == 5.0 and proc.best.item() == 5.0
    stats = proc.step()  # nothing reaches 5.0: no elite, no update of V_w, the best stays
    assert proc.worst.item() == 5.0 and math.isnan(stats["elite_mean"].item()) and proc.best.item() == 5.0
    assert not stats["injected"].item()
    proc.step()
    stats = proc.step()  # an iteration without elites is no sign of having settled
    assert not stats["injected"].item() and proc.worst.item() == 5.0
    stats = proc.step()  # the elite mean settled at 5 for patience + 1 iterations: the gate opens
    assert stats["injected"].item() == 1.0 and proc.worst.item() == -math.inf
    proc.step()
    assert proc.best.item() == 9.0


def test_maximal_entropy_injection_raises_entropy_and_touches_only_degenerate_distributions():
    space = ControllerSpace((3, 3), 3, 2)
    dist = FSCDistribution.uniform(space, 2)
    elite = dist.sample(1, [torch.Generator().manual_seed(0)] * 2)
    sharp = dist.smoothed(dist.frequencies(elite, torch.ones(2, 1)), 1.0)  # degenerate everywhere
    sharp.act[:, :, 0] = dist.act[:, :, 0]  # node 0's action stays uniform
    low = sharp.injected(0.03, torch.tensor([True, False]), threshold=0.02)
    assert (low.mean_entropy()[0] > sharp.mean_entropy()[0]) and torch.equal(low.act[1], sharp.act[1])
    assert torch.equal(low.act[0, :, 0], sharp.act[0, :, 0]), "a distribution above the threshold is not touched"
    assert torch.allclose(low.act[0, :, 1], 0.97 * sharp.act[0, :, 1] + 0.01)
    closed = sharp.injected(0.03, torch.tensor([False, False]), threshold=None)
    assert torch.equal(closed.act, sharp.act) and torch.equal(closed.next, sharp.next)


def test_the_gate_opens_only_after_the_elite_mean_settled_for_patience_iterations():
    settled = torch.tensor([[1.0, 5.0, 5.0, 5.0], [5.0, 5.0, 5.0, 5.2], [5.0, 5.0, math.nan, 5.0]])
    assert converged(settled, 3, 0.01).tolist() == [False, False, False]
    assert converged(settled[:, 1:], 2, 0.01).tolist() == [True, False, False]
    assert converged(settled[:, :2], 3, 0.01).tolist() == [False, False, False], "too short a history"


def test_the_schedules():
    from algorithms.fsc.gdice import GDiceConfig
    dynamic = GDiceConfig(alpha=0.5, schedule="dynamic", schedule_beta=15.0)
    assert alphas(dynamic, 1) == 0.5 and alphas(dynamic, 1000) < 0.01
    assert all(alphas(dynamic, k + 1) <= alphas(dynamic, k) for k in range(1, 50))
    linear = GDiceConfig(noise="linear", noise_max=0.02, noise_rate=1 / 2000)
    assert noise_level(linear, 1) == pytest.approx(0.02 - 1 / 2000) and noise_level(linear, 40) == 0.0
    assert noise_level(GDiceConfig(), 1) == 0.0


def test_an_agents_sampled_tables_depend_only_on_its_own_distribution():
    space = ControllerSpace((3, 3), 3, 3)
    dist = FSCDistribution.uniform(space, 1)
    changed = FSCDistribution(dist.act.clone(), dist.next.clone(), space)
    changed.act[:, 1] = torch.tensor([0.9, 0.05, 0.05], dtype=torch.float64)
    changed.next[:, 1] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    a = dist.sample(50, [torch.Generator().manual_seed(4)])
    b = changed.sample(50, [torch.Generator().manual_seed(4)])
    assert torch.equal(a.act[:, :, 0], b.act[:, :, 0]) and torch.equal(a.next[:, :, 0], b.next[:, :, 0])
    assert not torch.equal(a.act[:, :, 1], b.act[:, :, 1])
    assert (b.next[:, :, 1] == 2).all()


def test_a_centralized_distribution_is_one_shared_by_the_agents():
    space = ControllerSpace((3, 3), 3, 2)
    dist = FSCDistribution.uniform(space, 1, centralized=True)
    assert dist.act.shape[1] == 1
    elites = dist.sample(10, [torch.Generator().manual_seed(0)])
    assert not torch.equal(elites.act[:, :, 0], elites.act[:, :, 1]), "each agent samples its own controller"
    pooled = torch.nn.functional.one_hot(elites.act[0], 3).double().mean((0, 1))  # over elites and agents
    assert torch.allclose(dist.smoothed(dist.frequencies(elites, torch.ones(1, 10)), 1.0).act[0, 0], pooled)


def test_draws_never_pick_a_zero_probability_entry_and_follow_the_probabilities():
    probs = torch.tensor([0.2, 0.0, 0.5, 0.3, 0.0], dtype=torch.float64)
    u = torch.rand(200_000, 1, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    draws = categorical_draws(probs.view(1, -1), u).view(-1)
    freq = torch.bincount(draws, minlength=5).double() / draws.numel()
    assert freq[1] == 0 and freq[4] == 0
    assert torch.allclose(freq, probs, atol=0.005)


def test_a_killed_search_resumes_to_the_uninterrupted_run(tmp_path, monkeypatch):
    cfg = gdice_cfg({"name": "namo"}, iterations=6, samples=6, elites=2, rollouts=20, checkpoint_every=2,
                    inject="maxent", noise="linear", controller="mealy", final_rollouts=500)
    whole = tmp_path / "whole"
    run_experiment(validate(cfg), whole)
    cut = tmp_path / "cut"
    run_killed_in_checkpoint(validate(cfg), cut, monkeypatch, which=2)
    run_experiment(validate(cfg), cut, resume=True)

    def rows(run):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(run / "metrics.csv")]

    assert len(rows(whole)) == 6 and repr(rows(cut)) == repr(rows(whole))  # repr: NaN equals NaN


# ---------------------------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("algo,env,message", [
    ({"nodes": 0}, {"name": "dectiger"}, r"algo.nodes must be ≥ 1"),
    ({"samples": 4, "elites": 5}, {"name": "dectiger"}, r"algo.elites \(N_b = 5\) must be at most algo.samples"),
    ({"alpha": 0.0}, {"name": "dectiger"}, r"algo.alpha must be > 0.0"),
    ({"alpha": 1.5}, {"name": "dectiger"}, r"algo.alpha must be > 0.0 and ≤ 1.0"),
    ({"inject_rate": 1.0}, {"name": "dectiger"}, r"algo.inject_rate must be ≥ 0.0 and < 1.0"),
    ({"evaluator": "exact", "nodes": 40, "controller": "mealy"}, {"name": "dectiger"},
     r"product space of .* states \(the cap is 4,096\): use algo.evaluator=mc"),
    ({"evaluator": "exact"}, {"name": "namo"}, r"needs an explicit model .* use algo.evaluator=mc"),
    ({}, {"name": "multitask", "tasks": [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 4}]},
     r"algo=gdice samples controllers over observation indices and needs discrete observations, but env=multitask"),
    ({"structure": "tree"}, {"name": "mast"}, r"algo.structure=tree: a policy tree of 50 steps"),
])
def test_bad_search_configs_are_refused_in_one_sentence(algo, env, message):
    with pytest.raises(ConfigError, match=message):
        validate(gdice_cfg(env, **algo))


@pytest.mark.slow
def test_a_dpomdp_file_that_does_not_parse_stops_the_cli_with_its_line(tmp_path):
    bad = tmp_path / "bad.dpomdp"
    bad.write_text("agents: 2\ndiscount: 0.9\nstates: 2\nactions:\n2\n")
    proc = run_cli("run.py", "algo=gdice", "env=dpomdp", f"env.path={bad}", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {bad}:4: actions needs one line per agent (2), got 1."
