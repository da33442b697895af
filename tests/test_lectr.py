"""LeCTR (docs/SPEC.md §3.5): meta-rewards, what actors and critic see, sessions, cost, saving and loading advisers."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from conftest import run_killed_in_checkpoint, smoke_config

from algorithms.learners.kinds import LearnerConfig
from algorithms.tabular.learners import TabularQLearner
from algorithms.teaching.lectr.meta_rewards import META_REWARDS, qtr_reward, tdg_reward, veg_reward
from algorithms.teaching.lectr.policies import AdvisingPolicies, make_policies
from algorithms.teaching.lectr.procedure import LectrProcedure
from algorithms.teaching.lectr.sessions import SessionBatch
from dectl.context import RunContext
from dectl.schema import ConfigError
from runtime.config import compose, validate
from runtime.run import run_experiment

TINY = {"name": "lectr", "sessions": 8, "rounds": 1, "session_frames": 60, "test_sessions": 4, "test_frames": 60,
        "eval_every": 20, "eval_episodes": 4, "compare": ["no_teaching"]}  # the controls: test_lectr_teaching.py
HALLWAY = {"name": "hallway", "length": 3}


def experiment(**algo):
    return validate(smoke_config(HALLWAY, {**TINY, **algo}))


def procedure(exp, run_dir, resume=False) -> LectrProcedure:
    """LeCTR's procedure on a run directory of its own (what run_experiment builds)."""
    return LectrProcedure(exp, RunContext(run_dir, progress=False, resume=resume))


def learner():
    return TabularQLearner(LearnerConfig(lr=0.5), 3, 2, 0.9, generator=torch.Generator().manual_seed(0))


def test_veg_rewards_a_value_gain_above_the_threshold():
    lrn = learner()
    obs, nxt = torch.tensor([0]), torch.tensor([1])
    before = lrn.q_values(obs).max(-1).values
    lrn.update(obs, torch.tensor([1]), torch.tensor([1.0]), nxt, torch.tensor([True]))  # Q(0, 1): 0 -> 0.5
    after = lrn.q_values(obs).max(-1).values
    assert veg_reward(before, after, 0.0).item() == 1.0
    assert veg_reward(before, after, 0.6).item() == 0.0  # the gain 0.5 is not above τ = 0.6
    before = after
    lrn.update(obs, torch.tensor([0]), torch.tensor([0.0]), nxt, torch.tensor([True]))  # no gain at state 0
    assert veg_reward(before, lrn.q_values(obs).max(-1).values, 0.0).item() == 0.0


def test_sessions_pass_the_veg_threshold_to_the_meta_reward():
    """Wiring: a threshold above any value gain makes VEG 0 at every step; at τ = 0 the early steps earn some."""
    def meta_rewards(threshold):
        exp = experiment(veg_threshold=threshold)
        batch = SessionBatch(exp.algo, exp.env, exp.info, 8, 0, "cpu")
        policies = make_policies(exp.algo, exp.info, "cpu")
        return [batch.step(policies, learn_advisers=True)["meta_reward"] for _ in range(30)]

    assert max(meta_rewards(0.0)) > 0 and max(meta_rewards(10.0)) == 0.0


def test_tdg_is_the_reduction_of_the_td_error_on_that_experience():
    lrn = learner()
    t = (torch.tensor([0]), torch.tensor([1]), torch.tensor([1.0]), torch.tensor([1]), torch.tensor([True]))
    before = lrn.td_error(*t).abs()  # 1.0
    lrn.update(*t)
    after = lrn.td_error(*t).abs()  # (1 − α)·1 = 0.5
    assert tdg_reward(before, after).item() == pytest.approx(0.5)


def test_qtr_is_teacher_importance_of_the_intended_action_where_advised():
    q_t = torch.tensor([[1.0, 0.2, 0.6], [1.0, 0.2, 0.6]])
    r = qtr_reward(q_t, torch.tensor([1, 2]), torch.tensor([True, False]))
    assert r.tolist() == pytest.approx([0.8, 0.0])
    assert qtr_reward(q_t[:1, :2], torch.tensor([2]), torch.tensor([True])).item() == pytest.approx(0.8)


