"""The nuclear contamination domain (docs/SPEC.md §2.10): macro-action effects, failures, durations, asynchronous
decisions, per-step discounting, the grid observation index and seed batching."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import assert_episode_state_replays, random_rollout

from dectl.schema import ConfigError
from envs import GROUP, env_config, make_env
from envs import nuclear as domain
from envs.capabilities import BoundedObservations
from envs.discretize import grid_index
from envs.evaluation import discounted_returns, evaluate
from envs.nuclear import BASE, BASE_RADIUS, COLLECT, CORRECT_POSITION, NAVIGATE_BASE, NAVIGATE_WASTE, WASTE

EXACT = {"failure": 0.0, "fixed_durations": True}
"""No failures, every macro-action exactly its mean: navigate 3 steps, correct 1, collect 2."""


def nuclear(num_envs: int = 4, seed: int = 0, **options):
    env = make_env({"name": "nuclear", **options}, num_envs=num_envs, seed=seed)
    env.reset()
    return env


def act(env, actions) -> torch.Tensor:
    """One step with the same action for every robot (an int) or per robot (a list); the step's team reward."""
    action = torch.as_tensor(actions).expand(env.batch_size[0], env.n_agents)
    return env.advance(action)[0]


def distance(points: torch.Tensor, centre) -> torch.Tensor:
    return (points - torch.tensor(centre)).norm(dim=-1)


def test_collect_succeeds_only_inside_s_and_empty_handed():
    env = nuclear(**EXACT, agents=4)
    (cx, cy), (dx, dy) = WASTE
    env.place(torch.tensor([[cx + 0.54, cy], [cx + 0.56, cy], [dx, dy - 0.5], [dx, dy]]))
    env.carrying[:] = torch.tensor([False, False, False, True])
    rewards = [act(env, COLLECT), act(env, COLLECT)]  # collect lasts 2 steps
    assert rewards[0].tolist() == [0.0] * 4, "nothing before the macro-action ends"
    assert rewards[1].tolist() == [2.0] * 4, "inside S empty-handed: +1 each; outside S or carrying: 0"
    assert env.carrying.tolist() == [[True, False, True, True]] * 4
    assert env.decisions().all()
    assert act(env, COLLECT).tolist() == [0.0] * 4 and act(env, COLLECT).tolist() == [0.0] * 4, "carrying: no more"


def test_failure_rate_is_the_configured_probability():
    """correct_position (1 step) from inside L but outside S moves the robot into S unless it fails."""
    env = nuclear(num_envs=4000, seed=1)
    start = torch.tensor(WASTE[0]) + torch.tensor([1.0, 0.0])
    env.place(start)
    act(env, CORRECT_POSITION)
    failed = (env.position == start).all(-1)
    assert env.decisions().all()
    n, p = failed.numel(), 0.3
    assert abs(failed.float().mean().item() - p) < 2.576 * math.sqrt(p * (1 - p) / n)
    moved = ~failed
    assert (distance(env.position[moved], WASTE[0]) <= domain.SMALL_RADIUS + 1e-5).all()
    for failure, rate in ((0.0, 0.0), (1.0, 1.0)):
        env = nuclear(num_envs=50, failure=failure)
        env.place(start)
        act(env, CORRECT_POSITION)
        assert (env.position == start).all(-1).float().mean().item() == rate


def test_navigation_lands_in_its_region_and_the_base_deposits():
    env = nuclear(num_envs=2000, **EXACT)
    env.place(torch.tensor(WASTE[1]))
    env.carrying[:] = True
    for _ in range(3):
        act(env, NAVIGATE_BASE)
    assert (distance(env.position, BASE) <= BASE_RADIUS + 1e-5).all() and not env.carrying.any()
    for _ in range(3):
        act(env, NAVIGATE_WASTE)
    to_site = torch.stack([distance(env.position, c) for c in WASTE], -1)
    assert (to_site.min(-1).values <= domain.LARGE_RADIUS + 1e-5).all()
    first = (to_site[..., 0] < to_site[..., 1]).float().mean().item()
    assert abs(first - 0.5) < 0.03, "each L disc with probability ½"
    inner = (to_site.min(-1).values < domain.LARGE_RADIUS / 2).float().mean().item()
    assert abs(inner - 0.25) < 0.03, "uniform over the disc's area"


