"""algo=distill: the distillation losses, teacher stores, students that imitate, transfer across tasks, resume."""

from __future__ import annotations

import dataclasses
import math
import sys

import pytest
import torch
import yaml
from conftest import ROOT, run_killed_in_checkpoint, smoke_config

from algorithms.distillation import Distill, distillation_loss
from algorithms.distillation.loss import step_losses
from algorithms.recurrent.teacher_store import STORE, load_store
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from runtime.config import validate
from runtime.run import run_experiment

WALLS, TORUS = {"name": "mast", "grid": 3}, {"name": "mast", "grid": 3, "wrap": True}
FAMILY = {"name": "multitask", "tasks": [WALLS, TORUS]}
SPECIALIST = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
              "updates_per_frame": 0.05}


def distill_config(tmp_path=None, frames=400, specialist=SPECIALIST, seeds=1, **algo):
    cfg = smoke_config(FAMILY, {"name": "distill", "store_episodes": 8, "specialist": specialist, **algo},
                       frames=frames, eval_every=frames // 2, checkpoint_every=frames // 4)
    return {**cfg, "seeds": seeds}


def test_the_kl_loss_and_its_gradient_match_a_hand_computation():
    q_teacher = torch.tensor([[1.0, 2.0, 0.5], [0.0, -1.0, 3.0]])
    q_student = torch.tensor([[0.2, 0.1, -0.3], [1.0, 0.0, 0.5]], requires_grad=True)
    T = 0.5
    loss = step_losses(q_student, q_teacher, "kl", T)
    for row in range(2):  # Σ_a p_T(a) log(p_T(a) / p_S(a)), p_T = softmax(q_T / T), p_S = softmax(q_S)
        p = [math.exp(v / T) for v in q_teacher[row].tolist()]
        p = [v / sum(p) for v in p]
        s = [math.exp(v) for v in q_student[row].tolist()]
        s = [v / sum(s) for v in s]
        assert float(loss[row].detach()) == pytest.approx(sum(a * math.log(a / b) for a, b in zip(p, s, strict=True)),
                                                 rel=1e-5)
    loss.sum().backward()
    expected = q_student.detach().softmax(-1) - (q_teacher / T).softmax(-1)  # ∂KL/∂(student logits)
    assert torch.allclose(q_student.grad, expected, atol=1e-6)
    sharp = step_losses(q_student.detach(), q_teacher, "kl", 1e-4)  # T → 0: the NLL of the teacher's argmax
    assert torch.allclose(sharp, step_losses(q_student.detach(), q_teacher, "nll", 1.0), atol=1e-4)
    nll = -q_student.detach().log_softmax(-1)[[0, 1], [1, 2]]
    assert torch.allclose(step_losses(q_student.detach(), q_teacher, "nll", 1.0), nll)
    mse = ((q_teacher - q_student.detach()) ** 2).mean(-1)
    assert torch.allclose(step_losses(q_student.detach(), q_teacher, "mse", 1.0), mse)


def test_the_loss_is_a_mean_over_each_rows_valid_steps_and_actions():
    q_s, q_t = torch.randn(3, 2, 4, 5), torch.randn(3, 2, 4, 5)
    mask = torch.rand(3, 2, 4).round()
    mask[0, 0] = 1.0
    rows = distillation_loss(q_s, q_t, mask, "kl", 0.1)
    per_step = step_losses(q_s, q_t, "kl", 0.1)
    for r in range(4):
        assert float(rows[r]) == pytest.approx(float((per_step[..., r] * mask[..., r]).sum() / mask[..., r].sum()))
    valid = torch.tensor([True, True, True, False, False])  # an agent with three actions
    masked = step_losses(q_s, q_t, "kl", 0.1, valid)
    assert torch.allclose(masked, step_losses(q_s[..., :3], q_t[..., :3], "kl", 0.1), atol=1e-6)


def write_store(run_dir, store, seed=0):
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"seed": seed, "seeds": 1, "env": store["env"]}))
    torch.save(store, run_dir / STORE)


