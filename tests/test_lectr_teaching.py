"""LeCTR must teach, not memorize: task splits of meta-training and meta-testing, the controls, credit only for
advised experience, the entropy and meta-exploration schedules, the advising diagnostics and the adviser probe."""

from __future__ import annotations

import csv
import math

import pytest
import torch
from conftest import smoke_config
from tensordict import TensorDict
from torch import nn

from algorithms.learners.kinds import LearnerConfig
from algorithms.tabular.learners import TabularQLearner
from algorithms.tabular.team import TabularTeam
from algorithms.teaching.advising import AdviceStep
from algorithms.teaching.baselines import make_heuristic
from algorithms.teaching.controls import (
    FixedAdvice,
    RandomAdvice,
    TeacherGreedy,
    best_fixed_action,
    constant_success,
)
from algorithms.teaching.draws import Draws
from algorithms.teaching.lectr.config import DEFAULT_COMPARE
from algorithms.teaching.lectr.meta_rewards import JointValueGain, StepExperience, TDGain, ValueEstimationGain
from algorithms.teaching.lectr.policies import AdvisingPolicies, make_policies
from algorithms.teaching.lectr.probe import probe
from algorithms.teaching.lectr.procedure import LectrProcedure, load_advisers
from algorithms.teaching.lectr.sessions import SessionBatch
from dectl.context import RunContext
from dectl.schema import ConfigError
from envs import env_config, make_env
from runtime.config import validate
from runtime.run import run_experiment

TINY = {"name": "lectr", "sessions": 8, "rounds": 1, "session_frames": 60, "test_sessions": 4, "test_frames": 60,
        "eval_every": 20, "eval_episodes": 4}


def experiment(env=None, **algo):
    return validate(smoke_config(env or {"name": "hallway", "length": 4}, {**TINY, **algo}))


def procedure(exp, run_dir) -> LectrProcedure:
    return LectrProcedure(exp, RunContext(run_dir, progress=False))


def task_keys(env) -> set:
    t = env.task
    return {(tuple(p), m, s) for p, m, s in zip(t["perm"].tolist(), t["mirror"].tolist(), t["size"].tolist(),
                                                 strict=True)}


def test_meta_training_and_meta_testing_draw_disjoint_tasks_and_evaluate_each_sessions_own(tmp_path):
    exp = experiment({"name": "hallway", "family": {"sizes": [3, 6], "test_sizes": [5]}}, sessions=64,
                     test_sessions=64)
    run = procedure(exp, tmp_path)
    train, test = run.batch(64, 0, measure=True), run.batch(64, 1)
    assert train.env.family.config.permute_actions and train.env.family.config.mirror  # algo.randomize's default
    assert task_keys(train.env) and not task_keys(train.env) & task_keys(test.env)
    for batch in (train, test):
        for key, value in batch.env.task.items():
            assert torch.equal(batch.eval_env.task[key], value.repeat_interleave(exp.algo.eval_episodes, 0))
    fixed = procedure(experiment(randomize=False), tmp_path / "fixed")
    assert task_keys(fixed.batch(4, 0, measure=True).env) == {((0, 1, 2), 0, 4)}
    assert "fixed task" in fixed.family_note and "held-out tasks" in run.family_note


def test_fixed_advice_is_the_label_whose_constant_play_succeeds_most_on_the_meta_training_tasks():
    assert best_fixed_action(env_config({"name": "hallway"})) == 2  # "right": the constant of a fixed hallway
    mirrored = env_config({"name": "hallway", "family": {"mirror": True, "split": "train"}})
    assert best_fixed_action(mirrored) in (0, 2)
    family = env_config({"name": "hallway", "family": {"permute_actions": True, "mirror": True, "split": "train"}})
    env = make_env(family, num_envs=256)
    success = [constant_success(env, k) for k in range(3)]
    assert best_fixed_action(family) == max(range(3), key=success.__getitem__)
    for k, share in enumerate(success):  # a label succeeds exactly where it means "toward the goal"
        forward = torch.where(env.task["mirror"] == 1, 0, 2)
        assert share == float((env.task["perm"][:, k] == forward).float().mean())
    with pytest.raises(ConfigError, match="knows its optimal actions"):
        best_fixed_action(env_config({"name": "mast", "grid": 3}))


def run_control(adviser, steps=60, env=None):
    exp = experiment(env)
    batch = SessionBatch(exp.algo, exp.env, exp.info, 16, 0, "cpu")
    for _ in range(steps):
        batch.step(adviser, learn_advisers=False)
    return batch


