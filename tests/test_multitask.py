"""env=multitask: a task family drawn per episode, hidden from the agents, evaluated per task."""

from __future__ import annotations

import pytest
import torch
from conftest import smoke_config
from pettingzoo.test import parallel_api_test

from dectl.schema import ConfigError
from envs import GROUP, make_env, pettingzoo_env
from envs.evaluation import evaluate
from runtime.config import validate

WALLS_TORUS = [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 3, "wrap": True}]


def family(tasks, num_envs=64, seed=0, **options):
    return make_env({"name": "multitask", "tasks": tasks, **options}, num_envs=num_envs, seed=seed)


def random_policy(gen):
    def act(td):
        td.set((GROUP, "action"), torch.randint(0, 5, td.get((GROUP, "observation")).shape[:2], generator=gen))
        return td
    return act


def test_episodes_draw_their_tasks_at_the_configured_proportions():
    env = family([{"name": "mast", "grid": 3}, {"name": "mast", "grid": 5}], num_envs=256, proportions=[3, 1])
    act, counts = random_policy(torch.Generator().manual_seed(0)), torch.zeros(2)
    td = env.reset()
    counts += torch.bincount(env.task, minlength=2)
    mixed = 0
    for _ in range(300):
        _, td = env.step_and_maybe_reset(act(td))
        started = td.get("is_init").view(-1)
        counts += torch.bincount(env.task[started], minlength=2)
        mixed += int(len(set(env.task.tolist())) == 2)
    share = counts[0] / counts.sum()
    assert counts.sum() > 2000 and abs(float(share) - 0.75) < 0.03
    assert mixed == 300, "every batch holds episodes of both tasks"


def test_the_task_never_reaches_the_agents():
    """A slot's observation is its own task's, computed from that task's state alone (no task id appended), the
    step carries exactly a single-task domain's keys, and the observation index names no task."""
    tasks = [{"name": "mast", "grid": 3, "flicker": 0.0}, {"name": "mast", "grid": 5, "flicker": 0.0}]
    env, single = family(tasks), make_env(tasks[0], num_envs=64)
    act = random_policy(torch.Generator().manual_seed(1))
    td = env.reset()
    assert set(td.keys(True, True)) == set(single.reset().keys(True, True))
    for _ in range(20):
        _, td = env.step_and_maybe_reset(act(td))
        obs = td.get((GROUP, "observation"))
        assert obs.shape[-1] == single.info.obs_dim == env.info.obs_dim
        for k, (sub, grid) in enumerate(zip(env._tasks, (3, 5), strict=True)):
            mine = env.task == k
            own = sub.xy[sub.agents[mine]].float() / (grid - 1)
            target = sub.xy[sub.targets[mine]].float().expand(-1, 2, -1) / (grid - 1)
            assert torch.equal(obs[mine], torch.cat([own, target], -1))
        assert not td.get((GROUP, "observation_index")).any()
    assert env.info.obs_cardinality is None, "tabular learners, which would index observations, are refused"


def test_each_evaluation_plays_every_task_equally_and_reports_each():
    env = family(WALLS_TORUS, num_envs=10)
    stats = evaluate(random_policy(torch.Generator().manual_seed(2)), env, 0.95, seed=3)
    assert torch.bincount(stats.task, minlength=2).tolist() == [5, 5]
    means = stats.means()
    walls = stats.task == 0
    assert means["eval_return[wrap=False]"] == pytest.approx(float(stats.ret[walls].mean()))
    assert means["eval_success[wrap=True]"] == pytest.approx(float(stats.success[~walls].float().mean()))
    assert {"eval_discounted_return[wrap=False]", "eval_return[wrap=True]"} <= set(env.eval_metric_keys)


