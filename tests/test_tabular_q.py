"""Independent (hysteretic) tabular Q-learning: the update rule, batching, sessions and that it learns."""

from __future__ import annotations

import pytest
import torch
from conftest import smoke_config
from tensordict import TensorDict

from algorithms import ALGORITHMS, algo_config
from envs import make_env
from envs.base import GROUP, EnvInfo
from runtime.config import validate
from runtime.run import run_experiment

INFO = EnvInfo("toy", n_agents=2, n_actions=(2, 2), obs_dim=1, obs_cardinality=2, horizon=10, gamma=0.9)


def learner(**options):
    return ALGORITHMS["iql"](algo_config({"name": "iql", **options}), INFO, "cpu", 0)


def table(algo, agent: int, session: int = 0) -> torch.Tensor:
    """Agent ``agent``'s Q table [states, actions] in ``session`` (a view: writes reach the learner)."""
    return algo.team.learners[agent].q[session]


def transition(s, a, r, s2, terminated, B=1):
    def agents(**kv):
        return TensorDict(kv, batch_size=(B, 2))

    return TensorDict(
        {
            GROUP: agents(observation_index=torch.tensor(s).expand(B, 2), action=torch.tensor(a).expand(B, 2)),
            "next": TensorDict(
                {GROUP: agents(observation_index=torch.tensor(s2).expand(B, 2),
                               reward=torch.full((B, 2, 1), float(r)),
                               terminated=torch.full((B, 2, 1), terminated))},
                batch_size=(B,),
            ),
        },
        batch_size=(B,),
    )


def test_update_matches_the_q_learning_rule():
    q = learner(lr=0.5)
    for agent in (0, 1):
        table(q, agent)[1] = torch.tensor([0.0, 2.0])
    q.learn(transition([0, 0], [1, 0], 1.0, [1, 1], False))
    expected = 0.5 * (1.0 + 0.9 * 2.0)
    assert table(q, 0)[0, 1].item() == pytest.approx(expected)
    assert table(q, 1)[0, 0].item() == pytest.approx(expected)
    assert table(q, 0)[0, 0].item() == 0.0, "untaken actions unchanged"


def test_terminal_transitions_do_not_bootstrap():
    q = learner(lr=1.0)
    for agent in (0, 1):
        table(q, agent)[1] = 5.0
    q.learn(transition([0, 0], [0, 0], 1.0, [1, 1], True))
    assert [table(q, a)[0, 0].item() for a in (0, 1)] == [1.0, 1.0]


def test_negative_td_errors_are_scaled_by_beta():
    plain, hysteretic = learner(lr=0.5), learner(lr=0.5, beta=0.2)
    for q in (plain, hysteretic):
        for agent in (0, 1):
            table(q, agent)[0, 0] = 1.0
        q.learn(transition([0, 0], [0, 0], 0.0, [1, 1], True))  # δ = −1
    assert table(plain, 0)[0, 0].item() == pytest.approx(0.5)
    assert table(hysteretic, 0)[0, 0].item() == pytest.approx(1.0 - 0.5 * 0.2)
    up = learner(lr=0.5, beta=0.2)
    up.learn(transition([0, 0], [0, 0], 1.0, [1, 1], True))  # δ = +1: full rate
    assert table(up, 0)[0, 0].item() == pytest.approx(0.5)


def test_batched_samples_of_one_state_action_act_like_sequential_updates():
    q = learner(lr=0.1, num_envs=4)
    q.learn(transition([0, 0], [0, 0], 1.0, [1, 1], True, B=4))
    assert table(q, 0)[0, 0].item() == pytest.approx(1 - 0.9**4)


def test_sessions_keep_independent_tables():
    q = learner(num_envs=4, sessions=2, lr=1.0)
    td = transition([0, 0], [0, 0], 1.0, [1, 1], True, B=4)
    td.get(("next", GROUP, "reward"))[2:] = 0.0  # session 1 sees no reward
    td.get(("next", GROUP, "reward"))[:2] = 1.0
    q.learn(td)
    assert [table(q, a, session=0)[0, 0].item() for a in (0, 1)] == [1.0, 1.0]
    assert [table(q, a, session=1)[0, 0].item() for a in (0, 1)] == [0.0, 0.0]