def test_the_controls_do_what_they_say():
    g = Draws(torch.Generator().manual_seed(0))
    fixed = run_control(FixedAdvice(2)).diagnostics()
    assert fixed["request_rate"] == 1.0 and fixed["advice_rate"] == 1.0 and fixed["agree_optimal"] == 1.0
    greedy = run_control(TeacherGreedy(g), steps=300).diagnostics()
    assert greedy["advice_rate"] == 1.0 and greedy["agree_teacher_greedy"] == 1.0
    wrong = run_control(FixedAdvice(0)).diagnostics()  # "left" is never optimal in a fixed hallway
    assert wrong["agree_optimal"] == 0.0
    batch = run_control(RandomAdvice(g), steps=400)
    d = batch.diagnostics()
    assert abs(d["request_rate"] - 0.5) < 0.03  # requests ~ Bernoulli(1/2) over 12,800 student-steps
    assert abs(d["advice_rate"] - 0.5 * 3 / 4) < 0.03  # then advice with probability 3/4 (3 actions + none)


def step_experience(advised: list[bool], team) -> tuple[StepExperience, TensorDict]:
    """Each session's agents step from observation 0 with action 1 to observation 1, reward 1, terminal; the team
    (if any) has staged that transition."""
    B = len(advised)
    advised_t = torch.tensor(advised).view(B, 1).expand(B, 2)
    zeros, ones = torch.zeros(B, 2, dtype=torch.long), torch.ones(B, 2, dtype=torch.long)
    step = AdviceStep(zeros, zeros, advised_t, advised_t, torch.where(advised_t, 1 - torch.arange(2), -1))
    td = TensorDict({("agents", "observation_index"): zeros, ("agents", "action"): ones,
                     ("next", "agents", "observation_index"): ones, ("next", "agents", "reward"): torch.ones(B, 2, 1),
                     ("next", "agents", "terminated"): torch.ones(B, 2, 1, dtype=torch.bool)}, batch_size=[B])
    if team is not None:
        team.stage(td)
    return StepExperience(team, zeros, zeros, step), td


@pytest.mark.parametrize("reward", [ValueEstimationGain(0.0), TDGain()])
def test_progress_is_credited_only_where_advice_was_exchanged(reward):
    """The same value-raising update earns progress credit in the advised session and none in the other."""
    team = TabularTeam([TabularQLearner(LearnerConfig(lr=0.5), 3, 3, 0.9, sessions=2, generator=torch.Generator())
                        for _ in range(2)])
    experience, td = step_experience([True, False], team)
    before = reward.before(experience)
    team.learn(td)
    credit = reward.after(experience, before)
    assert credit[0] > 0 and credit[1] == 0


def test_jvg_credits_the_teams_gain_only_in_sessions_where_advice_was_exchanged():
    estimates = iter([torch.zeros(2), torch.ones(2)])
    reward = JointValueGain(lambda: next(estimates))
    experience, _ = step_experience([True, False], None)
    assert reward.after(experience, reward.before(experience)).tolist() == [1.0, 0.0]


def test_a_family_with_nothing_held_out_says_so(tmp_path):
    jumpers = procedure(experiment({"name": "hallway", "length": 4, "jumpers": [1]}), tmp_path)
    assert "nothing is held out" in jumpers.family_note  # a permutation needs one action space: mirrors only
    assert task_keys(jumpers.batch(8, 0, measure=True).env) == task_keys(jumpers.batch(8, 1).env)
    held = procedure(experiment(), tmp_path / "held")
    assert "meta-test on 6 held-out tasks (3 of 6 permutations), meta-training on 6" in held.family_note


def test_the_entropy_and_meta_exploration_schedules_reach_the_policies(tmp_path, monkeypatch):
    seen = []
    original = AdvisingPolicies.sample

    def spy(self, *args, **kwargs):
        if len(args) > 3:  # the sessions' meta-actions (the update samples next meta-actions without ε)
            seen.append((self.entropy, args[3]))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(AdvisingPolicies, "sample", spy)
    exp = experiment(rounds=3, session_frames=8, entropy=0.1, entropy_end=0.0, entropy_rounds=2, target_entropy=0.4,
                     meta_epsilon=0.5, explore_rounds=2, compare=["no_teaching"], test_frames=8, eval_every=4)
    run_experiment(exp, tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "meta_train.csv")))
    assert [float(r["entropy_bonus"]) for r in rows] == [0.1, 0.05, 0.0]
    assert [float(r["meta_epsilon"]) for r in rows] == [0.5, 0.25, 0.0]
    assert [float(r["target_entropy"]) for r in rows] == [0.4, 0.2, 0.0]
    per_round = [seen[r * 8][0:2] for r in range(3)]
    assert [round(e, 3) for e, _ in per_round] == [0.1, 0.05, 0.0] and [x for _, x in per_round] == [0.5, 0.25, 0.0]
    assert all(eps == 0.0 for _, eps in seen[3 * 8:])  # meta-testing samples the actors alone


