"""Teaching where knowledge differs (docs/SPEC.md §3.5): shared sampling, the informed_peer and split_knowledge
scenarios, the post-reset next meta-observation, the signed value gain and the defaults the measurements support."""

from __future__ import annotations

import itertools

import pytest
import torch
from conftest import smoke_config
from test_lectr_teaching import step_experience

from algorithms.learners.kinds import LearnerConfig
from algorithms.tabular.learners import TabularQLearner
from algorithms.tabular.team import TabularTeam
from algorithms.teaching.draws import Draws
from algorithms.teaching.lectr import knowledge
from algorithms.teaching.lectr.config import LectrConfig
from algorithms.teaching.lectr.meta_rewards import SignedValueGain, ValueEstimationGain
from algorithms.teaching.lectr.policies import AdvisingPolicies, EquivariantTeacher, make_policies
from algorithms.teaching.lectr.procedure import LectrProcedure
from algorithms.teaching.lectr.sessions import SessionBatch
from dectl.context import RunContext
from dectl.schema import ConfigError
from runtime.config import validate

TINY = {"name": "lectr", "sessions": 8, "rounds": 1, "session_frames": 60, "test_sessions": 4, "test_frames": 60,
        "eval_every": 20, "eval_episodes": 4, "informed_frames": 100}


def experiment(env=None, **algo):
    return validate(smoke_config(env or {"name": "hallway", "length": 4}, {**TINY, **algo}))


def test_shared_draws_keep_each_actors_marginal_and_make_equal_actors_agree():
    B = 40_000
    probs = torch.tensor([0.1, 0.6, 0.3]).expand(B, 2, 3)  # two actors, one distribution
    for shared, agree in ((True, 1.0), (False, float((probs[0, 0] ** 2).sum()))):
        draws = Draws(torch.Generator().manual_seed(0), shared=shared)
        draws.next_step(B, "cpu")
        choice = draws.categorical(probs, "advice")
        for actor in range(2):
            freq = torch.bincount(choice[:, actor], minlength=3).float() / B
            assert torch.allclose(freq, probs[0, 0], atol=4 * (0.25 / B) ** 0.5)  # ±4 sd of a share
        assert float((choice[:, 0] == choice[:, 1]).float().mean()) == pytest.approx(agree, abs=0.01)


def test_shared_draws_reach_the_meta_actions_and_are_fresh_each_step():
    pol = AdvisingPolicies(2, 3, (3, 3), hidden=8)
    pol.teachers[1].load_state_dict(pol.teachers[0].state_dict())  # two teachers of one advising policy
    s, p = torch.zeros(5000, 2, pol.student_dim), torch.zeros(5000, 2, pol.pair_dim)
    draws = Draws(torch.Generator().manual_seed(0), shared=True)
    draws.next_step(5000, "cpu")
    _, first = pol.sample(s, p, draws)
    assert torch.equal(first[:, 0], first[:, 1])  # identical teachers on identical inputs: one answer
    draws.next_step(5000, "cpu")
    _, second = pol.sample(s, p, draws)
    assert float((first == second).float().mean()) < 0.6  # a new step, new uniforms
    _, apart = pol.sample(s, p, Draws(torch.Generator().manual_seed(1)))
    assert float((apart[:, 0] == apart[:, 1]).float().mean()) < 0.6


def test_shared_sampling_reaches_the_controls_and_heuristics_of_the_meta_test(tmp_path):
    agreement = {}
    for shared in (True, False):
        exp = experiment(shared_sampling=shared, knowledge="none", rounds=0,
                         compare=["no_teaching", "random_advice", "teacher_greedy", "early_advising"])
        run = LectrProcedure(exp, RunContext(tmp_path / str(shared), progress=False))
        curves = run._meta_test(_NoBar())
        agreement[shared] = {m: c["diagnostics"]["advice_agreement"] for m, c in curves.items() if m != "no_teaching"}
    for method in ("random_advice", "teacher_greedy", "early_advising"):
        assert agreement[True][method] > 0.99, method  # one label for both students at every advised step
        assert agreement[False][method] < 0.8, method  # apart: ties and random advice broken independently


class _NoBar:
    def update(self, n):
        pass


def test_informed_peer_starts_one_agent_per_session_from_its_own_tasks_pretrained_table():
    exp = experiment(knowledge="informed_peer", informed_level=1.0)
    batch = SessionBatch(exp.algo, exp.env, exp.info, 32, 5, "cpu")
    informed = knowledge.pretrain(exp.algo, exp.env, exp.info, batch.env.task, 32,
                                  5 + knowledge.KNOWLEDGE_SEED_OFFSET, "cpu")
    roles = batch.knowledge.informed
    assert set(roles.tolist()) == {0, 1}  # the role is drawn per session, not fixed
    forward = torch.where(batch.env.task["mirror"] == 1, 0, 2)  # the action toward the goal, by label
    label = (batch.env.task["perm"] == forward.unsqueeze(1)).float().argmax(1)
    for b in range(32):
        r = int(roles[b])
        own, fresh = batch.team.learners[r].q[b], batch.team.learners[1 - r].q[b]
        assert torch.equal(own, informed[r].q[b])  # level 1: the whole pre-trained table of this session's task
        assert not fresh.any()
        visited = informed[r].visits[b] > 0
        goal = int(batch.env._goal[b, 0, 0])
        on_path = visited.clone()
        on_path[goal] = False
        assert (own[on_path].argmax(-1) == label[b]).all()  # it knows this session's forward label
    eps = [lrn.session_epsilon(32) for lrn in batch.team.learners]
    for i, e in enumerate(eps):
        assert torch.allclose(e[roles == i], torch.tensor(0.05)) and (e[roles != i] == 1.0).all()