def test_a_task_follows_its_own_dynamics_and_horizon():
    """Torus slots wrap around and walls slots do not; each task truncates at its own horizon."""
    tasks = [{"name": "mast", "grid": 3, "agent_noise": 0.0, "horizon": 5},
             {"name": "mast", "grid": 3, "agent_noise": 0.0, "wrap": True, "horizon": 9}]
    env = family(tasks, num_envs=8)
    env.stratify()
    td = env.reset()
    for sub in env._tasks:
        sub.agents.zero_()  # every agent in cell (0, 0)
        sub.targets.fill_(4)  # the target in the centre
    west = torch.full((8, 2), 2)
    td.set((GROUP, "action"), west)
    out, _ = env.step_and_maybe_reset(td)
    walls, torus = env._tasks
    assert (walls.xy[walls.agents[:4]][..., 0] == 0).all() and (torus.xy[torus.agents[4:]][..., 0] == 2).all()
    env.stratify()
    td, lengths = env.reset(), torch.zeros(8, dtype=torch.long)
    for sub in env._tasks:  # the agents apart and staying: no capture, every episode runs to its horizon
        sub.agents[:, 0], sub.agents[:, 1] = 0, 8
    running = torch.ones(8, dtype=torch.bool)
    for _ in range(12):
        td.set((GROUP, "action"), torch.full((8, 2), 4))
        out, td = env.step_and_maybe_reset(td)
        lengths += running
        running &= ~out.get(("next", "done")).view(-1)
    assert lengths.tolist() == [5] * 4 + [9] * 4
    assert not out.get(("next", "terminated")).any()


def test_checkpointed_episodes_continue_exactly():
    env = family(WALLS_TORUS, num_envs=16)
    act = random_policy(torch.Generator().manual_seed(4))
    td = env.reset()
    for _ in range(7):
        _, td = env.step_and_maybe_reset(act(td))
    state = env.episode_state()
    actions = [torch.randint(0, 5, (16, 2), generator=torch.Generator().manual_seed(i)) for i in range(30)]

    def play():
        out_obs, carried = [], td.clone()
        for a in actions:
            carried.set((GROUP, "action"), a)
            _, carried = env.step_and_maybe_reset(carried)
            out_obs.append(carried.get((GROUP, "observation")).clone())
        return torch.stack(out_obs), env.task.clone()

    first = play()
    env.load_episode_state(state)
    second = play()
    assert torch.equal(first[0], second[0]) and torch.equal(first[1], second[1])


def test_the_family_is_a_pettingzoo_environment():
    parallel_api_test(pettingzoo_env("multitask", tasks=WALLS_TORUS), num_cycles=30)


@pytest.mark.parametrize("env, message", [
    ({"tasks": []}, "env.tasks is empty"),
    ({"tasks": [{"name": "pettingzoo"}]}, r"env.tasks\[0\] has name 'pettingzoo'; a task must be one of"),
    ({"tasks": [{"name": "mast", "grid": 3, "one_hot": True}, {"name": "mast", "grid": 4, "one_hot": True}]},
     r"env.tasks\[1\] has 32 observation dimensions and env.tasks\[0\] 18"),
    ({"tasks": [{"name": "mast"}, {"name": "mast", "n_agents": 3}]}, r"env.tasks\[1\] has 3 agents"),
    ({"tasks": [{"name": "mast"}, {"name": "hallway"}]}, r"env.tasks\[1\] has \(3, 3\) actions per agent"),
    ({"tasks": [{"name": "mast", "grid": 1}]}, r"env.tasks\[0\].grid must be ≥ 2"),
    ({"tasks": WALLS_TORUS, "proportions": [1.0]}, "env.proportions has 1 values for 2 tasks"),
    ({"tasks": WALLS_TORUS, "proportions": [1.0, -1.0]}, "env.proportions must be non-negative"),
])
def test_bad_families_are_refused_in_one_sentence(env, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config({"name": "multitask", **env}, {"name": "dec_hdrqn"}))


def test_a_seeds_block_of_a_family_steps_as_its_own_family():
    """A family batch of 2 seeds' blocks: block k steps (task draws, auto-resets) exactly as an 8-episode family
    seeded with seed k, given the same actions."""
    seeds, tasks = (3, 5), [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 4, "horizon": 7}]
    batched = family(tasks, num_envs=16, seed=list(seeds), proportions=[1, 2])
    singles = [family(tasks, num_envs=8, seed=s, proportions=[1, 2]) for s in seeds]
    tds, td = [e.reset() for e in singles], batched.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(40):
        actions = [torch.randint(0, 5, (8, 2), generator=gen) for _ in seeds]
        td.set((GROUP, "action"), torch.cat(actions))
        out, td = batched.step_and_maybe_reset(td)
        for k, (env, a) in enumerate(zip(singles, actions, strict=True)):
            tds[k].set((GROUP, "action"), a)
            own, tds[k] = env.step_and_maybe_reset(tds[k])
            block = slice(8 * k, 8 * k + 8)
            assert torch.equal(td[GROUP, "observation"][block], tds[k][GROUP, "observation"])
            assert torch.equal(out["next", "done"][block], own["next", "done"])
            assert torch.equal(batched.task[block], env.task)
