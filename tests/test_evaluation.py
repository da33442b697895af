"""The evaluation metrics beyond return: the MAMT specialization index (claim C4)."""

import math

import pytest
import torch

from envs import make_env
from envs.base import GROUP
from envs.evaluation import evaluate, specialization_index


def test_specialization_index_formula():
    always_same = torch.tensor([[0, 1]] * 10)
    assert specialization_index(always_same, 2) == pytest.approx(1.0)
    half = torch.tensor([[0, 1]] * 5 + [[1, 0]] * 5)
    assert specialization_index(half, 2) == pytest.approx(0.0)
    three_quarters = torch.tensor([[0, 1]] * 3 + [[1, 0]])  # p_max = 0.75 -> (0.75 - 0.5) / 0.5
    assert specialization_index(three_quarters, 2) == pytest.approx(0.5)
    assert math.isnan(specialization_index(torch.zeros(0, 2, dtype=torch.long), 2))


def _chaser(env, swap: torch.Tensor):
    """Each agent walks to its target: agent i to target i, or to the other one where ``swap``."""

    def policy(td):
        pos = env.positions()
        targets = torch.where(swap.view(-1, 1, 1), pos["targets"].flip(1), pos["targets"])
        d = targets - pos["agents"]
        act = torch.where(d[..., 0] > 0, 3, torch.where(d[..., 0] < 0, 2,
                          torch.where(d[..., 1] > 0, 0, torch.where(d[..., 1] < 0, 1, 4))))
        return td.set((GROUP, "action"), act)

    return policy


def test_specialized_policy_scores_high_and_random_assignment_low():
    env = make_env({"name": "mamt", "flicker": 0.0, "agent_noise": 0.0}, num_envs=256, seed=0)
    assert "eval_specialization" in env.eval_metric_keys
    fixed = evaluate(_chaser(env, torch.zeros(256, dtype=torch.bool)), env, 0.95, seed=1).means()
    coin = torch.rand(256, generator=torch.Generator().manual_seed(0)) < 0.5
    mixed = evaluate(_chaser(env, coin), env, 0.95, seed=1).means()
    assert fixed["eval_success"] == mixed["eval_success"] == 1.0
    assert fixed["eval_specialization"] > 0.7  # a few captures swap targets as they move onto the agents
    assert mixed["eval_specialization"] < 0.2


def test_random_policy_shows_no_specialization():
    env = make_env({"name": "mamt"}, num_envs=2000, seed=0)
    gen = torch.Generator().manual_seed(0)
    stats = evaluate(lambda td: td.set((GROUP, "action"), torch.randint(5, (2000, 2), generator=gen)), env, 0.95,
                     seed=3).means()
    assert stats["eval_success"] > 0.3 and stats["eval_specialization"] < 0.1


def test_single_target_domains_report_no_specialization():
    env = make_env({"name": "mast"}, num_envs=8, seed=0)
    assert env.eval_metric_keys == ()
    stats = evaluate(lambda td: td.set((GROUP, "action"), torch.full((8, 2), 4)), env, 0.95, seed=0)
    assert "eval_specialization" not in stats.means()