def test_agents_never_choose_actions_they_do_not_have():
    info = EnvInfo("toy", 2, (2, 4), 1, 1, 1, 0.9)
    q = ALGORITHMS["iql"](algo_config({"name": "iql", "num_envs": 512}), info, "cpu", 0)
    td = TensorDict({GROUP: TensorDict({"observation_index": torch.zeros(512, 2, dtype=torch.long)},
                                       batch_size=(512, 2))}, batch_size=(512,))
    for explore in (True, False):
        action = q.act(td, explore).get((GROUP, "action"))
        assert action[:, 0].max() <= 1 and action[:, 1].max() == 3


def test_epsilon_decays_linearly_over_frames():
    q = learner(epsilon_start=1.0, epsilon_end=0.1, epsilon_frames=100, num_envs=50)
    assert q.epsilon == 1.0
    q.learn(transition([0, 0], [0, 0], 0.0, [1, 1], False, B=50))  # one step of 50 episodes: 50 frames
    assert q.epsilon == pytest.approx(0.55)
    for _ in range(20):
        q.learn(transition([0, 0], [0, 0], 0.0, [1, 1], False, B=50))
    assert q.epsilon == pytest.approx(0.1)
    sessions = learner(epsilon_start=1.0, epsilon_end=0.1, epsilon_frames=100, num_envs=50, sessions=2)
    sessions.learn(transition([0, 0], [0, 0], 0.0, [1, 1], False, B=50))  # 25 frames for each session
    assert sessions.epsilon == pytest.approx(1.0 - 0.9 * 0.25)


@pytest.mark.slow
def test_iql_learns_the_coordination_game(tmp_path):
    cfg = smoke_config({"name": "repeated_game", "preset": "coordination"}, {"name": "iql", "epsilon_frames": 500},
                       frames=1500, eval_every=500)
    summary = run_experiment(validate(cfg), tmp_path).summary
    assert summary["final_success"] == 1.0 and summary["final_return"] == 1.0


@pytest.mark.slow
def test_iql_learns_hallway_of_length_three(tmp_path):
    """64 independent learner pairs, 2,000 frames each: independent learners can miscoordinate, so most (not all)
    sessions must reach the goal together — at least 3 in 4 (seed 0: 53 of 64; with γ = 0 in the TD target, none)."""
    algo = {"name": "iql", "epsilon_frames": 750, "num_envs": 64, "sessions": 64}  # ε over 750 frames of a session
    cfg = smoke_config({"name": "hallway", "length": 3}, algo, frames=128_000, eval_every=12_800, eval_episodes=128)
    summary = run_experiment(validate(cfg), tmp_path).summary
    finals = summary["per_session"]["sessions"]["final_return"]
    assert sum(f == 1.0 for f in finals) >= 48, finals


def test_random_policy_is_uniform_over_actions():
    env = make_env({"name": "mast"}, num_envs=20_000, seed=0)
    algo = ALGORITHMS["random"](algo_config({"name": "random"}), env.info, "cpu", 0)
    counts = torch.bincount(algo.act(env.reset(), True).get((GROUP, "action")).reshape(-1), minlength=5)
    assert (counts.float() / counts.sum() - 0.2).abs().max() < 0.01


def test_an_agents_update_reads_nothing_of_its_teammates():
    """Decentralization guard: changing agent 1's observation, action and table leaves agent 0's update alone."""
    a, b = learner(lr=0.5), learner(lr=0.5)
    table(b, 1)[:] = torch.randn(2, 2)  # teammate's table differs
    ta = transition([0, 0], [1, 0], 1.0, [1, 0], False)
    tb = transition([0, 1], [1, 1], 1.0, [1, 1], False)
    a.learn(ta)
    b.learn(tb)
    assert torch.equal(table(a, 0), table(b, 0))