def test_meta_exploration_mixes_uniform_meta_actions_into_the_actors():
    pol = AdvisingPolicies(2, 3, (3, 3), hidden=8)
    with torch.no_grad():  # actors certain of "no request" and "advise action 0"
        for net in (*pol.students, *pol.teachers):
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor([50.0, -50.0, -50.0, -50.0][: net[-1].bias.numel()]))
    s, p = torch.zeros(4000, 2, pol.student_dim), torch.zeros(4000, 2, pol.pair_dim)
    g = Draws(torch.Generator().manual_seed(0))
    request, advice = pol.sample(s, p, g, epsilon=0.0)
    assert request.sum() == 0 and advice.sum() == 0
    request, advice = pol.sample(s, p, g, epsilon=0.4)
    assert abs(request.float().mean() - 0.2) < 0.02  # ε/2 of the requests flip
    assert abs((advice == 3).float().mean() - 0.1) < 0.015  # ε/4 on each of the 4 valid answers


class FollowsTeacher(nn.Module):
    """A hand-built teacher actor: advice logits 50 · Q_T(o_S), never "no advice"."""

    def __init__(self, obs_dim: int, A: int):
        super().__init__()
        self.start, self.A = obs_dim + A, A

    def forward(self, x):
        q = x[..., self.start: self.start + self.A]
        return torch.cat([50 * q, torch.full_like(q[..., :1], -50.0)], -1)


def test_the_probe_tells_an_adviser_that_reads_q_teacher_from_a_constant_one():
    pol = AdvisingPolicies(2, 4, (3, 3), hidden=8)
    pol.teachers = nn.ModuleList(FollowsTeacher(4, 3) for _ in range(2))
    for row in probe(pol, (3, 3)):
        assert row["follows_q_teacher"] > 0.9 and row["follows_permuted"] > 0.9 and row["advise"] > 0.99
        assert row["advice_tv_q_teacher"] > 0.3 and row["advice_tv_obs"] < 1e-6 and row["fixed_share"] < 0.5
        assert row["teacher_informed_follows"] > 0.9 and row["student_informed_follows"] < 0.5  # it reads Q_T only
    constant = AdvisingPolicies(2, 4, (3, 3), hidden=8)
    with torch.no_grad():
        for net in constant.teachers:
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor([-50.0, -50.0, 50.0, -50.0]))
    for row in probe(constant, (3, 3)):
        assert row["fixed_action"] == 2 and row["fixed_share"] > 0.99
        assert abs(row["follows_q_teacher"] - 1 / 3) < 0.05 and abs(row["follows_permuted"] - 1 / 3) < 0.05
        assert row["advice_tv_q_teacher"] < 1e-6


def test_meta_training_logs_the_advising_diagnostics_and_plots_them(tmp_path):
    summary = run_experiment(experiment(rounds=2), tmp_path).summary
    rows = list(csv.DictReader(open(tmp_path / "meta_train.csv")))
    for key in ("request_rate", "advice_rate", "agree_optimal", "student_entropy", "teacher_entropy"):
        values = [float(r[key]) for r in rows]
        assert all(math.isfinite(v) for v in values), key
    assert 0 < float(rows[0]["advice_rate"]) <= 1
    assert (tmp_path / "meta_train.png").stat().st_size > 0 and "meta_train.png" in (tmp_path / "report.md").read_text()
    assert set(summary["advice_diagnostics"]) == {"lectr", *DEFAULT_COMPARE}
    assert summary["advice_diagnostics"]["teacher_greedy"]["advice_rate"] == 1.0


def test_bad_teaching_configs_are_refused_in_one_sentence():
    with pytest.raises(ConfigError, match="algo.compare has unknown baselines \\['teacher_greed'\\]"):
        experiment(compare=["no_teaching", "teacher_greed"])
    with pytest.raises(ConfigError, match="set algo.randomize=false"):
        procedure(experiment(pretrain_agent=1, pretrain_env={"length": 5}, pretrain_frames=50), "/tmp/unused")


@pytest.mark.slow
@pytest.mark.xfail(reason="the dual-ascent target does not hold the teachers' entropy reliably: over seeds 0-3 it "
                          "ends at 1.06, 0.59, 0.00, 0.61 (target 0.83); the seed-0 pass before shared draws was luck",
                   strict=False)