def test_correct_position_lands_in_the_s_of_its_l_disc_and_does_nothing_elsewhere():
    env = nuclear(num_envs=500, agents=3, **EXACT)
    (ax, ay), (bx, by) = WASTE
    start = torch.tensor([[ax - 1.2, ay], [bx, by + 1.3], list(BASE)])
    env.place(start)
    act(env, CORRECT_POSITION)
    assert (distance(env.position[:, 0], WASTE[0]) <= domain.SMALL_RADIUS + 1e-5).all()
    assert (distance(env.position[:, 1], WASTE[1]) <= domain.SMALL_RADIUS + 1e-5).all()
    assert (env.position[:, 2] == start[2]).all(), "outside L the time is wasted"


def test_the_team_reward_counts_the_collections_completed_at_the_step():
    env = nuclear(num_envs=2, **EXACT)
    centre = torch.tensor(WASTE[0])
    away = centre + torch.tensor([0.0, 1.0])
    env.place(torch.stack([torch.stack([centre, centre, away]), torch.stack([centre, centre, centre])]))
    assert act(env, COLLECT).tolist() == [0.0, 0.0]
    out = act(env, COLLECT)
    assert out.tolist() == [2.0, 3.0]
    # asynchronous: robots finishing at different steps are counted at their own steps
    env = nuclear(num_envs=1, **EXACT)
    env.place(centre)
    assert act(env, [COLLECT, CORRECT_POSITION, NAVIGATE_BASE]).item() == 0.0  # robot 1 decides again
    assert act(env, [COLLECT, COLLECT, COLLECT]).item() == 1.0  # robot 0's collect ends; robot 1 starts one
    assert act(env, [COLLECT, COLLECT, COLLECT]).item() == 1.0  # robot 1's ends


CYCLE = (NAVIGATE_WASTE, CORRECT_POSITION, COLLECT, NAVIGATE_BASE)


def cycling_policy(env):
    """Each robot runs waste → correct → collect → base → … at its own decisions (a scripted controller)."""
    made = torch.zeros(env.batch_size[0], env.n_agents, dtype=torch.long)

    def choose(decide):
        nonlocal made
        action = torch.tensor(CYCLE)[made % 4]
        made = made + decide.long()
        return action

    return choose


def test_returns_are_discounted_per_primitive_step():
    """One robot, no failures, fixed durations: a cycle of 3 + 1 + 2 + 3 steps; collections complete at steps 5, 14,
    23, 32 of the 40."""
    expected = sum(0.9**t for t in (5, 14, 23, 32))
    env = nuclear(num_envs=3, agents=1, **EXACT)
    choose = cycling_policy(env)
    value = discounted_returns(lambda index, is_init, decide: choose(decide), env, 0.9, seed=0)
    assert value.tolist() == pytest.approx([expected] * 3, rel=1e-6)

    env = nuclear(num_envs=3, agents=1, **EXACT)
    choose = cycling_policy(env)

    def policy(td):
        td.set((GROUP, "action"), choose(env.decisions()))
        return td

    stats = evaluate(policy, env, 0.9, seed=0)
    assert stats.discounted_return.tolist() == pytest.approx([expected] * 3, rel=1e-6)
    assert stats.ret.tolist() == [4.0] * 3 and stats.length.tolist() == [40] * 3 and stats.success.all()


def test_only_the_robots_whose_macro_action_ended_decide():
    env = nuclear(num_envs=2, agents=2, obs_noise=0.2, **EXACT)
    assert env.asynchronous and env.decisions().all()
    env.place(torch.stack([torch.tensor(WASTE[0]), env.position[0, 1]]))
    first = env.observation().clone()
    act(env, [NAVIGATE_BASE, CORRECT_POSITION])  # 3 steps and 1
    assert env.decisions().tolist() == [[False, True]] * 2
    seen = env.observation()
    assert torch.equal(seen[:, 0], first[:, 0]) and not torch.equal(seen[:, 1], first[:, 1])
    act(env, [COLLECT, CORRECT_POSITION])  # robot 0's action is ignored
    assert env.macro_action[:, 0].tolist() == [NAVIGATE_BASE] * 2 and env.decisions().tolist() == [[False, True]] * 2
    assert torch.equal(env.observation()[:, 0], first[:, 0]), "held between decisions"
    act(env, [COLLECT, COLLECT])
    assert env.decisions().tolist() == [[True, False]] * 2
    assert (distance(env.position[:, 0], BASE) <= BASE_RADIUS + 1e-5).all(), "the running navigate_base completed"
    assert not torch.equal(env.observation()[:, 0], first[:, 0])
    env.reset()
    assert env.decisions().all()


