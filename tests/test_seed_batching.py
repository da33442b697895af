"""Seed-batched Dec-HDRQN (``seeds`` > 1, ``algo.vary``): every session computes exactly its own run."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
import yaml
from conftest import run_cli, run_killed_in_checkpoint, smoke_config

from algorithms.recurrent.cert import CERTBuffer
from algorithms.recurrent.per_run import PerRunAdam
from dectl import checkpoint
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from runtime.config import compose, validate
from runtime.run import run_experiment

ENV = {"name": "mast", "grid": 3}
SMALL = {"num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2, "updates_per_frame": 0.5}


def rows(path):
    return [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items() if k != "wall_time_s"}
            for r in read_metrics(path)]


def params(run_dir):
    """The online parameters [rows, P] of a run's last checkpoint."""
    state = checkpoint.load(run_dir / "checkpoints" / "last.pt")["procedure"]["algo"]["loss"]
    return next(v for k, v in state.items() if "flat" in k and "target" not in k)


def config(seed=0, seeds=1, frames=600, eval_every=200, eval_episodes=8, **algo):
    cfg = smoke_config(ENV, {"name": "dec_hdrqn", **SMALL, **algo}, frames=frames, eval_every=eval_every,
                       eval_episodes=eval_episodes)
    return {**cfg, "seed": seed, "seeds": seeds}


@pytest.mark.slow
def test_a_batched_session_reproduces_its_own_run_exactly(tmp_path):
    """Seeds 1, 2, 3 in one process: each session's metrics (returns, losses, update counts) and final network
    equal the unbatched run with that seed bit for bit, although the sessions warm up at different frames."""
    run_experiment(validate(config(seed=1, seeds=3)), tmp_path / "batched")
    batched = params(tmp_path / "batched")
    n = batched.shape[0] // 3
    updates = []
    for k, seed in enumerate((1, 2, 3)):
        single = tmp_path / f"seed{seed}"
        run_experiment(validate(config(seed=seed)), single)
        mine = rows(tmp_path / "batched" / f"seed={seed}" / "metrics.csv")
        assert mine == rows(single / "metrics.csv")
        assert torch.equal(batched[k * n : (k + 1) * n], params(single))
        updates.append(mine[-1]["updates"])
    assert len(set(updates)) > 1, "the sessions made different numbers of updates (per-session warm-up and credit)"


@pytest.mark.slow
def test_a_session_whose_evaluation_ends_first_still_equals_its_run(tmp_path):
    """One evaluation episode per session and frequent evaluations: sessions whose episode ends early stop drawing
    greedy tie-breaks, as their single runs stop evaluating, while another session's episode runs on."""
    kw = {"frames": 600, "eval_every": 100, "eval_episodes": 1}
    run_experiment(validate(config(seeds=3, **kw)), tmp_path / "batched")
    lengths = set()
    for seed in range(3):
        run_experiment(validate(config(seed=seed, **kw)), tmp_path / f"seed{seed}")
        mine = rows(tmp_path / "batched" / f"seed={seed}" / "metrics.csv")
        assert mine == rows(tmp_path / f"seed{seed}" / "metrics.csv"), seed
        lengths |= {r["eval_length"] for r in mine}
    assert len(lengths) > 1, "evaluation episodes of different lengths"


@pytest.mark.slow
def test_sessions_with_different_beta_and_sampling_equal_their_separate_runs(tmp_path):
    run_experiment(validate(config(vary={"beta": [0.2, 1.0], "concurrent": [True, False]})), tmp_path / "batched")
    finals = set()
    for beta in (0.2, 1.0):
        for concurrent in (True, False):
            single = tmp_path / f"{beta}-{concurrent}"
            run_experiment(validate(config(beta=beta, concurrent=concurrent)), single)
            label = f"beta={beta},concurrent={concurrent},seed=0"
            mine = rows(tmp_path / "batched" / label / "metrics.csv")
            assert mine == rows(single / "metrics.csv"), label
            assert mine[-1]["beta"] == beta
            finals.add(mine[-1]["loss"])
    assert len(finals) == 4, "the four arms learn differently"