def test_a_target_entropy_keeps_the_actors_from_collapsing():
    """The same meta-transitions, rewarding one fixed answer: without a target the teachers' entropy collapses; with
    a target of 60% of the largest entropy the adapted bonus holds it near the target."""
    def teacher_entropy(target):
        torch.manual_seed(0)
        pol = AdvisingPolicies(2, 3, (3, 3), hidden=16, actor_lr=0.01, entropy=0.0)
        pol.target_entropy = target
        g = torch.Generator().manual_seed(0)
        for _ in range(400):
            s, p = torch.rand(32, 2, pol.student_dim, generator=g), torch.rand(32, 2, pol.pair_dim, generator=g)
            request, advice = pol.sample(s, p, Draws(g), epsilon=0.5)
            reward = (advice == 0).float().sum(1)
            logs = pol.update(s, p, request, advice, reward, s, p, generator=g)
        return logs["teacher_entropy"], logs["teacher_entropy_bonus"]

    largest = math.log(4)
    free, free_bonus = teacher_entropy(0.0)
    held, held_bonus = teacher_entropy(0.6)
    assert free < 0.2 * largest and free_bonus == 0.0
    assert abs(held - 0.6 * largest) < 0.15 * largest and held_bonus > 0


def test_an_equivariant_teacher_relabels_its_advice_with_the_actions():
    pol = AdvisingPolicies(2, 4, (3, 3), hidden=16, teacher_head="equivariant")
    g = torch.Generator().manual_seed(0)
    s, p = torch.rand(64, 2, pol.student_dim, generator=g), torch.rand(64, 2, pol.pair_dim, generator=g)
    perm = torch.tensor([2, 0, 1])
    relabelled = p.clone()
    relabelled[..., 4:7], relabelled[..., 7:10] = p[..., 4:7][..., perm], p[..., 7:10][..., perm]
    _, t = pol.logits(s, p)
    _, t_relabelled = pol.logits(s, relabelled)
    assert torch.allclose(t_relabelled[..., :3], t[..., :3][..., perm], atol=1e-6)  # advice follows the relabelling
    assert torch.allclose(t_relabelled[..., 3], t[..., 3], atol=1e-6)  # and "no advice" does not move
    labels = AdvisingPolicies(2, 4, (3, 3), hidden=16)
    _, u = labels.logits(s, p)
    _, u_relabelled = labels.logits(s, relabelled)
    assert not torch.allclose(u_relabelled[..., :3], u[..., :3][..., perm], atol=1e-3)  # a label head need not


@pytest.mark.parametrize("streams, same", [("separate", True), ("shared", False)])
def test_silent_advisers_leave_the_learners_random_numbers_alone_with_separate_streams(streams, same):
    exp = validate(smoke_config({"name": "hallway", "length": 4}, {"name": "lectr", "random_streams": streams}))
    policies = AdvisingPolicies(2, exp.info.obs_dim, exp.info.n_actions, hidden=8)
    with torch.no_grad():  # students that never request
        for net in policies.students:
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor([50.0, -50.0]))
    silent, alone = (SessionBatch(exp.algo, exp.env, exp.info, 8, 3, "cpu") for _ in range(2))
    for t in range(300):
        silent.step(policies, learn_advisers=t < 40)  # the advisers' updates draw random numbers too
        alone.step(make_heuristic("no_teaching", None, exp.info, 8, alone.draws, "cpu"), learn_advisers=False)
    assert silent.protocol.counts["requested"].sum() == 0
    tables_equal = all(torch.equal(a.q, b.q) for a, b in zip(silent.team.learners, alone.team.learners, strict=True))
    assert tables_equal == same  # shared: the meta-actions' draws shift the learners' exploration


@pytest.mark.slow
@pytest.mark.parametrize("head", ["equivariant", "labels"])
def test_advisers_meta_trained_on_permuted_labels_follow_q_teacher_with_the_equivariant_head(head, tmp_path):
    algo = {"name": "lectr", "teacher_head": head, "sessions": 16, "rounds": 4, "session_frames": 400,
            "entropy_rounds": 2, "explore_rounds": 2, "test_sessions": 2, "test_frames": 50, "eval_every": 50,
            "compare": ["no_teaching"]}
    exp = validate(smoke_config({"name": "hallway", "length": 4}, algo))  # randomize: permuted labels, mirrors
    run_experiment(exp, tmp_path)
    policies = make_policies(exp.algo, exp.info, torch.device("cpu"))
    untrained = probe(policies, exp.info.n_actions)
    load_advisers(tmp_path, policies)
    trained = probe(policies, exp.info.n_actions)
    if head == "equivariant":  # advice on argmax Q_T, also when Q_T's entries are shuffled; no favourite label
        assert all(r["follows_permuted"] > 0.5 and r["fixed_share"] < 0.4 for r in trained), trained
        assert all(abs(r["follows_permuted"] - r["chance"]) < 0.05 for r in untrained)  # learned, not built in
    else:  # the label head, meta-trained alike, answers one label whatever Q_T says
        assert any(r["fixed_share"] > 0.9 and abs(r["follows_permuted"] - r["chance"]) < 0.05 for r in trained)