@pytest.mark.parametrize("means", [{}, {"navigate_base_time": 2.5, "navigate_waste_time": 3.7, "correct_time": 4.0,
                                         "collect_time": 1.0}])
def test_durations_have_their_configured_means(means):
    env = nuclear(num_envs=3000, seed=2, **means)
    config = env.config
    mean = torch.tensor([config.navigate_base_time, config.navigate_waste_time, config.correct_time,
                         config.collect_time])
    for action in range(4):
        env.reset()
        ended = torch.zeros(env.batch_size[0], env.n_agents, dtype=torch.long)
        steps = 0
        while not (ended > 0).all() and steps < 20:
            act(env, action)
            steps += 1
            ended = torch.where((ended == 0) & env.decisions(), steps, ended)
        m = float(mean[action])
        k = math.ceil(2 * (m - 1) - 1e-9)
        sd = math.sqrt((m - 1) * (1 - (m - 1) / k) / ended.numel()) if k else 0.0
        assert ended.min() >= 1 and ended.max() <= 1 + k
        assert abs(ended.float().mean().item() - m) <= 3.3 * sd + 1e-9, domain.ACTIONS[action]
        if k:
            assert ended.float().std() > 0
    fixed = nuclear(num_envs=20, fixed_durations=True, navigate_waste_time=2.5)
    for steps in range(1, 4):
        act(fixed, NAVIGATE_WASTE)
        assert fixed.decisions().all() == (steps == 3), "round(2.5) = 3 steps"


def test_grid_index_known_answers():
    low, high = torch.zeros(2), torch.full((2,), 5.0)
    points = torch.tensor([[0.0, 0.0], [4.99, 0.0], [0.0, 4.99], [5.0, 5.0], [2.5, 2.5], [2.4999, 2.5], [9.0, -1.0]])
    assert grid_index(points, low, high, 2).tolist() == [0, 2, 1, 3, 3, 1, 2]
    assert grid_index(torch.tensor([[1.0, 0.0], [0.999, 0.0], [4.0, 4.0], [0.0, 1.25]]), low, high, 5).tolist() == \
        [5, 0, 24, 1]
    assert grid_index(points, low, high, 1).tolist() == [0] * 7
    assert grid_index(torch.tensor([[1.3, 0.2], [4.9, 4.9]]), low, high, 4).tolist() == [4, 15]
    with pytest.raises(ValueError):
        grid_index(points, low, high, 0)


@pytest.mark.parametrize("d", [0, 1, 4])
def test_observation_index_is_the_grid_cell_of_the_observation(d):
    env = make_env({"name": "nuclear", "discretize": d}, num_envs=16, seed=0)
    assert env.info.obs_cardinality == (d * d if d else None) and env.info.obs_dim == 2
    assert isinstance(env, BoundedObservations)
    low, high = env.observation_bounds()
    assert low.tolist() == [0.0, 0.0] and high.tolist() == [5.0, 5.0]
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    seen = set()
    for _ in range(30):
        obs, index = td.get((GROUP, "observation")), td.get((GROUP, "observation_index"))
        assert ((obs >= 0) & (obs <= 5)).all()
        assert torch.equal(index, grid_index(obs, low, high, d) if d else torch.zeros_like(index))
        assert torch.equal(index, env.observation_index())
        seen |= set(index.unique().tolist())
        td.set((GROUP, "action"), torch.randint(0, 4, (16, 3), generator=g))
        _, td = env.step_and_maybe_reset(td)
    if d == 4:
        assert len(seen) > 4, "the observations visit several cells"


def rollout(env, steps: int, seed: int = 0) -> list[torch.Tensor]:
    return random_rollout(env, steps, lambda out, td: torch.cat([
        out.get(("next", GROUP, "observation")).flatten(1), out.get(("next", GROUP, "reward"))[:, :, 0],
        td.get((GROUP, "observation")).flatten(1)], 1), seed)


