"""Action advising (docs/SPEC.md §3.4): the protocol, every heuristic's decisions on hand-made Q tables, budgets, costs,
heterogeneous teams and the task-level learners."""

from __future__ import annotations

import pytest
import torch
from conftest import smoke_config

from algorithms.learners.kinds import LearnerConfig, make_team
from algorithms.learners.team import Team
from algorithms.tabular.learners import TabularActorCritic, TabularQLearner
from algorithms.tabular.team import TabularTeam
from algorithms.teaching.advising import AdvisingProtocol
from algorithms.teaching.draws import Draws
from algorithms.teaching.heuristics import (
    AdHoc,
    AskImportant,
    AskUncertain,
    CorrectImportant,
    EarlyAdvising,
    EarlyCorrecting,
    ImportanceAdvising,
    NoTeaching,
    QTeaching,
)
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from envs.base import GROUP
from runtime.config import validate
from runtime.run import run_experiment

GEN = Draws(torch.Generator().manual_seed(0))


def q_learner(rows, sessions=1, n_actions=None):
    """A Q-learner whose table row s is ``rows[s]`` in every session."""
    rows = torch.tensor(rows, dtype=torch.float32)
    lrn = TabularQLearner(LearnerConfig(), rows.shape[0], n_actions or rows.shape[1], 0.95, sessions=sessions,
                          generator=torch.Generator().manual_seed(1))
    lrn.q.copy_(rows[:, : lrn.n_actions].expand_as(lrn.q))
    return lrn


def pair(student_rows, teacher_rows, sessions=1, **protocol):
    learners = [q_learner(student_rows, sessions), q_learner(teacher_rows, sessions)]
    opts = {"budget": None, "cost": 0.0, **protocol}
    return learners, AdvisingProtocol(TabularTeam(learners), sessions, **opts)


def run(protocol, adviser, obs, intended):
    """One step with agent 0 at observation ``obs`` intending ``intended``; agent 1 at observation 0, intending 0."""
    obs_t = torch.tensor([[obs, 0]])
    return protocol.step(adviser, obs_t, torch.tensor([[intended, 0]]))


# Student table: row 0 [1, 0, 0.8]; teacher table: row 0 [0, 1, 0.5] (π_T = 1), row 1 [2, 2, 2] (no preference).
STUDENT = [[1.0, 0.0, 0.8], [0.0, 0.0, 0.0]]
TEACHER = [[0.0, 1.0, 0.5], [2.0, 2.0, 2.0]]


@pytest.mark.parametrize("intended, asks", [(1, True), (2, False), (0, False)])  # I_S = 1, 0.2, 0
def test_ask_important_requests_where_student_importance_exceeds_k(intended, asks):
    _, proto = pair(STUDENT, TEACHER)
    step = run(proto, AskImportant(0.5, GEN), 0, intended)
    assert bool(step.requested[0, 0]) is asks and bool(step.advised[0, 0]) is asks
    assert int(step.action[0, 0]) == (1 if asks else intended)  # the teacher answers with π_T(s) = 1


@pytest.mark.parametrize("intended, asks", [(1, False), (2, True), (0, True)])
def test_ask_uncertain_requests_where_student_importance_is_below_k(intended, asks):
    _, proto = pair(STUDENT, TEACHER)
    assert bool(run(proto, AskUncertain(0.5, GEN), 0, intended).requested[0, 0]) is asks


def test_early_advising_advises_until_the_budget_is_spent():
    _, proto = pair(STUDENT, TEACHER, budget=3)
    advised = [bool(run(proto, EarlyAdvising(GEN), 0, 0).advised[0, 0]) for _ in range(5)]
    assert advised == [True, True, True, False, False]
    assert not any(run(proto, EarlyAdvising(GEN), 0, 0).requested.view(-1))  # teacher-initiated: no requests


@pytest.mark.parametrize("intended, share, advises", [
    (2, True, True),    # I_T(s, 2) = 1 - 0.5 = 0.5 >= k
    (0, True, True),    # I_T(s, 0) = 1
    (1, True, False),   # I_T(s, 1) = 0: the student already intends the teacher's best action
    (1, False, True),   # intended action not shared: the worst action, I_T = max - min = 1
])
def test_importance_advising_uses_teacher_importance(intended, share, advises):
    _, proto = pair(STUDENT, TEACHER, share_intended=share)
    assert bool(run(proto, ImportanceAdvising(0.5, GEN), 0, intended).advised[0, 0]) is advises