def _grads(output, *inputs):
    grads = torch.autograd.grad(output.sum(), inputs, retain_graph=True, allow_unused=True)
    return [torch.zeros_like(x) if g is None else g for g, x in zip(grads, inputs, strict=True)]


def test_actors_see_only_their_own_meta_observations_and_the_critic_sees_all():
    pol = AdvisingPolicies(2, 3, (3, 3), hidden=8)
    student = torch.randn(4, 2, pol.student_dim, requires_grad=True)
    pair = torch.randn(4, 2, pol.pair_dim, requires_grad=True)
    s_logits, t_logits = pol.logits(student, pair)
    g_student, g_pair = _grads(s_logits[:, 0], student, pair)
    assert g_student[:, 0].abs().sum() > 0  # student 0's actor reads õ_S⁽⁰⁾ ...
    assert g_student[:, 1].abs().sum() == 0 and g_pair.abs().sum() == 0  # ... and nothing else
    g_student, g_pair = _grads(t_logits[:, 1], student, pair)  # pair 1 = (student 1, teacher 0)
    assert g_pair[:, 1].abs().sum() > 0 and g_pair[:, 0].abs().sum() == 0 and g_student.abs().sum() == 0
    request, advice = torch.zeros(4, 2, dtype=torch.long), torch.zeros(4, 2, dtype=torch.long)
    (g_pair,) = _grads(pol.q(pair, request, advice), pair)
    assert (g_pair.abs().sum((0, 2)) > 0).all()  # the critic reads every pair's meta-observation
    q0 = pol.q(pair, request, advice)
    assert not torch.allclose(q0, pol.q(pair, request, advice.fill_(3)))  # and every meta-action


def test_learners_reset_every_session_while_advisers_persist_and_learn(tmp_path, monkeypatch):
    exp = experiment(rounds=3, knowledge="none")  # fresh tables: nothing carried over between sessions
    run = procedure(exp, tmp_path)
    initial = {k: v.clone() for k, v in run.policies.state_dict().items()}
    starts, policies_seen = [], []
    original = SessionBatch.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        starts.append(sum(float(lrn.q.abs().sum() + lrn.visits.sum()) for lrn in self.team.learners))

    monkeypatch.setattr(SessionBatch, "__init__", spy)
    original_round = LectrProcedure._meta_train_round

    def round_spy(self, r, bar):
        out = original_round(self, r, bar)
        policies_seen.append({k: v.clone() for k, v in self.policies.state_dict().items()})
        return out

    monkeypatch.setattr(LectrProcedure, "_meta_train_round", round_spy)
    run.run()
    # 3 rounds + a meta-test batch for LeCTR and each compared method, all fresh
    assert len(starts) == 3 + 1 + len(exp.algo.compare) and all(s == 0 for s in starts)
    changed = [any(not torch.equal(a[k], b[k]) for k in a) for a, b in
               zip([initial, *policies_seen[:-1]], policies_seen, strict=True)]
    assert all(changed), "the advising policies keep learning across rounds"
    rows = list(csv.DictReader(open(tmp_path / "meta_train.csv")))
    assert [int(r["round"]) for r in rows] == [0, 1, 2]


def test_advisers_save_and_load_round_trip(tmp_path):
    run_experiment(experiment(), tmp_path / "a")
    loaded = procedure(experiment(rounds=0, advisers=str(tmp_path / "a")), tmp_path / "b")
    saved = torch.load(tmp_path / "a" / "advisers.pt", weights_only=True)["policies"]
    for k, v in loaded.policies.state_dict().items():
        assert torch.equal(v, saved[k])
    loaded.run()
    # the same frozen advisers on the same held-out seeds give the same meta-test
    assert (tmp_path / "a" / "metrics.csv").read_text() == (tmp_path / "b" / "metrics.csv").read_text()
    with pytest.raises(ConfigError, match="holds no advisers.pt"):
        procedure(experiment(advisers=str(tmp_path)), tmp_path / "c")
    older = torch.load(tmp_path / "a" / "advisers.pt", weights_only=True)  # saved before the adapted bonus
    del older["policies"]["entropy_dual"]
    torch.save(older, tmp_path / "old.pt")
    assert procedure(experiment(rounds=0, advisers=str(tmp_path / "old.pt")), tmp_path / "d").policies.entropy_dual.eq(0).all()