def test_informed_level_keeps_that_share_and_split_knowledge_deals_disjoint_parts():
    visited = torch.ones(64, 2, 10, dtype=torch.bool)
    gen = torch.Generator().manual_seed(0)
    half = knowledge.draw_knowledge("informed_peer", 0.5, visited, gen)
    assert (half.keep.sum(-1).sum(-1) == 5).all()
    split = knowledge.draw_knowledge("split_knowledge", 1.0, visited, gen)
    assert not (split.keep[:, 0] & split.keep[:, 1]).any() and split.keep.any(1).all()  # disjoint, covering
    assert (split.keep.sum(-1) == 5).all() and (split.informed == -1).all()
    owners = split.keep[:, 0].float().mean(0)
    assert 0.2 < float(owners.min()) and float(owners.max()) < 0.8  # parts differ between sessions


def test_the_next_meta_observation_is_where_the_next_step_starts_after_a_reset():
    """Each meta-transition's next meta-observation equals the following step's own meta-observation — also where
    an episode ended in between, when it is the reset's first observation, not the goal cell (tabular, recurrent)."""
    for learner in ({}, {"learner": {"kind": "drqn"}, "knowledge": "none"}):
        exp = experiment({"name": "hallway", "length": 2}, update_every=10_000, **learner)
        policies = make_policies(exp.algo, exp.info, "cpu")
        batch = SessionBatch(exp.algo, exp.env, exp.info, 8, 0, "cpu")
        resets = 0
        for _ in range(30):
            batch.step(policies, learn_advisers=True)
            resets += int(batch.td.get("is_init").sum())
        for earlier, later in itertools.pairwise(batch.pending):
            assert torch.allclose(earlier[5], later[0], atol=1e-5) and torch.allclose(earlier[6], later[1], atol=1e-5)
        assert resets > 0


def test_the_signed_value_gain_is_negative_where_advice_undoes_what_a_student_knew():
    team = TabularTeam([TabularQLearner(LearnerConfig(lr=0.5), 3, 3, 0.9, sessions=2, generator=torch.Generator())
                        for _ in range(2)])
    for lrn in team.learners:
        lrn.q[:, 0, 1] = 2.0  # it overvalues the advised action: the step's reward of 1 ends the episode
    experience, td = step_experience([True, False], team)
    svg, veg = SignedValueGain(0.5), ValueEstimationGain(0.0)
    before = svg.before(experience)
    team.learn(td)
    reward = svg.after(experience, before)
    assert reward[0] == pytest.approx(2 * (1.5 - 2.0) / 0.5) and reward[1] == 0.0  # both students, advised: −2
    assert float(veg.after(experience, before)[0]) == 0.0  # VEG cannot see a loss


def test_the_defaults_are_the_measured_ones():
    cfg = LectrConfig()
    assert cfg.teacher_head == "equivariant" and cfg.random_streams == "separate" and cfg.shared_sampling
    assert cfg.test_sessions >= 100 and cfg.knowledge == "auto"
    exp = experiment()
    policies = make_policies(exp.algo, exp.info, "cpu")
    assert all(isinstance(t, EquivariantTeacher) for t in policies.teachers)
    assert knowledge.resolve("auto", "hallway", True) == "informed_peer"
    assert knowledge.resolve("auto", "room", True) == knowledge.resolve("auto", "hallway", False) == "none"


@pytest.mark.parametrize("env, algo, message", [
    ({"name": "hallway"}, {"informed_level": 1.5}, "informed_level"),
    ({"name": "room"}, {"knowledge": "split_knowledge"}, "domains that can split: hallway"),
    ({"name": "hallway"}, {"knowledge": "informed_peer", "learner": {"kind": "drqn"}}, "recurrent learners"),
    ({"name": "nuclear"}, {"knowledge": "split_knowledge"}, "need discrete observations; env=nuclear's are continuous"),
    ({"name": "hallway"}, {"knowledge": "informed_peer", "pretrain_agent": 1, "randomize": False}, "set one of them"),
])
def test_bad_knowledge_configs_are_refused_in_one_sentence(env, algo, message):
    with pytest.raises(ConfigError, match=message):
        experiment(env, **algo)


def test_knowledge_on_a_domain_without_optimal_actions_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="hallway, room and repeated_game do"):
        LectrProcedure(experiment({"name": "mast", "grid": 3}, knowledge="informed_peer"),
                       RunContext(tmp_path, progress=False))


def test_shared_sampling_says_which_controls_it_leaves_unaffected(tmp_path):
    run = LectrProcedure(experiment(compare=["no_teaching", "fixed_advice"]), RunContext(tmp_path, progress=False))
    assert any("leaves no_teaching, fixed_advice unaffected" in note for note in run.notes)