@pytest.mark.slow
def test_resume_of_a_batched_run_reproduces_the_uninterrupted_rows(tmp_path, monkeypatch):
    exp = validate(config(seeds=2, frames=800))
    run_killed_in_checkpoint(exp, tmp_path / "killed", monkeypatch, which=2)
    assert not (tmp_path / "killed" / "seed=0" / "summary.json").exists()
    run_experiment(validate(config(seeds=2, frames=800)), tmp_path / "killed", resume=True)
    run_experiment(validate(config(seeds=2, frames=800)), tmp_path / "full")
    for label in ("seed=0", "seed=1"):
        a, b = rows(tmp_path / "killed" / label / "metrics.csv"), rows(tmp_path / "full" / label / "metrics.csv")
        assert [r["frames"] for r in a] == [0, 200, 400, 600, 800], "no duplicated rows"
        assert a == b, label
    assert torch.equal(params(tmp_path / "killed"), params(tmp_path / "full"))


def test_an_environment_block_draws_what_its_own_batch_draws():
    """A MAST batch of 3 seeds' blocks: block k steps (auto-resets included) exactly as an 8-episode env seeded
    with seed k, given the same actions."""
    seeds = (3, 5, 7)
    batched = make_env(ENV, num_envs=24, seed=list(seeds))
    singles = [make_env(ENV, num_envs=8, seed=s) for s in seeds]
    tds = [e.reset() for e in singles]
    td = batched.reset()
    gen = torch.Generator().manual_seed(0)
    done_seen = 0
    for _ in range(80):
        actions = [torch.randint(0, 5, (8, 2), generator=gen) for _ in seeds]
        td.set(("agents", "action"), torch.cat(actions))
        out, td = batched.step_and_maybe_reset(td)
        for k, (env, a) in enumerate(zip(singles, actions, strict=True)):
            tds[k].set(("agents", "action"), a)
            own, tds[k] = env.step_and_maybe_reset(tds[k])
            block = slice(8 * k, 8 * k + 8)
            assert torch.equal(out["next", "agents", "observation"][block], own["next", "agents", "observation"])
            assert torch.equal(td["agents", "observation"][block], tds[k]["agents", "observation"])
            assert torch.equal(out["next", "done"][block], own["next", "done"])
        done_seen += int(out["next", "done"].sum())
    assert done_seen > 5, "auto-resets happened"


def test_cert_sessions_keep_their_own_slots_and_draws():
    """Two sessions with different episode lengths in one buffer: each session's slots, lengths and samples are
    those of a buffer of its own (same seed); an inactive session's samplers do not move."""
    lengths = [torch.tensor([3, 5]), torch.tensor([4, 2])]
    both = CERTBuffer(12, 6, 2, 1, streams=2, seed=[4, 9], concurrent=[True, False])
    own = [CERTBuffer(12, 6, 2, 1, streams=2, seed=s, concurrent=c) for s, c in ((4, True), (9, False))]
    step = [torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long)]
    for t in range(40):
        obs, done = [], []
        for k in range(2):
            d = step[k] + 1 >= lengths[k]
            obs.append((t * 10 + k + step[k]).float().view(2, 1, 1).expand(2, 2, 1))
            done.append(d)
            own[k].add(obs[k], torch.zeros(2, 2, dtype=torch.long), torch.ones(2, 2), obs[k] + 1,
                       d.unsqueeze(-1).expand(2, 2), d)
            step[k] = torch.where(d, 0, step[k] + 1)
        o, d = torch.cat(obs), torch.cat(done)
        both.add(o, torch.zeros(4, 2, dtype=torch.long), torch.ones(4, 2), o + 1, d.unsqueeze(-1).expand(4, 2), d)
    for k in range(2):
        assert torch.equal(both.length[:, k], own[k].length[:, 0])
        assert torch.equal(both.complete[:, k], own[k].complete[:, 0])
    both.sample(8, 3, active=[False, True])  # session 0 does not learn this time
    own[1].sample(8, 3)
    s, mine = both.sample(8, 3), [b.sample(8, 3) for b in own]
    for k in range(2):
        cols = slice(2 * k, 2 * k + 2)
        for key in ("obs", "action", "mask", "episode", "start"):
            assert torch.equal(s[key][..., cols, :] if key == "obs" else s[key][..., cols], mine[k][key]), key