@pytest.mark.parametrize("obs, intended, advises", [(0, 1, False), (0, 2, True), (0, 0, True)])
def test_early_correcting_advises_only_where_policies_differ(obs, intended, advises):
    _, proto = pair(STUDENT, TEACHER)
    step = run(proto, EarlyCorrecting(GEN), obs, intended)
    assert bool(step.advised[0, 0]) is advises and int(step.action[0, 0]) == 1


@pytest.mark.parametrize("obs, intended, advises", [
    (0, 2, True),    # I_T(s) = 1 >= k and π_S ≠ π_T
    (0, 1, False),   # same action
    (1, 0, False),   # teacher indifferent at s: I_T(s) = 0 < k
])
def test_correct_important_needs_both_importance_and_disagreement(obs, intended, advises):
    _, proto = pair(STUDENT, TEACHER)
    assert bool(run(proto, CorrectImportant(0.5, GEN), obs, intended).advised[0, 0]) is advises


def test_no_teaching_never_requests_or_advises():
    _, proto = pair(STUDENT, TEACHER)
    step = run(proto, NoTeaching(), 0, 2)
    assert not step.requested.any() and not step.advised.any()


@pytest.mark.parametrize("k, learns_to_advise", [(0.5, True), (2.0, False)])
def test_q_teaching_learns_to_advise_where_importance_beats_k(k, learns_to_advise):
    _, proto = pair(STUDENT, TEACHER)
    adviser = QTeaching(k, lr=0.2, epsilon=0.2, sessions=1, n_agents=2, n_obs=2,
                        draws=Draws(torch.Generator().manual_seed(0)), device="cpu")
    advised = [bool(run(proto, adviser, 0, 0).advised[0, 0]) for _ in range(300)]  # I_T(s, 0) = 1
    late_rate = sum(advised[-100:]) / 100
    assert (late_rate > 0.8) if learns_to_advise else (late_rate < 0.2)


def test_adhoc_probabilities_follow_their_formulas_on_known_counts():
    sessions, visits, td = 20_000, 4.0, 0.5
    learners, proto = pair(STUDENT, TEACHER, sessions=sessions)
    for lrn in learners:
        lrn.visits[:, 0] = visits
        lrn.td_avg[:, 0] = td
    obs = torch.zeros(sessions, 2, dtype=torch.long)
    intended = torch.zeros(sessions, 2, dtype=torch.long)
    for use_td, psi in ((False, visits**0.5), (True, visits**0.5 / td)):
        adviser = AdHoc(0.5, 1.5, use_td, Draws(torch.Generator().manual_seed(2)))
        step = proto.step(adviser, obs, intended)
        ask = 1.5 ** (-psi)
        give = 1 - 2.5 ** (-psi)
        tol = 4 * (ask * (1 - ask) / sessions) ** 0.5 + 1e-3
        assert float(step.requested[:, 0].float().mean()) == pytest.approx(ask, abs=tol)
        asked = step.requested[:, 0]
        assert float(step.advised[asked, 0].float().mean()) == pytest.approx(give, abs=0.05)
        assert not step.advised[~asked, 0].any()


def test_budget_is_never_exceeded_and_cost_is_counted_per_advice():
    sessions, budget, cost = 64, 5, 0.25
    learners = [q_learner(torch.rand(4, 3).tolist(), sessions), q_learner(torch.rand(4, 3).tolist(), sessions)]
    proto = AdvisingProtocol(TabularTeam(learners), sessions, budget=budget, cost=cost)
    gen = torch.Generator().manual_seed(3)
    for _ in range(40):
        obs = torch.randint(4, (sessions, 2), generator=gen)
        intended = torch.randint(3, (sessions, 2), generator=gen)
        proto.step(EarlyCorrecting(Draws(gen)), obs, intended)
        assert (proto.counts["given"] <= budget).all()
    assert (proto.budget_left >= 0).all()
    assert torch.equal(proto.counts["given"] + proto.budget_left, torch.full((sessions, 2), float(budget)))
    m = proto.metrics()
    assert m["comm_cost"] == pytest.approx(cost * m["advice_given"])
    assert m["advice_used"] <= m["advice_given"]


def test_heterogeneous_teacher_never_advises_an_action_the_student_lacks():
    # teacher has 4 actions and prefers the 4th (index 3), which the 3-action student does not have
    student = q_learner([[0.0, 0.0, 0.0]])
    teacher = q_learner([[0.0, 0.1, 0.5, 9.0]])
    proto = AdvisingProtocol(TabularTeam([student, teacher]), 1, budget=None, cost=0.0)
    step = proto.step(EarlyAdvising(GEN), torch.tensor([[0, 0]]), torch.tensor([[0, 3]]))
    assert int(step.action[0, 0]) == 2  # the best action both have
    # and the 3-action agent teaching the 4-action one advises within its own actions
    assert int(step.action[0, 1]) < 3