def test_seeding_is_deterministic_and_seed_blocks_equal_lone_batches():
    cfg = {"name": "nuclear", "horizon": 6, "discretize": 3}
    a, b = rollout(make_env(cfg, num_envs=4, seed=3), 14), rollout(make_env(cfg, num_envs=4, seed=3), 14)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    other = rollout(make_env(cfg, num_envs=4, seed=4), 14)
    assert not all(torch.equal(x, y) for x, y in zip(a, other, strict=True))
    # the same actions in both layouts: one generator of actions for the pair of lone batches
    g = torch.Generator().manual_seed(7)
    actions = [torch.randint(0, 4, (8, 3), generator=g) for _ in range(14)]
    both = make_env(cfg, num_envs=8, seed=[3, 5])
    lone = [make_env(cfg, num_envs=4, seed=s) for s in (3, 5)]
    td = both.reset()
    tds = [e.reset() for e in lone]
    for step, action in enumerate(actions):  # 14 steps at horizon 6: through two auto-resets
        td.set((GROUP, "action"), action)
        out, td = both.step_and_maybe_reset(td)
        for k, env in enumerate(lone):
            tds[k].set((GROUP, "action"), action[4 * k:4 * k + 4])
            single, tds[k] = env.step_and_maybe_reset(tds[k])
            for key in ((GROUP, "observation"), (GROUP, "observation_index"), (GROUP, "reward")):
                assert torch.equal(out.get(("next", *key))[4 * k:4 * k + 4], single.get(("next", *key))), (step, key)
            assert torch.equal(td.get((GROUP, "observation"))[4 * k:4 * k + 4], tds[k].get((GROUP, "observation")))
            assert torch.equal(both.decisions()[4 * k:4 * k + 4], env.decisions())
            for name, value in env.state_tensors().items():
                assert torch.equal(both.state_tensors()[name][4 * k:4 * k + 4], value), (step, name)


def test_episode_state_round_trips():
    env = make_env({"name": "nuclear"}, num_envs=8, seed=0)
    rollout(env, 7)
    action = torch.randint(0, 4, (8, 3), generator=torch.Generator().manual_seed(1))
    assert_episode_state_replays(env, action, 5, lambda e: e.observation())


@pytest.mark.parametrize("bad", [{"discretize": -1}, {"failure": 1.5}, {"failure": -0.1}, {"obs_noise": -0.1},
                                 {"collect_time": 0.5}, {"agents": 0}])
def test_bad_configs_are_refused(bad):
    with pytest.raises(ConfigError):
        env_config({"name": "nuclear", **bad})


@pytest.mark.parametrize("argv,domain", [(["env=mast", "env.discretize=3"], "mast"), (["env.discretize=4"], "hallway"),
                                         (["env=nuclear,dectiger", "env.discretize=2"], "dectiger")])
def test_discretize_on_a_domain_without_bounded_continuous_observations_stops_in_one_sentence(argv, domain, capsys):
    from experiments.run import check_discretize

    with pytest.raises(SystemExit) as stop:
        check_discretize(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: env.discretize grids a domain's bounded continuous observations, and env={domain} has "
                   "none (the domains that offer it: nuclear).")
    check_discretize(["env=nuclear", "env.discretize=3"])  # offered: no stop
    check_discretize(["+experiment=c11_discretization", "env.discretize=3"])  # the preset picks the domain
    check_discretize(["env=mast"])


def test_the_blind_cycle_control_is_the_four_node_controller_and_beats_uniform_macro_actions():
    from algorithms.fsc.controllers import ControllerSpace, FSCBatch, FSCPolicy
    from envs.evaluation import discounted_returns
    from experiments.nuclear_controls import Scripted, controls

    order = torch.tensor([1, 2, 3, 0])  # navigate_waste → correct_position → collect → navigate_base
    space = ControllerSpace((4, 4, 4), 1, 4)
    fsc = FSCBatch(order.view(1, 1, 4, 1).expand(1, 3, 4, 1), torch.tensor([1, 2, 3, 0]).view(1, 1, 4, 1)
                   .expand(1, 3, 4, 1), space)
    grid = make_env({"name": "nuclear", "discretize": 1}, num_envs=300, seed=5)
    plain = make_env({"name": "nuclear"}, num_envs=300, seed=5)
    as_fsc = discounted_returns(FSCPolicy(fsc, torch.zeros(300, dtype=torch.long)).act, grid, 0.9, 5)
    scripted = discounted_returns(Scripted(False).act, plain, 0.9, 5, continuous=True)
    assert torch.equal(as_fsc, scripted)
    values = controls(2000, 3)
    assert values["blind cycle"][0] > values["uniform"][0] + 10 * values["blind cycle"][1]