def test_session_adam_leaves_an_inactive_session_untouched():
    p = torch.nn.Parameter(torch.randn(4, 6))
    opt = PerRunAdam(p, 2, [1e-2, 1e-2])
    before = p.detach().clone()
    p.grad = torch.randn(4, 6)
    opt.step(torch.tensor([True, False]))
    assert not torch.equal(p[:2], before[:2]) and torch.equal(p[2:], before[2:])
    assert torch.equal(opt.m[2:], torch.zeros(2, 6)) and opt.steps.tolist() == [1, 0]
    reference = torch.nn.Parameter(before[:2].clone())
    torch_adam = torch.optim.Adam([reference], lr=1e-2)
    reference.grad = p.grad[:2].clone()
    torch_adam.step()
    assert torch.allclose(p[:2], reference, atol=1e-7), "the equations of torch.optim.Adam"


@pytest.mark.slow
def test_a_batched_sweep_reports_and_replays_its_sessions_as_runs(tmp_path):
    """A multirun of seed-batched jobs: report.py groups the sessions by what their single runs would override
    (the arm, not the job), and evaluate.py replays every session into its own directory."""
    proc = run_cli("run.py", "-m", "algo=dec_hdrqn", "env=mast", "env.grid=3", "seeds=2", "algo.num_envs=4",
                   "algo.batch_size=8", "algo.buffer_episodes=16", "algo.warmup_episodes=2",
                   "algo.vary={beta:[0.3,1.0]}", "budget=smoke", "budget.frames=200", "budget.eval_every=100",
                   "budget.eval_episodes=8", "seed=0,5", f"hydra.sweep.dir={tmp_path / 'sweep'}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    job = tmp_path / "sweep" / "1"
    assert sorted(p.name for p in job.iterdir() if p.name.startswith("beta")) == [
        "beta=0.3,seed=5", "beta=0.3,seed=6", "beta=1.0,seed=5", "beta=1.0,seed=6"]
    report = run_cli("report.py", str(tmp_path / "sweep"), cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    table = [line for line in report.stdout.splitlines() if line.startswith("| algo.beta=")][:2]  # the results table
    assert [line.split(" | ")[:2] for line in table] == [["| algo.beta=0.3", "4"], ["| algo.beta=1.0", "4"]]
    replay = run_cli("evaluate.py", str(job), "--episodes", "16", cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    assert all((job / label / "final_eval.json").is_file() for label in ("beta=0.3,seed=5", "beta=1.0,seed=6"))
    # a session's overrides are those of the single run it equals
    session = job / "beta=0.3,seed=6"
    overrides = yaml.safe_load((session / ".hydra" / "overrides.yaml").read_text())
    assert "seed=6" in overrides and "algo.beta=0.3" in overrides
    single = validate(compose(overrides))
    assert (single.top.seed, single.top.seeds, single.algo.beta, single.algo.vary) == (6, 1, 0.3, None)
    saved = yaml.safe_load((session / ".hydra" / "config.yaml").read_text())
    assert saved["algo"] == dataclasses.asdict(single.algo) and saved["seed"] == 6 and saved["seeds"] == 1


@pytest.mark.parametrize("overrides, message", [
    (["algo=dec_hdrqn", "env=mast", "seeds=0"], "seeds must be ≥ 1"),
    (["algo=iql", "env=mast", "seeds=3"], "algo=iql cannot train several seeds in one process"),
    (["algo=dec_hdrqn", "env=quadrotor", "seeds=2"], "env=quadrotor cannot hold several runs' episodes"),
    (["algo=dec_hdrqn", "env=mast", "algo.vary={batch_size:[8,16]}"], "runs that differ in batch_size must be "
                                                                       "separate jobs"),
    (["algo=dec_hdrqn", "env=mast", "algo.vary={beta:[0.5,2.0]}"], r"algo.vary.beta: algo.beta must be > 0.0"),
    (["algo=dec_hdrqn", "env=mast", "algo.vary={concurrent:[0.5]}"], "not of type bool"),
    (["algo=dec_hdrqn", "env=mast", "algo.vary={beta:[]}"], "non-empty list"),
    (["algo=dec_hdrqn", "env=mast", "algo.share_params=true", "seeds=2"], "cannot be seed-batched"),
])
def test_bad_seed_batching_is_refused_in_one_sentence(overrides, message):
    with pytest.raises(ConfigError, match=message):
        validate(compose(overrides))
