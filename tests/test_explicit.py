"""Explicit-model Dec-POMDPs, the .dpomdp reader and the NAMO domain (docs/SPEC.md §2.8-2.9)."""

from __future__ import annotations

import pytest
import torch
from conftest import ROOT

from dectl.schema import ConfigError
from envs import GROUP, make_env
from envs.dpomdp import read_dpomdp
from envs.evaluation import discounted_returns, evaluate
from envs.explicit import DecTigerConfig, alias_tables
from envs.namo import GO_GOAL, GO_HEAVY, GO_LIGHT, PUSH

TIGER_FILE = ROOT / "tests" / "data" / "tiger.dpomdp"


def test_the_dpomdp_reader_gives_the_published_dectiger_model():
    read, typed = read_dpomdp(TIGER_FILE, horizon=3), DecTigerConfig().model()
    for key in ("b0", "T", "O", "R"):
        assert torch.allclose(getattr(read, key), getattr(typed, key), atol=1e-12), key
    assert read.actions[0] == ("listen", "open-left", "open-right") and read.gamma == 1.0


def write(tmp_path, text: str):
    path = tmp_path / "bad.dpomdp"
    path.write_text(text)
    return path


HEADER = "agents: 2\ndiscount: 0.9\nvalues: reward\nstates: 2\nstart:\nuniform\nactions:\n2\n2\nobservations:\n1\n1\n"


@pytest.mark.parametrize("body,message", [
    ("T: * :\nuniform\nO: * :\nuniform\nR: 0 0 : 0 : * : * : oops\n", r"bad.dpomdp:17: reward must be a number"),
    ("T: * :\nuniform\nO: * :\nuniform\nR: 0 5 : 0 : * : * : 1\n", r"bad.dpomdp:17: '5' names no action"),
    ("T: * :\n0.5 0.5\n", r"bad.dpomdp:13: a transition matrix needs a 2 × 2 matrix, got 2 numbers"),
    ("T: * :\nuniform\nT: 0 0 : 0 : 1 : 0.7\nO: * :\nuniform\n", r"the T distribution at index \(0, 0\) sums to 1.2"),
    ("T: * :\nuniform\nO: * :\nuniform\nQ: nonsense\n", r"bad.dpomdp:17: 'Q' is no statement of the format"),
])
def test_a_file_that_does_not_parse_is_refused_with_its_line_and_reason(tmp_path, body, message):
    with pytest.raises(ConfigError, match=message):
        read_dpomdp(write(tmp_path, HEADER + body), horizon=3)


def test_a_file_that_declares_too_few_action_lines_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r":7: actions needs one line per agent \(2\), got 1"):
        read_dpomdp(write(tmp_path, HEADER.replace("actions:\n2\n2\n", "actions:\n2\n")), horizon=3)


def test_the_dpomdp_environment_runs_a_users_file_and_refuses_a_missing_one():
    env = make_env({"name": "dpomdp", "path": str(TIGER_FILE), "horizon": 4}, num_envs=3, seed=0)
    td = env.reset()
    assert td.get((GROUP, "observation_index")).tolist() == [[2, 2]] * 3, "the start symbol"
    with pytest.raises(ConfigError, match=r"env.path=/nowhere.dpomdp is not a file"):
        make_env({"name": "dpomdp", "path": "/nowhere.dpomdp"})


def test_sampled_transitions_and_observations_follow_the_model():
    """Both agents listening: the tiger stays and each hears its side with probability 0.85, independently."""
    env = make_env({"name": "dectiger", "horizon": 10}, num_envs=40_000, seed=1)
    env.reset()
    before = env.state.clone()
    env.advance(torch.zeros(40_000, 2, dtype=torch.long))
    assert torch.equal(env.state, before)
    heard = env.observation_index() == before.unsqueeze(-1)  # hear-left = 0 = tiger-left
    assert heard.float().mean().item() == pytest.approx(0.85, abs=0.006)
    both = heard.all(-1).float().mean().item()
    assert both == pytest.approx(0.85**2, abs=0.007)
    env.advance(torch.full((40_000, 2), 1))  # an opening: the tiger is re-drawn uniformly
    assert env.state.float().mean().item() == pytest.approx(0.5, abs=0.01)


def test_a_finite_horizon_episode_terminates_and_an_infinite_one_is_truncated():
    for name, terminated in (("dectiger", True), ("recycling", False)):
        env = make_env({"name": name, "horizon": 3}, num_envs=2, seed=0)
        td = env.reset()
        for _ in range(3):
            td.set((GROUP, "action"), torch.zeros(2, 2, dtype=torch.long))
            out, td = env.step_and_maybe_reset(td)
        assert out.get(("next", "done")).all()
        assert bool(out.get(("next", "terminated")).all()) == terminated