def test_algo_advisors_is_still_accepted_as_algo_advisers():
    assert validate(compose(["algo=lectr", "algo.advisors=runs/a"])).algo.advisers == "runs/a"  # the command line
    assert experiment(advisors="runs/a").algo.advisers == "runs/a"  # a config saved with the earlier spelling
    with pytest.raises(ConfigError, match="algo.advisors is the earlier name of algo.advisers"):
        experiment(advisors="runs/a", advisers="runs/b")


@pytest.mark.slow
def test_a_large_communication_cost_lowers_the_learned_advising_rate(tmp_path):
    def advice_rate(cost):
        exp = experiment(rounds=4, session_frames=150, cost=cost, actor_lr=0.003, sessions=16)
        run_experiment(exp, tmp_path / str(cost))
        rows = list(csv.DictReader(open(tmp_path / str(cost) / "meta_train.csv")))
        return float(rows[-1]["advice_given"]) / 150

    free, costly = advice_rate(0.0), advice_rate(2.0)
    assert costly < 0.5 * free


@pytest.mark.slow
def test_every_meta_reward_runs_and_the_run_writes_its_outputs(tmp_path):
    for kind in ("veg", "jvg", "qtr", "tdg"):
        summary = run_experiment(experiment(meta_reward=kind), tmp_path / kind).summary
        assert summary["status"] == "completed" and summary["meta_reward"] == kind
        for name in ("metrics.csv", "meta_train.csv", "advisers.pt", "curve.png", "report.md", "summary.json"):
            assert (tmp_path / kind / name).stat().st_size > 0
    summary = json.loads((tmp_path / "veg" / "summary.json").read_text())
    assert len(summary["per_session"]["lectr"]["auc_return"]) == TINY["test_sessions"]


@pytest.mark.slow
def test_resume_continues_meta_training_at_the_next_round(tmp_path):
    run_experiment(experiment(rounds=1), tmp_path)
    summary = run_experiment(experiment(rounds=2), tmp_path, resume=True).summary
    rows = list(csv.DictReader(open(tmp_path / "meta_train.csv")))
    assert [int(r["round"]) for r in rows] == [0, 1] and summary["status"] == "completed"


def _rows(path, drop=("wall_time_s", "rss_mb")):
    return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(open(path))]


@pytest.mark.slow
def test_resume_after_a_crash_reproduces_the_uninterrupted_run_exactly(tmp_path, monkeypatch):
    """A run killed while checkpointing its second round — its second meta_train.csv row already written — resumes
    from the first round's checkpoint, drops that row, and ends with the uninterrupted run's every output."""
    exp = experiment(rounds=3, session_frames=40, meta_reward="tdg", target_entropy=1.0, entropy_rounds=1000,
                     actor_lr=0.1, entropy=0.0, entropy_end=0.0)  # sharp actors: the adapted bonus grows
    run_experiment(exp, tmp_path / "whole")
    run_killed_in_checkpoint(exp, tmp_path / "split", monkeypatch)
    assert len(_rows(tmp_path / "split" / "meta_train.csv")) == 2  # the row checkpointing did not cover
    run_experiment(exp, tmp_path / "split", resume=True)
    for name in ("meta_train.csv", "metrics.csv"):
        assert _rows(tmp_path / "split" / name) == _rows(tmp_path / "whole" / name), name
    advisers = [torch.load(tmp_path / d / "advisers.pt", weights_only=True)["policies"] for d in ("split", "whole")]
    assert all(torch.equal(advisers[0][k], advisers[1][k]) for k in advisers[1])
    assert (advisers[1]["entropy_dual"] > 0).all()  # the adapted bonus is part of what resume restores