def test_incompatible_observation_spaces_need_a_mapping():
    small, large = q_learner([[0.0, 1.0]] * 3), q_learner([[0.0, 1.0]] * 5)
    with pytest.raises(ConfigError, match="cannot evaluate agent 0's observations .* algo.obs_map"):
        AdvisingProtocol(TabularTeam([small, large]), 1, budget=None, cost=0.0)
    proto = AdvisingProtocol(TabularTeam([small, large]), 1, budget=None, cost=0.0, obs_map=lambda i, j, o: o.clamp(max=2))
    step = proto.step(EarlyAdvising(GEN), torch.tensor([[2, 4]]), torch.tensor([[0, 0]]))
    assert step.advised.all()


def test_priority_order_decides_which_teammate_answers():
    rows = [[0.0, 1.0, 0.0]]
    learners = [q_learner(rows), q_learner(rows), q_learner([[0.0, 0.0, 1.0]])]
    obs, intended = torch.zeros(1, 3, dtype=torch.long), torch.zeros(1, 3, dtype=torch.long)
    team = TabularTeam(learners)
    default = AdvisingProtocol(team, 1, budget=None, cost=0.0).step(EarlyAdvising(GEN), obs, intended)
    assert default.teacher.tolist() == [[1, 2, 0]]  # i+1 first
    fixed = AdvisingProtocol(team, 1, budget=None, cost=0.0, priority=[2, 0, 1])
    step = fixed.step(EarlyAdvising(GEN), obs, intended)
    assert step.teacher.tolist() == [[2, 2, 0]] and step.action.tolist() == [[2, 2, 1]]


def test_advised_actions_are_executed_in_the_environment_and_flagged():
    cfg = validate(smoke_config({"name": "hallway", "length": 4}, {"name": "early_advising", "sessions": 8}))
    algo = cfg.algorithm(cfg.algo, cfg.info, torch.device("cpu"), 0)
    algo.team.learners[1].q[:, :, 2] = 1.0  # agent 1 knows "right"; agent 0's table is all zeros
    env = make_env(cfg.env, num_envs=8, seed=0)
    td = algo.act(env.reset(), explore=True)
    assert td.get((GROUP, "advised"))[:, 0].all()
    assert (td.get((GROUP, "action"))[:, 0] == 2).all()
    out, _ = env.step_and_maybe_reset(td)
    assert (out.get(("next", GROUP, "observation_index"))[:, 0] == 1).all()  # every student moved right
    assert "advised" in out.get(GROUP).keys()


def test_bad_teaching_configs_are_refused():
    env = {"name": "hallway"}
    with pytest.raises(ConfigError, match="algo.budget must be ≥ 0"):
        validate(smoke_config(env, {"name": "early_advising", "budget": -1}))
    with pytest.raises(ConfigError, match="algo.threshold has the wrong type"):
        validate(smoke_config(env, {"name": "ask_important", "threshold": "high"}))
    with pytest.raises(ConfigError, match="algo.threshold is not an option"):
        validate(smoke_config(env, {"name": "early_advising", "threshold": 0.1}))
    with pytest.raises(ConfigError, match="algo.cost must be ≥ 0"):
        validate(smoke_config(env, {"name": "early_advising", "cost": -0.1}))
    with pytest.raises(ConfigError, match="algo.team has unknown learner kinds"):
        validate(smoke_config(env, {"name": "no_teaching", "team": ["q", "sarsa"]}))
    with pytest.raises(ConfigError, match="at least 2 agents"):
        validate(smoke_config({"name": "hallway", "n_agents": 1}, {"name": "early_advising"}))
    with pytest.raises(ConfigError, match="multiple of algo.sessions"):
        validate(smoke_config(env, {"name": "no_teaching", "sessions": 3}))


@pytest.mark.parametrize("kinds", [["q", "actor_critic"], ["hysteretic_q", "q"], ["drqn", "drqn"], ["hdrqn", "hdrqn"]])
def test_make_team_builds_a_team_of_the_kinds_asked_for(kinds):
    info = make_env({"name": "hallway", "length": 4}, num_envs=1).info
    team = make_team(kinds, LearnerConfig(), info, 2, "cpu", torch.Generator().manual_seed(0), 0)
    assert isinstance(team, Team)
    assert [lrn.kind for lrn in team.learners] == kinds