def test_alias_tables_reproduce_the_probabilities_and_never_draw_an_impossible_outcome():
    probs = torch.tensor([[0.1, 0.0, 0.6, 0.3], [0.0, 0.0, 1.0, 0.0], [0.25] * 4], dtype=torch.float64)
    keep, alias = alias_tables(probs)
    expected = torch.zeros_like(probs)
    for r in range(3):
        for j in range(4):
            expected[r, j] += keep[r, j] / 4
            expected[r, alias[r, j]] += (1 - keep[r, j]) / 4
    assert torch.allclose(expected, probs, atol=1e-12)
    assert (keep[probs == 0] == 0).all()


# ---------------------------------------------------------------------------------------------- NAMO
def namo(**options):
    env = make_env({"name": "namo", "slip": 0.0, "obs_noise": 0.0, **options}, num_envs=4, seed=0)
    env.reset()
    return env


def play(env, *joint):
    out = []
    for a in joint:
        out.append(env.advance(torch.tensor([a] * env.batch_size[0])))
    return out


def test_the_coordinated_route_through_the_heavy_gap_takes_six_steps():
    env = namo(heavy_push=1.0)
    results = play(env, (GO_HEAVY, GO_HEAVY), (PUSH, PUSH), (GO_GOAL, GO_GOAL))
    rewards = [r[0][0].item() for r in results]
    assert rewards == [-2.0, -1.0, -3.0] and results[-1][1].all() and results[-1][3].all()


def test_one_agent_alone_cannot_move_the_heavy_obstacle_but_clears_the_light_one():
    env = namo(heavy_push=1.0, light_push=1.0)
    play(env, (GO_HEAVY, GO_LIGHT), (PUSH, PUSH))
    assert not env.heavy.any() and env.light.all()
    reward, terminated, _, _ = play(env, (GO_GOAL, GO_GOAL))[0]
    assert terminated.all() and reward[0].item() == -(3 + 4 + 0) and (env.place == 3).all()


def test_going_to_the_goal_with_no_cleared_gap_wastes_a_step_and_the_floor_is_minus_the_horizon():
    env = namo()
    total = torch.zeros(4)
    for _ in range(25):
        reward, terminated, truncated, _ = env.advance(torch.full((4, 2), GO_GOAL))
        total += reward
    assert (env.place == 0).all() and truncated.all() and not terminated.any()
    assert total.tolist() == [-25.0] * 4


def test_an_epoch_lasts_as_long_as_the_longer_macro_action_and_reports_its_steps():
    env = namo()
    play(env, (GO_HEAVY, GO_LIGHT))
    assert env.duration.tolist() == [4.0] * 4 and env.elapsed.tolist() == [4] * 4
    assert env.discount_steps == "duration"


def test_observations_say_where_the_agent_is_and_what_it_reads_at_a_gap():
    env = namo(light_push=1.0)
    play(env, (GO_HEAVY, GO_LIGHT))
    assert env.observation_index().tolist() == [[2, 4]] * 4  # H blocked, L blocked
    play(env, (PUSH, PUSH))
    assert env.observation_index().tolist() == [[2, 5]] * 4  # L now clear
    noisy = make_env({"name": "namo", "obs_noise": 0.3}, num_envs=20_000, seed=3)
    noisy.reset()
    noisy.advance(torch.full((20_000, 2), GO_HEAVY))
    wrong = (noisy.observation_index() == 3).float().mean().item()  # "clear" read at a blocked gap
    assert wrong == pytest.approx(0.3, abs=0.012)


def test_returns_are_discounted_per_step_at_the_epochs_of_a_semi_markov_domain():
    """γ^(steps elapsed) at each epoch: go to H (2 steps), push (1), go to G (3) with γ = 0.9 is
    −2 − 0.9²·1 − 0.9³·3, in both the learners' evaluation and the fast rollouts."""
    expected = -2 - 0.9**2 - 3 * 0.9**3
    plan = [(GO_HEAVY, GO_HEAVY), (PUSH, PUSH), (GO_GOAL, GO_GOAL)]
    cfg = {"name": "namo", "slip": 0.0, "heavy_push": 1.0, "gamma": 0.9}

    def act(index, is_init, decide=None, step={"t": 0}):  # noqa: B006 - the script's position
        step["t"] = 0 if bool(is_init.all()) else step["t"] + 1
        return torch.tensor([plan[min(step["t"], 2)]] * index.shape[0])

    fast = discounted_returns(act, make_env(cfg, num_envs=3, seed=0), 0.9, 0)
    assert fast.tolist() == pytest.approx([expected] * 3)

    def act_td(td):
        td.set((GROUP, "action"), act(td.get((GROUP, "observation_index")), td.get("is_init").view(-1)))
        return td

    general = evaluate(act_td, make_env(cfg, num_envs=3, seed=0), 0.9, 0).discounted_return
    assert general.tolist() == pytest.approx([expected] * 3, abs=1e-5)
