"""Deep recurrent task-level learners in advising and LeCTR (algorithms/recurrent/task_learners.py): values at the
recurrent state of whose history is asked, advice stored as the executed action, runs of every heuristic and LeCTR
on MAST, and the refusals."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import smoke_config

from algorithms.learners.kinds import DrqnConfig, LearnerConfig, check_team_env
from algorithms.learners.team import observation_index
from algorithms.recurrent.task_learners import RecurrentTeam
from algorithms.teaching.advising import AdvisingProtocol
from algorithms.teaching.baselines import HEURISTICS
from algorithms.teaching.heuristics import NoTeaching
from algorithms.teaching.lectr.config import LectrConfig
from algorithms.teaching.lectr.policies import AdvisingPolicies
from algorithms.teaching.lectr.sessions import SessionBatch
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import env_config, make_env
from envs.base import GROUP, EnvInfo
from runtime.config import validate
from runtime.run import run_experiment

FAST = {"warmup_episodes": 1, "batch_size": 4, "buffer_episodes": 8, "updates_per_frame": 1.0}


def mast_team(sessions=2, agents=2, **drqn):
    env = make_env(env_config({"name": "mast", "grid": 3, "n_agents": agents}), num_envs=sessions, seed=0)
    cfg = LearnerConfig(kind="drqn", epsilon_start=1.0, drqn=DrqnConfig(**{**FAST, **drqn}))
    return env, RecurrentTeam(cfg, env.info, sessions, "cpu", torch.Generator().manual_seed(0), 0)


def network_alone(team, agent, observations):
    """Agent ``agent``'s network of each session run from a zero state over ``observations`` [T, S, d] (one
    episode per session): its values after the last one, [S, A]."""
    T, S, d = observations.shape
    n = team.n
    x = torch.zeros(1, T, S * n, d)  # the network's rows: session k's agent j is row k·n + j
    x[0, :, torch.arange(S) * n + agent] = observations
    q, _ = team.core.net(x)
    return q[0, -1, torch.arange(S) * n + agent]


def test_a_teachers_values_are_its_network_over_the_students_history():
    env, team = mast_team(agents=3)
    td, seen = env.reset(), []
    for _ in range(5):
        action = team.act(td, explore=True)
        seen.append(td.get((GROUP, "observation")).clone())
        for j in range(3):
            for i in range(3):  # agent j's values at agent i's history = j's network alone over i's observations
                expected = network_alone(team, j, torch.stack([o[:, i] for o in seen]))
                assert torch.allclose(team.values(j, i), expected, atol=1e-5), (j, i)
        td.set((GROUP, "action"), action)
        _, td = env.step_and_maybe_reset(td)


def test_values_depend_on_the_history_and_restart_with_the_episode():
    env, team = mast_team(sessions=1)
    first = env.reset()
    team.observe(first.clone())
    fresh = team.values(0, 0).clone()
    later = first.clone()
    later.set((GROUP, "rnn_h"), torch.ones(1, 2, team.hidden))  # the same observation after some other history
    later.set((GROUP, "rnn_c"), torch.ones(1, 2, team.hidden))
    later.set((GROUP, "shadow_h"), torch.ones(1, 2, team.hidden))
    later.set((GROUP, "shadow_c"), torch.ones(1, 2, team.hidden))
    later.set("is_init", torch.zeros(1, 1, dtype=torch.bool))
    team.observe(later)
    assert not torch.allclose(team.values(0, 0), fresh)
    later.set("is_init", torch.ones(1, 1, dtype=torch.bool))  # an episode start forgets the history
    team.observe(later)
    assert torch.allclose(team.values(0, 0), fresh)


def test_values_read_after_a_gradient_step_use_the_new_parameters():
    env, team = mast_team()
    td = env.reset()
    while not team.training.updates[0]:
        td.set((GROUP, "action"), team.act(td, explore=True))
        before = team.values(0, 0).clone()
        out, td = env.step_and_maybe_reset(td)
        team.learn(out)
    assert not torch.allclose(team.values(0, 0), before)  # VEG's "after" sees the update


def test_the_executed_advised_action_is_what_recurrent_learners_store():
    exp = validate(smoke_config({"name": "mast", "grid": 3}, {"name": "early_advising", "sessions": 4,
                                                             "learner": {"kind": "drqn"}}))
    algo = exp.algorithm(exp.algo, exp.info, torch.device("cpu"), 0)
    env = make_env(exp.env, num_envs=4, seed=0)
    td = algo.act(env.reset(), explore=True)
    advised = td.get((GROUP, "advised"))
    assert advised.all()  # early advising: every student is told its teammate's greedy action
    out, _ = env.step_and_maybe_reset(td)
    algo.learn(out)
    buffer = algo.team.training.buffer
    stored = torch.stack([buffer.action[buffer.slot[k, 0], 0, 2 * k : 2 * k + 2] for k in range(4)])  # [E, T, K·n]
    assert torch.equal(stored, td.get((GROUP, "action")))
    assert not torch.equal(td.get((GROUP, "action")), td.get((GROUP, "intended_action")))


@pytest.mark.parametrize("name", [*HEURISTICS, "lectr"])
def test_every_heuristic_and_lectr_run_with_recurrent_learners_on_mast(name, tmp_path):
    algo = {"name": name, "learner": {"kind": "hdrqn" if name == "early_advising" else "drqn", "drqn": FAST}}
    if name == "lectr":
        algo.update(sessions=2, rounds=1, session_frames=50, test_sessions=2, test_frames=50, eval_every=25,
                    eval_episodes=2)
    exp = validate(smoke_config({"name": "mast", "grid": 3, "horizon": 25}, algo, frames=100, eval_every=50,
                                eval_episodes=2, checkpoint_every=100))
    summary = run_experiment(exp, tmp_path).summary
    assert summary["status"] == "completed"
    rows = read_metrics(tmp_path / "metrics.csv")
    assert rows and all(not math.isnan(r["eval_return"]) for r in rows)
    if name not in ("no_teaching", "lectr"):
        assert rows[-1]["advice_requested"] + rows[-1]["advice_given"] > 0


@pytest.mark.slow
def test_recurrent_teams_resume_exactly(tmp_path):
    def cfg(frames):
        return smoke_config({"name": "mast", "grid": 3, "horizon": 25},
                            {"name": "adhoc_td", "sessions": 2,  # a fractional update credit at checkpoints
                             "learner": {"kind": "drqn", "drqn": {**FAST, "updates_per_frame": 0.3}}},
                            frames=frames, eval_every=50, eval_episodes=2, checkpoint_every=50)

    run_experiment(validate(cfg(100)), tmp_path / "split")
    run_experiment(validate(cfg(200)), tmp_path / "split", resume=True)
    run_experiment(validate(cfg(200)), tmp_path / "whole")

    def rows(run):
        return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()
                 if k != "wall_time_s"} for r in read_metrics(tmp_path / run / "metrics.csv")]

    assert len(rows("split")) == 5 and rows("split") == rows("whole")


def test_teams_that_cannot_run_are_refused():
    continuous = EnvInfo("highway", 2, (5, 5), 25, None, 40, 0.95)
    with pytest.raises(ConfigError, match="tabular learners needs discrete observations.*kind=drqn"):
        check_team_env(["q", "q"], continuous, "early_advising")
    with pytest.raises(ConfigError, match="statistics per observation"):
        check_team_env(["drqn", "drqn"], continuous, "adhoc_td", needs_index=True)
    check_team_env(["drqn", "drqn"], continuous, "early_advising")  # what a recurrent team is for
    with pytest.raises(ConfigError, match="one kind for every agent"):
        validate(smoke_config({"name": "mast"}, {"name": "no_teaching", "team": ["drqn", "q"]}))
    with pytest.raises(ConfigError, match="cannot start pre-trained"):
        validate(smoke_config({"name": "hallway"}, {"name": "lectr", "learner": {"kind": "drqn"},
                                                    "pretrain_agent": 1, "randomize": False}))
    with pytest.raises(ConfigError, match="algo.learner.drqn.batch_size"):
        validate(smoke_config({"name": "mast"}, {"name": "no_teaching", "learner": {"kind": "drqn",
                                                                                   "drqn": {"batch_size": 0}}}))


class Recording(NoTeaching):
    """Opens every student and records what each teacher sees (without advising)."""

    teacher_initiated = True

    def __init__(self):
        self.seen = {}

    def advise(self, view):
        self.seen[(view.teacher, view.student.student)] = (view.student.q.clone(), view.q.clone())
        return super().advise(view)


def test_the_protocol_and_lectrs_meta_observations_read_the_students_history():
    env, team = mast_team(sessions=4)
    td = env.reset()
    for _ in range(3):  # a few steps, so that the agents' histories differ
        td.set((GROUP, "action"), team.act(td, explore=True))
        _, td = env.step_and_maybe_reset(td)
    intended = team.act(td, explore=True)
    protocol = AdvisingProtocol(team, 4, None, 0.0, device="cpu")
    recording = Recording()
    protocol.step(recording, observation_index(td), intended)
    for (j, i), (q_student, q_teacher) in recording.seen.items():
        assert torch.equal(q_student, team.values(i, i)) and torch.equal(q_teacher, team.values(j, i))
        assert not torch.allclose(q_teacher, team.values(j, j))  # not the teacher's own history
    batch = SessionBatch(LectrConfig(learner=LearnerConfig(kind="drqn")), env_config({"name": "mast", "grid": 3}),
                         env.info, 4, 0, "cpu", measure=False)
    batch.team = team
    own, teacher = batch.values(td, [(0, 1), (1, 0)])
    assert torch.equal(own[:, 0], team.values(0, 0)) and torch.equal(teacher[:, 0], team.values(1, 0))


@pytest.mark.parametrize("kind", ["q", "drqn"])
def test_the_next_meta_observation_is_what_the_next_step_observes(kind):
    exp = validate(smoke_config({"name": "mast", "grid": 3}, {"name": "lectr", "update_every": 100,
                                                              "learner": {"kind": kind, "drqn": FAST}}))
    batch = SessionBatch(exp.algo, exp.env, exp.info, 4, 0, "cpu")
    policies = AdvisingPolicies(2, exp.info.obs_dim, exp.info.n_actions, hidden=8)
    for _ in range(12):
        continuing = ~batch.td.get("is_init").view(-1)  # sessions whose step continues the previous one's episode
        batch.step(policies, learn_advisers=True)
        if len(batch.pending) >= 2 and continuing.any():
            (*_, s_next, p_next), (s_obs, p_obs, *_) = batch.pending[-2], batch.pending[-1]
            assert torch.allclose(s_next[continuing], s_obs[continuing], atol=1e-6)
            assert torch.allclose(p_next[continuing], p_obs[continuing], atol=1e-6)


def test_recurrent_td_errors_and_confidence_follow_the_transition():
    env, team = mast_team()
    td = env.reset()
    td.set((GROUP, "action"), team.act(td, explore=True))
    out, _ = env.step_and_maybe_reset(td)
    team.learn(out)
    assert all(lrn.visits.sum() == 2 for lrn in team.learners)  # one visit per session, at its observation index
    terminal = out.clone()
    terminal.set(("next", GROUP, "terminated"), torch.ones_like(out.get(("next", GROUP, "terminated"))))
    team.stage(terminal)
    reward = out.get(("next", GROUP, "reward"))[..., 0]
    taken = torch.stack([team.values(i, i) for i in range(team.n)], 1).gather(-1, out.get((GROUP, "action")).unsqueeze(-1)).squeeze(-1)
    assert torch.allclose(team.td_errors(), reward - taken)  # no bootstrap past a terminal step