def test_a_tabular_teams_values_of_agent_j_at_agent_is_observation_are_js_table():
    """Q_T(o_S) of teacher j for student i: j's own table at i's observation index, not i's table."""
    rows_i = [[10.0 * o, 10.0 * o + 1, 10.0 * o + 2] for o in range(4)]  # a distinct row per observation
    rows_j = [[-10.0 * o, -10.0 * o - 1, -10.0 * o - 2] for o in range(4)]
    team = TabularTeam([q_learner(rows_i), q_learner(rows_j)])
    obs = torch.tensor([2])
    assert team.values(1, 0, obs).tolist() == [rows_j[2]]
    assert team.values(0, 1, obs).tolist() == [rows_i[2]]
    assert team.values(1, 0, torch.tensor([3])).tolist() == [rows_j[3]]


def test_actor_critic_learns_a_one_state_bandit():
    lrn = TabularActorCritic(LearnerConfig(lr=0.2, actor_lr=0.5), 1, 3, 0.95, sessions=64,
                             generator=torch.Generator().manual_seed(0))
    obs = torch.zeros(64, dtype=torch.long)
    for _ in range(200):
        a = lrn.act(obs, explore=True)
        lrn.update(obs, a, (a == 2).float(), obs, torch.ones(64, dtype=torch.bool))
    assert (lrn.act(obs, explore=False) == 2).float().mean() > 0.95


def test_learners_reset_to_fresh_tables():
    lrn = q_learner([[0.0, 1.0]] * 2)
    lrn.update(torch.tensor([0]), torch.tensor([1]), torch.tensor([1.0]), torch.tensor([1]),
               torch.tensor([True]))
    assert lrn.visits.sum() == 1 and lrn.frames == 1
    lrn.reset()
    assert lrn.q.abs().sum() == 0 and lrn.visits.sum() == 0 and lrn.td_avg.sum() == 0 and lrn.frames == 0


def test_heterogeneous_team_trains_end_to_end(tmp_path):

    env = {"name": "hallway", "length": 3, "jumpers": [1]}
    algo = {"name": "early_advising", "team": ["q", "actor_critic"], "budget": 50}
    summary = run_experiment(validate(smoke_config(env, algo, frames=600)), tmp_path).summary
    assert summary["status"] == "completed"
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert float(last["advice_given"]) == 100.0  # both agents spent their budgets of 50
    assert float(last["budget_left"]) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["q_teaching", "adhoc_td"])
def test_resume_mid_session_reproduces_the_uninterrupted_run(name, tmp_path):
    import math


    def cfg(frames):
        return smoke_config({"name": "hallway", "length": 3}, {"name": name, "sessions": 4, "budget": 40},
                            frames=frames, eval_every=200, checkpoint_every=200)

    run_experiment(validate(cfg(600)), tmp_path / "split")
    run_experiment(validate(cfg(1200)), tmp_path / "split", resume=True)
    run_experiment(validate(cfg(1200)), tmp_path / "whole")

    def rows(run):
        return [{k: None if math.isnan(v) else v for k, v in r.items() if k != "wall_time_s"}
                for r in read_metrics(tmp_path / run / "metrics.csv")]

    split = rows("split")
    assert len(split) == 7 and split[-1]["advice_given"] > 0
    assert split == rows("whole")


def test_a_run_of_several_sessions_reports_each_session(tmp_path):

    cfg = smoke_config({"name": "hallway", "length": 3}, {"name": "early_advising", "sessions": 4, "budget": 5},
                       frames=800, eval_every=200)
    summary = run_experiment(validate(cfg), tmp_path).summary
    sessions = summary["per_session"]["sessions"]
    assert len(sessions["auc_return"]) == len(sessions["final_return"]) == 4
    assert sessions["advice_given"] == [10.0] * 4  # two teachers per session, each spending its budget of 5


def test_building_the_collector_spends_no_advice_and_draws_no_random_number():
    """The collector reads the policy's output spec instead of calling it once on a step that never happens."""
    from runtime.training import ExploringPolicy, make_collector

    exp = validate(smoke_config({"name": "hallway", "length": 3}, {"name": "early_advising", "sessions": 4,
                                                                   "budget": 5}))
    algo = exp.algorithm(exp.algo, exp.info, "cpu", 0)
    rng = algo.rng.get_state()
    collector = make_collector(make_env(exp.env, num_envs=4, seed=0), ExploringPolicy(algo, 4))
    assert algo.protocol.counts["given"].sum() == 0 and torch.equal(algo.rng.get_state(), rng)
    batch = next(iter(collector))
    assert batch.get((GROUP, "advised")).shape == (4, 1, 2) and algo.protocol.counts["given"].sum() > 0
    collector.shutdown()
