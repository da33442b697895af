"""SK-FSA controllers and their weighted kernel logistic regression (docs/SPEC.md §3.10): the KLR gradient, the
bundle weights, the reduction to G-DICE's weighted per-observation MLE, the simplex, and the executor."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pytest
import torch
from conftest import run_killed_in_checkpoint, smoke_config

from algorithms import algo_config
from algorithms.fsc.controllers import (
    ControllerSpace,
    FSCBatch,
    FSCPolicy,
    StochasticFSC,
    StochasticFSCPolicy,
)
from algorithms.fsc.epscko import EpsckoProcedure, point_weights, stack
from algorithms.fsc.maps import node_maps
from algorithms.fsc.skfsa import (
    SKFSA,
    Decisions,
    SKFSAPolicy,
    batched_lbfgs,
    bundle_weights,
    fit_klr,
    klr_gradient,
    klr_objective,
    rbf,
)
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from envs.evaluation import discounted_returns
from experiments.evaluate import maps_run
from runtime.config import validate
from runtime.run import run_experiment

f64 = torch.float64


def test_klr_gradient_is_autograd_of_the_weighted_log_likelihood():
    g = torch.Generator().manual_seed(0)
    P, Q, J, M, N = 3, 4, 7, 6, 5
    K = torch.rand(P, J, M, generator=g, dtype=f64)
    y = torch.randint(0, N, (P, J), generator=g)
    c = torch.rand(P, Q, J, generator=g, dtype=f64)
    W = torch.randn(P, Q, M, N, generator=g, dtype=f64, requires_grad=True)
    (auto,) = torch.autograd.grad(klr_objective(W, K, y, c, 0.3).sum(), W)
    assert torch.allclose(klr_gradient(W.detach(), K, y, c, 0.3), auto, atol=1e-12)


def test_the_fit_reaches_the_maximum_of_every_problem_and_a_problem_does_not_depend_on_its_batch_mates():
    g = torch.Generator().manual_seed(1)
    P, Q, M, N = 4, 3, 8, 4
    x = torch.rand(P, M, 2, generator=g, dtype=f64)
    K = rbf(x, x, 0.4)
    y = torch.randint(0, N, (P, M), generator=g)
    c = torch.rand(P, Q, M, generator=g, dtype=f64)
    W = fit_klr(K, y, c, N, l2=0.05, iterations=200)
    assert klr_gradient(W, K, y, c, 0.05).abs().max() < 1e-6
    alone = fit_klr(K[2:3], y[2:3], c[2:3], N, l2=0.05, iterations=200)
    assert torch.allclose(alone, W[2:3], atol=1e-7)


def test_batched_lbfgs_minimizes_independent_quadratics():
    A = torch.stack([torch.diag(torch.tensor([1.0, 10.0, 100.0], dtype=f64)),
                     torch.tensor([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]], dtype=f64)])
    b = torch.tensor([[1.0, -2.0, 3.0], [0.5, 0.5, -1.0]], dtype=f64)

    def fg(x, rows=None):
        Ax = torch.einsum("rij,rj->ri", A, x)
        return 0.5 * (x * Ax).sum(-1) - (b * x).sum(-1), Ax - b

    x = batched_lbfgs(fg, torch.zeros(2, 3, dtype=f64), iterations=100, tol=1e-10)
    assert torch.allclose(x, torch.linalg.solve(A, b), atol=1e-8)


def test_bundle_weights_sum_to_one_and_are_repeated_smoothing_of_disjoint_one_hot_bundles():
    alpha, L, N = 0.3, 5, 6
    w = bundle_weights(L, alpha)
    assert math.isclose(float(w.sum()), 1.0, abs_tol=1e-12)
    assert torch.allclose(w, torch.tensor([0.7**4, 0.3 * 0.7**3, 0.3 * 0.7**2, 0.3 * 0.7, 0.3], dtype=f64))
    bundles = torch.nn.functional.one_hot(torch.arange(L), N).double()  # bundle b: all its mass on node b
    theta = bundles[0]
    for b in range(1, L):
        theta = alpha * bundles[b] + (1 - alpha) * theta
    assert torch.allclose(theta, (w.unsqueeze(-1) * bundles).sum(0))
    assert bundle_weights(1, alpha).tolist() == [1.0]


def test_klr_with_an_indicator_kernel_and_no_l2_is_the_weighted_per_observation_mle_of_gdice():
    """One-hot observations, a kernel that is 1 on equal observations and 0 otherwise, λ = 0: each observation's
    fitted distribution over next nodes is the weighted frequency of the next nodes taken on it."""
    g = torch.Generator().manual_seed(2)
    n_obs, N, J = 3, 3, 60
    seen = torch.arange(J) % n_obs
    obs = torch.nn.functional.one_hot(seen, n_obs).double().unsqueeze(0)
    K = rbf(obs, obs, 1e-3)  # exp(−1/(2·10⁻⁶)) = 0 off the diagonal blocks
    assert set(K.unique().tolist()) == {0.0, 1.0}
    y = torch.cat([torch.arange(N).repeat(n_obs), torch.randint(0, N, (J - N * n_obs,), generator=g)]).unsqueeze(0)
    c = torch.rand(1, 1, J, generator=g, dtype=f64) + 0.1  # every (observation, next node) has weight
    W = fit_klr(K, y, c, N, l2=0.0, iterations=500, tol=1e-11)
    fitted = torch.softmax(torch.einsum("pjm,pqmn->pqjn", K, W), -1)[0, 0]  # [J, N]
    for o in range(n_obs):
        mine = seen == o
        mle = torch.zeros(N, dtype=f64).index_add_(0, y[0, mine], c[0, 0, mine]) / c[0, 0, mine].sum()
        assert torch.allclose(fitted[mine], mle.expand(int(mine.sum()), N), atol=1e-6)


def test_point_weights_make_a_nodes_fit_the_bundle_weighted_mean_of_each_bundles_frequencies():
    """Bundle b's transitions from node q share w_b equally: a node's weighted frequencies are Σ_b w_b·freq_b
    (over the bundles holding transitions from q, renormalized), as repeated smoothing of the bundles gives."""
    start = torch.tensor([0, 0, 0, 1, 0, 0, 1, 1])
    bundle = torch.tensor([0, 0, 0, 0, 1, 1, 2, 2])
    mask = torch.tensor([True] * 7 + [False])
    w = bundle_weights(3, 0.4)
    c = point_weights(start, bundle, mask, w, nodes=2)
    assert torch.allclose(c[0], torch.tensor([w[0] / 3] * 3 + [0] + [w[1] / 2] * 2 + [0, 0], dtype=f64))
    assert torch.allclose(c[1], torch.tensor([0, 0, 0, w[0], 0, 0, w[2], 0], dtype=f64))
    assert math.isclose(float(c[0].sum()), float(w[0] + w[1]))


def test_all_zero_weights_give_uniform_transitions_and_outputs_stay_on_the_simplex():
    g = torch.Generator().manual_seed(3)
    x = torch.rand(2, 10, 2, generator=g, dtype=f64)
    K = rbf(x, x, 0.5)
    y = torch.randint(0, 4, (2, 10), generator=g)
    W = fit_klr(K, y, torch.zeros(2, 4, 10, dtype=f64), 4, l2=0.1)
    assert W.abs().max() == 0
    fsc = SKFSA.uniform(2, (3, 2), 4, 2, 0.5)
    fsc = SKFSA(fsc.act[:, :1], x.unsqueeze(1), torch.ones(2, 1, 10, dtype=torch.bool),
                torch.randn(2, 1, 4, 10, 4, generator=g, dtype=f64) * 5, torch.tensor([[[0.0, 0.2, 0.5, 1.0]]] * 2,
                                                                                       dtype=f64), 0.5)
    rows = fsc.transitions(torch.rand(2, 7, 1, 2, generator=g, dtype=f64) * 3)
    assert (rows >= 0).all() and torch.allclose(rows.sum(-1), torch.ones_like(rows[..., 0]))
    assert torch.allclose(rows[..., 3, :], torch.full_like(rows[..., 3, :], 0.25))  # ε = 1: uniform
    zero = SKFSA(fsc.act, fsc.basis, fsc.basis_mask, torch.zeros_like(fsc.weights), torch.zeros_like(fsc.mix), 0.5)
    assert torch.allclose(zero.transitions(torch.rand(2, 3, 1, 2, generator=g, dtype=f64)), torch.full((2, 3, 1, 4, 4),
                                                                                                        0.25, dtype=f64))


def test_entropy_of_uniform_controllers_is_one_and_of_a_peaked_transition_below():
    fsc = SKFSA.uniform(1, (4, 2), 3, 2, 0.3)
    h_act, h_next = fsc.entropies()
    assert torch.allclose(h_act, torch.ones_like(h_act)) and torch.allclose(h_next, torch.ones_like(h_next))
    basis = torch.tensor([[[[1.0, 1.0], [2.0, 2.0]]] * 2], dtype=f64)
    W = torch.zeros(1, 2, 3, 2, 3, dtype=f64)
    W[0, :, 1, :, 2] = 50.0  # node 1 always moves to node 2 near its kernel points
    peaked = SKFSA(fsc.act, basis, torch.ones(1, 2, 2, dtype=torch.bool), W, torch.zeros(1, 2, 3, dtype=f64), 0.3)
    h_next = peaked.entropies()[1]
    assert h_next[0, :, 1].max() < 0.05 and torch.allclose(h_next[0, :, 0], torch.ones(2, dtype=f64))


def test_the_executor_moves_only_the_agents_that_decide_and_records_their_decisions():
    g = torch.Generator().manual_seed(4)
    S, B, n, N = 2, 3, 2, 3
    fsc = SKFSA.uniform(S, (2, 2), N, 2, 0.5)
    fsc.act = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], dtype=f64).expand(S, n, N, 2).clone()
    policy = SKFSAPolicy(fsc, S * B, [torch.Generator().manual_seed(s) for s in (5, 6)], record=4)
    obs = torch.rand(S * B, n, 2, generator=g, dtype=f64)
    first = policy.act(obs, torch.ones(S * B, dtype=torch.bool), torch.ones(S * B, n, dtype=torch.bool))
    assert (first == 0).all() and (policy.node == 0).all()  # node 0 acts 0
    decide = torch.zeros(S * B, n, dtype=torch.bool)
    decide[:, 1] = True
    for _ in range(5):
        nodes_before = policy.node.clone()
        actions = policy.act(obs, torch.zeros(S * B, dtype=torch.bool), decide)
        assert (policy.node[..., 0] == nodes_before[..., 0]).all() and (actions[:, 0] == 0).all()
        assert (actions.view(S, B, n)[..., 1] == fsc.act[0, 1, policy.node[..., 1]].argmax(-1)).all()
    rec = policy.record
    assert rec.count[..., 0].eq(1).all() and rec.count[..., 1].eq(4).all()  # the record holds 4 decisions
    assert rec.start[..., 0].eq(-1).all() and rec.valid[..., 1, :].all() and not rec.valid[..., 0, 1:].any()
    assert (rec.end[..., 1, :-1] == rec.start[..., 1, 1:]).all()  # a decision leaves the node the last entered


def test_a_runs_draws_do_not_depend_on_the_runs_batched_beside_it():
    g = torch.Generator().manual_seed(7)
    fscs = []
    for s in range(2):
        base = SKFSA.uniform(1, (3, 3), 3, 2, 0.5)
        M = 4 + 2 * s
        fscs.append(SKFSA(torch.softmax(torch.randn(1, 2, 3, 3, generator=g, dtype=f64), -1),
                          torch.rand(1, 2, M, 2, generator=g, dtype=f64), torch.ones(1, 2, M, dtype=torch.bool),
                          torch.randn(1, 2, 3, M, 3, generator=g, dtype=f64), base.mix, 0.5))
    obs = torch.rand(6, 4, 2, 2, generator=g, dtype=f64)
    both = SKFSAPolicy(stack(fscs), 8, [torch.Generator().manual_seed(s) for s in (1, 2)])
    alone = SKFSAPolicy(fscs[1], 4, [torch.Generator().manual_seed(2)])
    for t in range(6):
        init = torch.full((8,), t == 0)
        a = both.act(torch.cat([obs[t], obs[t]]), init, torch.ones(8, 2, dtype=torch.bool))
        b = alone.act(obs[t], init[:4], torch.ones(4, 2, dtype=torch.bool))
        assert torch.equal(a[4:], b)


@pytest.mark.parametrize("sigma", [0.0, -1.0])
def test_a_kernel_radius_that_is_not_positive_is_refused(sigma):
    with pytest.raises(ConfigError, match="sigma"):
        algo_config({"name": "epscko", "sigma": sigma})


# ---------------------------------------------------------------------------------------------- algo=epscko

NUCLEAR = {"name": "nuclear"}
SMALL = {"iterations": 4, "samples": 12, "elites": 3, "final_rollouts": 100, "checkpoint_every": 2,
         "fit_iterations": 15, "max_basis": 64}


def epscko_cfg(env: dict = NUCLEAR, **algo) -> dict:
    return smoke_config(env, {"name": "epscko", **algo}, progress=False)


def rows_of(path):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "fit_s")} for r in read_metrics(path)]


def test_a_killed_epscko_search_resumes_to_the_uninterrupted_run(tmp_path, monkeypatch):
    cfg = epscko_cfg(**SMALL, inject="maxent", inject_patience=1, inject_tol=10.0)  # the gate opens at once
    run_experiment(validate(cfg), tmp_path / "whole")
    run_killed_in_checkpoint(validate(cfg), tmp_path / "cut", monkeypatch, which=2)
    run_experiment(validate(cfg), tmp_path / "cut", resume=True)
    whole = rows_of(tmp_path / "whole" / "metrics.csv")
    assert len(whole) == 4 and repr(rows_of(tmp_path / "cut" / "metrics.csv")) == repr(whole)
    assert any(r["injected"] == 1.0 for r in whole)
    summary = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert summary["value"] == json.loads((tmp_path / "whole" / "summary.json").read_text())["value"]


def test_a_seed_batched_epscko_search_equals_each_seeds_own_run(tmp_path):
    batched = epscko_cfg(**SMALL)
    batched["seeds"] = 2
    run_experiment(validate(batched), tmp_path / "batched")
    for seed in (0, 1):
        alone = epscko_cfg(**SMALL)
        alone["seed"] = seed
        run_experiment(validate(alone), tmp_path / f"alone{seed}")
        mine = rows_of(tmp_path / f"alone{seed}" / "metrics.csv")
        together = rows_of(tmp_path / "batched" / f"seed={seed}" / "metrics.csv")
        assert [r["value"] for r in mine] == [r["value"] for r in together]
        for a, b in zip(mine, together, strict=True):  # the KLR fits agree to rounding
            assert all(math.isclose(a[k], b[k], rel_tol=1e-9, abs_tol=1e-9) or (a[k] != a[k] and b[k] != b[k])
                       for k in a)


@pytest.mark.slow
def test_epscko_learns_controllers_that_beat_the_uniform_one_on_the_nuclear_domain(tmp_path):
    cfg = epscko_cfg(iterations=15, samples=100, elites=10, final_rollouts=4000, fit_iterations=30)
    run_experiment(validate(cfg), tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    first = read_metrics(tmp_path / "metrics.csv")[0]["value"]  # iteration 1: the uniform controllers
    uniform = SKFSA.uniform(1, (4, 4, 4), 6, 2, 0.5)
    env = make_env(NUCLEAR, num_envs=4000, seed=99)
    policy = SKFSAPolicy(uniform, 4000, [torch.Generator().manual_seed(1)])
    random_value = float(discounted_returns(policy.act, env, 0.9, 99, continuous=True).mean())
    assert abs(first - random_value) < 0.1
    assert summary["value"] > random_value + 6 * summary["value_se"] + 0.05


def test_the_controllers_of_agents_whose_macro_action_goes_on_do_not_move():
    env = make_env({"name": "nuclear", "discretize": 3}, num_envs=64, seed=3)
    space = ControllerSpace((4, 4, 4), 9, 4)
    g = torch.Generator().manual_seed(0)
    fsc = FSCBatch(torch.randint(0, 4, (1, 3, 4, 1), generator=g), torch.randint(0, 4, (1, 3, 4, 9), generator=g),
                   space)
    for policy in (FSCPolicy(fsc, torch.zeros(64, dtype=torch.long)),
                   StochasticFSCPolicy(StochasticFSC.of(fsc), torch.zeros(64, dtype=torch.long),
                                       [torch.Generator().manual_seed(1)])):
        td = env.reset()
        index, init, waited = td.get(("agents", "observation_index")), torch.ones(64, dtype=torch.bool), 0
        action = policy.act(index, init, env.decisions())
        for _ in range(30):
            env.advance(action)
            decide, before, last = env.decisions(), policy.at.clone(), action
            action = policy.act(env.observation_index(), torch.zeros(64, dtype=torch.bool), decide)
            assert torch.equal(policy.at[~decide], before[~decide]) and torch.equal(action[~decide], last[~decide])
            waited += int((~decide).sum())
        assert waited > 0


@pytest.mark.parametrize("algo,env,message", [
    ({"queue": 0}, NUCLEAR, r"algo.queue must be ≥ 1"),
    ({"samples": 4, "elites": 5}, NUCLEAR, r"algo.elites \(N_b = 5\) must be at most algo.samples"),
    ({}, {"name": "dectiger"}, r"algo=epscko learns controllers over continuous observations, but env=dectiger "
                               r"has discrete ones only: use algo=gdice"),
    ({}, {"name": "nuclear", "discretize": -1}, r"env.discretize must be ≥ 0"),
])
def test_bad_epscko_configs_are_refused_in_one_sentence(algo, env, message):
    with pytest.raises(ConfigError, match=message):
        validate(epscko_cfg(env, **algo))


@pytest.mark.parametrize("algo,env", [({"name": "epscko", **SMALL}, NUCLEAR),
                                      ({"name": "gdice", "iterations": 2, "samples": 6, "elites": 2, "rollouts": 10,
                                        "final_rollouts": 100, "nodes": 3}, {"name": "nuclear", "discretize": 3})])
def test_the_maps_of_a_returned_controller_follow_its_tables(tmp_path, algo, env):
    cfg = smoke_config(env, algo, progress=False)
    exp = validate(cfg)
    run_experiment(exp, tmp_path)
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text(json.dumps(cfg))  # JSON is YAML
    maps = node_maps(exp, tmp_path, episodes=200, resolution=10)
    saved = torch.load(tmp_path / "policy.pt", weights_only=False)
    N = maps.next_node.shape[0]
    assert maps.nodes.min() >= 0 and maps.nodes.max() < N and len(maps.points) == len(maps.nodes) > 0
    if algo["name"] == "gdice":  # cell (x, y) → next[q, x·d + y]; the maps' rows run over y
        d = env["discretize"]
        x, y = torch.meshgrid(torch.arange(10), torch.arange(10), indexing="xy")
        cell = ((x * d // 9).clamp(max=d - 1)) * d + (y * d // 9).clamp(max=d - 1)
        assert torch.equal(maps.next_node, saved["next"][0][:, cell])
    else:
        fsc = SKFSA.from_state(saved["best"])
        assert maps.actions == fsc.act[0, 0].argmax(-1).tolist()
    assert maps_run(tmp_path).is_file()


def test_the_executors_rows_are_the_transition_functions_at_the_current_nodes():
    g = torch.Generator().manual_seed(8)
    S, B, n, N, M = 2, 5, 3, 4, 7
    fsc = SKFSA(torch.full((S, n, N, 2), 0.5, dtype=f64), torch.rand(S, n, M, 2, generator=g, dtype=f64),
                torch.rand(S, n, M, generator=g) > 0.3, torch.randn(S, n, N, M, N, generator=g, dtype=f64),
                torch.rand(S, n, N, generator=g, dtype=f64) * 0.5, 0.4)
    obs = torch.rand(S, B, n, 2, generator=g, dtype=f64)
    node = torch.randint(0, N, (S, B, n), generator=g)
    where = torch.rand(S, B, n, generator=g) > 0.4
    full = fsc.transitions(obs).gather(3, node.view(S, B, n, 1, 1).expand(S, B, n, 1, N)).squeeze(3)
    rows = fsc.rows_at(obs, node, where)
    assert torch.allclose(rows[where], full[where], atol=1e-12)
    assert torch.allclose(rows[~where], torch.full_like(rows[~where], 1 / N))


# ---------------------------------------------------------------------------------------------- the search's updates
def _record(S, E, n, K):
    rec = Decisions.empty(S, E, n, K, 2, "cpu")
    rec.valid[:] = True
    rec.start[..., 1:] = 0
    return rec


def test_a_run_without_elites_pushes_no_bundle_and_a_run_with_pushes_its_transitions_last():
    S, E, n, K, L = 2, 2, 1, 3, 3
    queue = {"obs": torch.zeros(S, n, L, E * K, 2, dtype=f64),
             "start": torch.zeros(S, n, L, E * K, dtype=torch.long),
             "end": torch.zeros(S, n, L, E * K, dtype=torch.long),
             "valid": torch.zeros(S, n, L, E * K, dtype=torch.bool)}
    queue["valid"][:, :, -1] = True  # an old bundle in the newest slot
    me = SimpleNamespace(info=SimpleNamespace(n_agents=n), queue=queue, filled=torch.tensor([1, 1]),
                         cfg=SimpleNamespace(queue=L))
    EpsckoProcedure.push(me, _record(S, E, n, K), torch.tensor([[0, 1], [0, 1]]),
                         torch.tensor([[True, True], [False, False]]))
    assert me.filled.tolist() == [2, 1]
    assert me.queue["valid"][1, 0, -1].all()  # run 1 keeps its bundle where it was
    assert me.queue["valid"][0, 0, -1].sum() == E * (K - 1)  # run 0's newest: the k ≥ 1 transitions only


def test_the_macro_action_update_counts_each_action_at_the_node_it_was_chosen_in():
    S, E, n, K, N, A = 1, 1, 1, 2, 3, 4
    rec = _record(S, E, n, K)
    rec.end[..., 0], rec.action[..., 0] = 0, 1
    rec.start[..., 1], rec.end[..., 1], rec.action[..., 1] = 0, 2, 3
    act = torch.full((S, n, N, A), 1 / A, dtype=f64)
    me = SimpleNamespace(fsc=SimpleNamespace(act=act), device="cpu", cfg=SimpleNamespace(alpha=1.0))
    new = EpsckoProcedure.act_update(me, rec, torch.tensor([[0]]), torch.tensor([[True]]))
    assert new[0, 0, 0].tolist() == [0, 1, 0, 0] and new[0, 0, 2].tolist() == [0, 0, 0, 1]
    assert torch.allclose(new[0, 0, 1], act[0, 0, 1])  # a node the elites never reached keeps its distribution


def test_the_refit_weighs_bundles_not_transitions():
    """One observation, node 0: the older bundle moves to node 1 three times, the newer to node 2 once; at α = ½ both
    bundles weigh ½, so the fit is (0, ½, ½) (counting transitions would give ¾ / ¼)."""
    S, n, L, P, N = 1, 1, 2, 4, 3
    queue = {"obs": torch.full((S, n, L, P, 2), 1.0, dtype=f64), "start": torch.zeros(S, n, L, P, dtype=torch.long),
             "end": torch.zeros(S, n, L, P, dtype=torch.long), "valid": torch.zeros(S, n, L, P, dtype=torch.bool)}
    queue["valid"][0, 0, 0, :3], queue["end"][0, 0, 0, :3] = True, 1
    queue["valid"][0, 0, 1, 0], queue["end"][0, 0, 1, 0] = True, 2
    cfg = SimpleNamespace(nodes=N, alpha=0.5, max_basis=64, sigma=0.5, l2=0.0, fit_iterations=300)
    me = SimpleNamespace(cfg=cfg, queue=queue, device="cpu", filled=torch.tensor([2]),
                         generators=[torch.Generator().manual_seed(0)], fsc=SKFSA.uniform(S, (2,), N, 2, 0.5))
    row = EpsckoProcedure.refit(me).transitions(torch.full((1, 1, 1, 2), 1.0, dtype=f64))[0, 0, 0, 0]
    assert torch.allclose(row, torch.tensor([0.0, 0.5, 0.5], dtype=f64), atol=1e-3), row


def test_a_degenerate_action_distribution_has_entropy_zero_and_injection_brings_its_actions_back():
    """At α = 1 a node's distribution can be one-hot: its entropy is normalized by the agent's own action count
    and the injection's uniform share covers every action the agent has (not only those with probability)."""
    fsc = SKFSA.uniform(1, (4, 2), 2, 2, 0.5)
    fsc.act[0, 0, 0] = torch.tensor([0.5, 0.5, 0.0, 0.0], dtype=f64)
    fsc.act[0, 0, 1] = torch.tensor([0.0, 0.0, 1.0, 0.0], dtype=f64)
    h_act = fsc.entropies()[0]
    assert math.isclose(float(h_act[0, 0, 0]), 0.5) and float(h_act[0, 0, 1]) == 0.0
    me = SimpleNamespace(cfg=SimpleNamespace(inject_threshold=0.3, inject_rate=0.1))
    injected = EpsckoProcedure.inject(me, fsc, torch.tensor([True]))
    assert torch.allclose(injected.act[0, 0, 1], torch.tensor([0.025, 0.025, 0.925, 0.025], dtype=f64))
    assert torch.equal(injected.act[0, 1], fsc.act[0, 1])  # agent 1's uniform rows are not injected