@pytest.mark.slow
def test_a_student_reproduces_a_fixed_teachers_greedy_actions(tmp_path):
    """A known teacher (greedy action = (3x + y) mod 5 of the agent's own cell, x, y ∈ {0, 1, 2}) on random 3×3
    observations: after distillation the student's greedy action is the teacher's on every cell."""
    gen = torch.Generator().manual_seed(0)
    E, H = 256, 6
    cells = torch.randint(0, 9, (E, H, 2), generator=gen)
    target = torch.randint(0, 9, (E, H, 2), generator=gen)
    xy = torch.stack([cells // 3, cells % 3], -1).float() / 2
    obs = torch.cat([xy, torch.stack([target // 3, target % 3], -1).float() / 2], -1)
    best = (3 * (cells // 3) + cells % 3) % 5
    q = torch.nn.functional.one_hot(best, 5).float() + 0.01 * torch.randn(E, H, 2, 5, generator=gen)
    env = dataclasses.asdict(validate(smoke_config(WALLS, {"name": "random"})).env)
    write_store(tmp_path / "teacher", {"obs": obs, "q": q, "length": torch.full((E,), H), "env": env,
                                       "n_agents": 2, "n_actions": [5, 5], "obs_dim": 4})
    exp = validate(smoke_config({"name": "multitask", "tasks": [WALLS]},
                                {"name": "distill", "specialists": [str(tmp_path / "teacher")], "lr": 3e-3}))
    student = Distill(exp.algo, exp.info, "cpu", 0)
    for _ in range(800):
        student.update()
    own, other = torch.meshgrid(torch.arange(9), torch.arange(9), indexing="ij")  # every (own, target) cell pair
    own, other = own.reshape(-1), other.reshape(-1)
    probe = torch.stack([own // 3, own % 3, other // 3, other % 3], -1).float() / 2
    greedy = student.core.net(probe.view(81, 1, 1, 4).expand(81, 1, 2, 4))[0][:, 0].argmax(-1)  # [81 pairs, 2 agents]
    wanted = ((3 * (own // 3) + own % 3) % 5).unsqueeze(-1).expand(81, 2)
    assert torch.equal(greedy, wanted)


def test_a_teacher_store_holds_the_specialists_q_values_of_its_observation_histories(tmp_path):
    """Replaying the specialist's network on a stored episode from the zero state gives the stored Q-vectors."""
    cfg = smoke_config(WALLS, {**SPECIALIST, "teacher_store_episodes": 6, "store_epsilon": 0.5})
    exp = validate(cfg)
    run_experiment(exp, tmp_path)
    store = load_store(tmp_path / STORE)
    assert store["obs"].shape == (6, 50, 2, 4) and store["q"].shape == (6, 50, 2, 5)
    from algorithms.recurrent.dec_hdrqn import DecHDRQN
    from dectl import checkpoint

    learner = DecHDRQN(exp.algo, exp.info, "cpu", 0)
    learner.load_state_dict(checkpoint.load(tmp_path / "checkpoints" / "last.pt")["procedure"]["algo"])
    for e in range(6):
        T = int(store["length"][e])
        assert 1 <= T <= 50 and not store["obs"][e, T:].any()
        q, _ = learner.core.net(store["obs"][e : e + 1, :T])
        assert torch.allclose(q[0], store["q"][e, :T], atol=1e-5)


@pytest.fixture(scope="module")
def transfer_run(tmp_path_factory):
    """Specialists for 3×3 MAST with walls and on a torus (6,000 frames each), distilled into one student (3,000
    updates)."""
    root = tmp_path_factory.mktemp("transfer")
    specialist = {"name": "dec_hdrqn", "epsilon_frames": 4000}
    cfg = smoke_config(FAMILY, {"name": "distill", "specialist": specialist, "specialist_frames": 6000,
                                "store_episodes": 300, "updates_per_frame": 1.0},
                       frames=3000, eval_every=1000, eval_episodes=400, checkpoint_every=3000)
    run_experiment(validate(cfg), root)
    return root


@pytest.mark.slow
def test_a_distilled_student_transfers_what_each_specialist_knows(transfer_run):
    """On the task where the other task's specialist fails, the student beats that specialist, and its own
    untrained start (a control: 3×3 capture is easy by chance)."""
    sys.path.insert(0, str(ROOT / "experiments"))
    from evaluate import load_policy

    from envs.evaluation import evaluate

    rows = read_metrics(transfer_run / "metrics.csv")
    cross = {}
    for own, other in (("wrap=False", TORUS), ("wrap=True", WALLS)):
        exp, _, algo = load_policy(transfer_run / "specialists" / own)
        env = make_env(other, num_envs=400, seed=11)
        cross[own] = float(evaluate(lambda td, a=algo: a.act(td, explore=False), env, 0.95, 11).discounted_return
                           .mean())
    worse = min(cross, key=cross.get)  # the specialist that transfers worse, and the task it was played on
    task = "wrap=True" if worse == "wrap=False" else "wrap=False"
    key = f"eval_discounted_return[{task}]"
    final = rows[-1][key]
    assert final > cross[worse] + 0.1, (final, cross)
    assert final > rows[0][key] + 0.05, "better than the student before distillation"
    assert rows[-1]["agreement"] > 0.5 and rows[-1]["loss"] < rows[1]["loss"]


@pytest.mark.parametrize("algo, message", [
    ({"temperature": 0.0}, "algo.temperature must be > 0.0"),
    ({"loss": "l1"}, "algo.loss must be one of kl, nll, mse"),
    ({"specialists": ["a"]}, "algo.specialists lists 1 directory for the 2 tasks"),
    ({"specialist": {"name": "iql"}}, "algo.specialist.name must be dec_hdrqn or dec_drqn"),
    ({"specialist": {"name": "dec_hdrqn", "beta": 2.0}}, r"algo.specialist \(the specialist of env.tasks\[0\]\): "
                                                         "algo.beta must be > 0.0 and ≤ 1.0"),
])
def test_bad_distillation_options_are_refused_in_one_sentence(algo, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config(FAMILY, {"name": "distill", **algo}))


def test_distillation_needs_a_task_family():
    with pytest.raises(ConfigError, match="algo=distill distils a family of tasks: use env=multitask"):
        validate(smoke_config(WALLS, {"name": "distill"}))


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """A finished ``distill_config()`` job: its specialists, stores and rows, read by several tests, never written."""
    root = tmp_path_factory.mktemp("distill_job")
    run_experiment(validate(distill_config()), root)
    return root


@pytest.fixture(scope="module")
def job_of_two_seeds(tmp_path_factory):
    """The same with ``seeds=2``: two seed-batched students and a specialist run per seed."""
    root = tmp_path_factory.mktemp("distill_job_of_two_seeds")
    run_experiment(validate(distill_config(seeds=2)), root)
    return root


def test_specialists_that_do_not_match_the_family_are_refused(job, tmp_path):
    walls, torus = (str(job / "specialists" / t) for t in ("wrap=False", "wrap=True"))
    ok = validate(distill_config(specialists=[walls, torus]))
    assert ok.algo.specialists == [walls, torus]
    with pytest.raises(ConfigError, match=r"algo.specialists\[0\] .* was trained on another task than "
                                          r"env.tasks\[0\] \(wrap=False\): wrap True \(the task's: False\); list"):
        validate(distill_config(specialists=[torus, walls]))
    with pytest.raises(ConfigError, match=r"algo.specialists\[0\]: .* holds runs of seeds \[0\], none of seed 3"):
        validate({**distill_config(specialists=[walls, torus]), "seed": 3})
    three = {**FAMILY, "tasks": [{**t, "n_agents": 3} for t in FAMILY["tasks"]]}
    with pytest.raises(ConfigError, match="n_agents 2 \\(the task's: 3\\)"):
        validate({**distill_config(specialists=[walls, torus]), "env": three})
    with pytest.raises(ConfigError, match="is not a directory"):
        validate(distill_config(specialists=[walls, str(tmp_path / "nowhere")]))


def test_given_specialists_are_distilled_without_training_new_ones(job, tmp_path):
    dirs = [str(job / "specialists" / t) for t in ("wrap=False", "wrap=True")]
    run_experiment(validate(distill_config(specialists=dirs)), tmp_path / "second")
    assert not (tmp_path / "second" / "specialists").exists()
    assert read_metrics(tmp_path / "second" / "metrics.csv")[-1]["updates"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("which", [3, 4, 7], ids=["inside a specialist", "between specialists", "while distilling"])
def test_a_killed_distillation_resumes_to_the_uninterrupted_rows(which, job, tmp_path, monkeypatch):
    """Checkpoint saves: 1 the job's mark of the specialists' phase, 2-3 the first specialist's (3 its last, before
    its store), 4-5 the second's, 6-9 the distillation's. Killed at 3, the first specialist continues from its
    checkpoint; at 4, the finished first is kept and the second starts anew; at 7, the distillation continues from
    its checkpoint (network, Adam, generators of acting and of trace sampling)."""
    cfg = distill_config()  # the shared job's: it is the uninterrupted run
    run_killed_in_checkpoint(validate(cfg), tmp_path / "killed", monkeypatch, which=which)
    monkeypatch.undo()
    first = tmp_path / "killed" / "specialists" / "wrap=False" / STORE
    written = first.stat().st_mtime_ns if first.is_file() else None
    from runtime.training import TrainingLoop

    restored, load = [], TrainingLoop._load
    monkeypatch.setattr(TrainingLoop, "_load", lambda self, state: (restored.append(self.exp.algo.name),
                                                                   load(self, state))[1])
    run_experiment(validate(cfg), tmp_path / "killed", resume=True)
    monkeypatch.undo()
    assert restored == {3: ["dec_hdrqn"], 4: [], 7: ["distill"]}[which], "continued from its checkpoint"
    if which != 3:  # the finished first specialist is kept, not trained again
        assert first.stat().st_mtime_ns == written

    def table(path):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(path)]

    killed, whole = table(tmp_path / "killed" / "metrics.csv"), table(job / "metrics.csv")
    assert len(killed) == len(whole)
    for a, b in zip(killed, whole, strict=True):
        assert {k: (a[k], b[k]) for k in a if a[k] != b[k] and not (math.isnan(a[k]) and math.isnan(b[k]))} == {}
    for task in ("wrap=False", "wrap=True"):
        a, b = (load_store(d / "specialists" / task / STORE) for d in (job, tmp_path / "killed"))
        assert torch.equal(a["q"], b["q"])


@pytest.mark.slow
def test_seed_batched_students_equal_their_own_runs(job_of_two_seeds, tmp_path):
    for seed in (0, 1):
        single = tmp_path / f"seed{seed}"
        run_experiment(validate({**distill_config(), "seed": seed}), single)
        mine = read_metrics(job_of_two_seeds / f"seed={seed}" / "metrics.csv")
        theirs = read_metrics(single / "metrics.csv")
        for a, b in zip(mine, theirs, strict=True):
            for key in a:
                if key != "wall_time_s" and not (math.isnan(a[key]) and math.isnan(b[key])):
                    assert a[key] == pytest.approx(b[key], rel=1e-5, abs=1e-7), key


@pytest.mark.slow
def test_each_sessions_gradient_is_clipped_to_its_own_norm(job_of_two_seeds):
    dirs = [str(job_of_two_seeds / "specialists" / t) for t in ("wrap=False", "wrap=True")]
    exp = validate(distill_config(specialists=dirs, grad_clip=1e-3, seeds=2))
    student = Distill(exp.algo, exp.info, "cpu", 0, runs=Distill.runs_of(exp.algo, 0, 2))
    student.update()
    grad, n = student.core.net.flat.grad, exp.info.n_agents
    norms = [float(torch.linalg.vector_norm(grad[k * n : (k + 1) * n])) for k in range(2)]
    assert norms == pytest.approx([1e-3, 1e-3], rel=1e-3), "each session's rows clipped to the norm on their own"


@pytest.mark.slow
def test_a_store_is_played_at_its_exploration_rate(transfer_run):
    """The same specialist's store at ε = 0 plays its greedy policy, at ε = 1 a random one."""
    sys.path.insert(0, str(ROOT / "experiments"))
    from evaluate import load_policy

    from algorithms.recurrent.teacher_store import record_stores

    exp, _, algo = load_policy(transfer_run / "specialists" / "wrap=True")
    greedy, random = (record_stores(algo.core, exp.env, 300, eps, [5])[0] for eps in (0.0, 1.0))
    assert (greedy["epsilon"], random["epsilon"]) == (0.0, 1.0)
    assert greedy["success"] > random["success"] + 0.2
    assert greedy["length"].float().mean() < random["length"].float().mean()


def test_a_family_with_fewer_evaluation_episodes_than_tasks_is_refused():
    with pytest.raises(ConfigError, match=r"budget.eval_episodes \(1\) must be at least the number of tasks"):
        validate({**distill_config(), "budget": {**distill_config()["budget"], "eval_episodes": 1}})