@pytest.mark.parametrize("name", list(META_REWARDS))
def test_algo_meta_reward_names_the_class_that_measures_the_sessions(name):
    exp = experiment(meta_reward=name)
    batch = SessionBatch(exp.algo, exp.env, exp.info, 2, 0, "cpu")
    assert type(batch.meta_reward) is META_REWARDS[name]


def test_bad_lectr_configs_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="algo.meta_reward must be one of veg, jvg, qtr, tdg"):
        experiment(meta_reward="joy")
    with pytest.raises(ConfigError, match="algo.cost must be ≥ 0"):
        experiment(cost=-1.0)
    with pytest.raises(ConfigError, match="shorter than one episode"):
        experiment(session_frames=3)
    with pytest.raises(ConfigError, match="algo.team lists 3 learners"):
        experiment(team=["q", "q", "q"])
    with pytest.raises(ConfigError, match="at least 2 agents"):
        validate(smoke_config({"name": "hallway", "n_agents": 1}, TINY))


def test_transfer_starts_every_session_from_the_pretrained_learner(tmp_path):
    exp = experiment(pretrain_agent=1, pretrain_env={"length": 5}, pretrain_frames=400, randomize=False)
    run = procedure(exp, tmp_path)
    source, visits = run.pretrained["q"][0], run.pretrained["visits"][0]  # the longer hallway: 5 cells
    assert source.shape == (5, 3) and visits.sum() == 400
    batch = run.batch(4, seed=1)
    learners = batch.team.learners
    assert torch.equal(learners[1].q, source[:3].expand(4, 3, 3))  # rows of cells 0..2 reused
    assert torch.equal(learners[1].visits, visits[:3].expand(4, 3))
    assert learners[0].visits.sum() == 0  # the teammate starts new
    assert learners[1].epsilon < 1.0  # and the pre-trained learner keeps its exploration schedule


@pytest.mark.parametrize("env, algo", [
    ({"name": "hallway", "length": 3, "n_agents": 3}, {}),  # n > 2 agents: every ordered pair advises
    ({"name": "hallway", "length": 3, "jumpers": [1]}, {"team": ["q", "actor_critic"]}),  # heterogeneous team
])
def test_lectr_runs_with_more_agents_and_heterogeneous_teams(env, algo, tmp_path):
    exp = validate(smoke_config(env, {**TINY, **algo, "compare": ["no_teaching", "early_advising"]}))
    run = procedure(exp, tmp_path)
    assert len(run.policies.pairs) == exp.info.n_agents * (exp.info.n_agents - 1)
    summary = run.run().summary
    assert set(summary["per_session"]) == {"lectr", "no_teaching", "early_advising"}


def test_critic_target_follows_the_critic_by_polyak_averaging():
    pol = AdvisingPolicies(2, 3, (3, 3), hidden=8, target_tau=0.25)
    online, target = pol.critic_td.critic_params, pol.critic_td.target_critic_params
    assert all(torch.equal(online[k], target[k]) for k in online.keys(True, True))  # the copy starts equal
    before = target.clone()
    g = torch.Generator().manual_seed(0)
    student, pair = torch.randn(8, 2, pol.student_dim, generator=g), torch.randn(8, 2, pol.pair_dim, generator=g)
    request, advice = torch.randint(0, 2, (8, 2), generator=g), torch.randint(0, 4, (8, 2), generator=g)
    pol.update(student, pair, request, advice, torch.ones(8), student, pair, generator=g)
    for k in online.keys(True, True):
        assert not torch.equal(online[k], before[k])  # the critic learned
        assert torch.allclose(target[k], 0.75 * before[k] + 0.25 * online[k], atol=1e-6)
