"""DecTL benchmarks: print tables (and ``--json PATH`` rows) of throughput and memory.

    python experiments/bench.py envs       # batched domains at B in {1, 64, 1024, 16384} vs their PettingZoo views;
                                           # quadrotor physics (vehicle-steps/s) and decision epochs/s at W worlds
    python experiments/bench.py external   # env=pettingzoo (both adapters) vs the raw PettingZoo env
    python experiments/bench.py memory     # MAST state size at B=65536 and resident memory over 10^4 steps
    python experiments/bench.py train      # dec_hdrqn on mast_reference 4x4 and 6x6: speed and time to target
    python experiments/bench.py train --sweep   # the C1 preset's sweep: one run at a time vs seed-batched jobs
    python experiments/bench.py train --distill # distillation updates/s and traces/s, one session vs ten
    python experiments/bench.py advising   # a training step (act, step, learn) of every teaching baseline vs none
    python experiments/bench.py workers    # env=pettingzoo with its copies on 0, 1 and 2 Ray actors
    python experiments/bench.py launchers  # wall-clock of one small sweep with the basic, joblib and Ray launchers
    python experiments/bench.py fsc        # finite-state controllers: exact evaluations/s, Monte Carlo steps/s,
                                           # a G-DICE iteration on NAMO

An env-step is one joint step of one episode, measured through ``step_and_maybe_reset`` (the collectors' path,
auto-reset included) with pre-drawn random actions. Each figure is the median of ``--repeats`` timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402

from algorithms.distillation import Distill  # noqa: E402
from algorithms.fsc.controllers import ControllerSpace, FSCDistribution, FSCPolicy  # noqa: E402
from algorithms.fsc.evaluation import RolloutEvaluator, exact_value  # noqa: E402
from algorithms.recurrent.teacher_store import STORE  # noqa: E402
from algorithms.teaching.baselines import TEACHING_ALGORITHMS  # noqa: E402
from dectl.loading import load_object  # noqa: E402
from dectl.outputs import read_metrics, resident_mb  # noqa: E402
from envs import (  # noqa: E402
    env_config,
    env_info,  # noqa: E402
    env_names,
    make_env,
    pettingzoo_env,
)
from envs.base import GROUP  # noqa: E402
from envs.evaluation import discounted_returns  # noqa: E402
from envs.explicit import DecTigerConfig, RecyclingConfig  # noqa: E402
from envs.highway.parallel_env import HighwayParallelEnv  # noqa: E402
from envs.quadrotor.env import QuadrotorConfig  # noqa: E402
from runtime.config import compose, validate  # noqa: E402
from runtime.run import run_experiment  # noqa: E402

BATCHES = (1, 64, 1024, 16384)


def _timed(step, min_seconds: float, min_steps: int, repeats: int) -> float:
    """Median over ``repeats`` of calls/s of ``step()``."""
    for _ in range(3):
        step()
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while n < min_steps or time.perf_counter() - start < min_seconds:
            step()
            n += 1
        rates.append(n / (time.perf_counter() - start))
    return statistics.median(rates)


def batched_rate(name: str, batch: int, device: str, repeats: int, seconds: float) -> float:
    env = make_env({"name": name}, num_envs=batch, device=device, seed=0)
    n_actions = torch.tensor(env.info.n_actions, device=device)
    pool = (torch.rand(64, batch, env.n_agents, device=device) * n_actions).long()
    state = {"td": env.reset(), "i": 0}

    def step():
        td = state["td"]
        td.set((GROUP, "action"), pool[state["i"] % 64])
        state["i"] += 1
        _, state["td"] = env.step_and_maybe_reset(td)
        if device != "cpu":
            torch.cuda.synchronize()

    return batch * _timed(step, seconds, 20, repeats)


def pettingzoo_rate(env, repeats: int, seconds: float) -> float:
    """Steps/s of the one-episode-at-a-time PettingZoo loop (reset included when an episode ends)."""
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(i)
    env.reset(seed=0)

    def step():
        if not env.agents:
            env.reset()
        env.step({a: env.action_space(a).sample() for a in env.agents})

    return _timed(step, seconds, 200, repeats)


def bench_envs(args) -> list[dict]:
    rows = []
    for name in (n for n in env_names(native=True) if n != "multitask"):
        if name == "quadrotor":  # physics: its own table, at its own batch sizes
            continue
        pz = pettingzoo_rate(pettingzoo_env(name), args.repeats, args.seconds)
        for batch in args.batches:
            rate = batched_rate(name, batch, args.device, args.repeats, args.seconds)
            rows.append({"env": name, "batch": batch, "steps_per_s": rate, "pettingzoo_steps_per_s": pz,
                         "ratio": rate / pz})
    print_table(rows, ["env", "batch", "steps_per_s", "pettingzoo_steps_per_s", "ratio"])
    print()
    rows += bench_quadrotor(args)
    print()
    return rows + bench_driving(args)


DRIVING_CASES = {"intersection": {"name": "intersection"}, "highway-fast": {"name": "highway"}}


def bench_driving(args) -> list[dict]:
    """highway-env with 2 cars: raw highway-env (its multi-agent config, tuple actions) vs the PettingZoo view and
    DecTL's batched domain in the same process (the adapter's overhead; target ≤ 10%), then a batch of 4 copies in
    this process and on 1 and 2 worker processes (target ≥ 1.7× with 2 workers), and 2 copies on 2 workers beside
    TorchRL's ParallelEnv over PettingZooWrapper (2 worker processes)."""
    rows, seconds = [], max(args.seconds, 3.0)
    timing = argparse.Namespace(seconds=seconds, repeats=args.repeats)
    for label, cfg in DRIVING_CASES.items():
        domain = env_config({**cfg, "num_workers": 0})
        view = HighwayParallelEnv(**domain.kwargs())
        raw, rng = view.env, np.random.default_rng(0)
        k = int(view.action_space("car_0").n)
        raw.reset(seed=0)

        def raw_step(raw=raw, k=k, rng=rng):
            _, _, term, trunc, _ = raw.step(tuple(int(a) for a in rng.integers(0, k, 2)))
            if term or trunc:
                raw.reset()

        base = _timed(raw_step, seconds, 20, args.repeats)
        rate = {"pettingzoo view": pettingzoo_rate(view, args.repeats, seconds)}
        view.close()
        for how, batch, workers in (("dectl in process", 1, 0), ("dectl in process", 4, 0), ("dectl 1 worker", 4, 1),
                                    ("dectl 2 workers", 4, 2), ("dectl 2 workers", 2, 2)):
            rate[f"{how} B={batch}"] = random_play_rate(make_env({**cfg, "num_workers": workers}, num_envs=batch,
                                                                 seed=0), timing)
        torchrl = make_env({"name": "pettingzoo", "factory": "envs.highway.parallel_env:HighwayParallelEnv",
                            "kwargs": domain.kwargs(), "adapter": "torchrl", "parallel": True, "probe_steps": 0,
                            "horizon": domain.horizon}, num_envs=2, seed=0)
        rate["torchrl ParallelEnv 2 workers B=2"] = random_play_rate(torchrl, timing)
        for how, value in rate.items():
            rows.append({"env": label, "how": how, "steps_per_s": value, "raw_steps_per_s": base,
                         "vs_raw": value / base})
        overhead = base / rate["dectl in process B=1"] - 1
        speedup = rate["dectl 2 workers B=4"] / rate["dectl 1 worker B=4"]
        print(f"{label}: adapter overhead vs raw {overhead:+.1%} (target ≤ 10%: {'met' if overhead <= 0.1 else 'not met'});"
              f" 2 vs 1 worker at B=4 {speedup:.2f}× (target ≥ 1.7×: {'met' if speedup >= 1.7 else 'not met'})")
    print_table(rows, ["env", "how", "steps_per_s", "raw_steps_per_s", "vs_raw"])
    return rows


def quadrotor_physics_rate(worlds: int, per_world: bool, repeats: int, seconds: float, control: bool = True) -> float:
    """Vehicle-steps/s of flight: ``worlds`` worlds of 2 vehicles in one scene, or (``per_world``) one MjData per
    world (with the MJCF's thrust motors) in a Python loop, each flying 1 s towards a waypoint two cells away through
    ``Worlds.fly`` (controller, crash, contact, reach and freeze checks at every physics step);
    ``control=False``: ``mj_step`` alone at a held hover thrust (the physics' own cost, in flight)."""
    cfg = QuadrotorConfig()
    scenes = ([cfg.worlds(1, actuation="motors") for _ in range(worlds)] if per_world else [cfg.worlds(worlds)])
    goals = []
    for scene in scenes:
        scene.place(np.arange(scene.W), np.zeros((scene.W, 2), dtype=int))
        goals.append(scene.waypoints(np.arange(scene.W), np.full((scene.W, 2), 8)))
    steps = int(round(1.0 / cfg.timestep))

    def fly():
        for scene, goal in zip(scenes, goals, strict=True):
            scene.place(np.arange(scene.W), np.zeros((scene.W, 2), dtype=int))
            assert scene.fly(goal, np.zeros((scene.W, 2), bool), 1.0).physics_steps == steps

    def step():
        for scene in scenes:
            mujoco.mj_step(scene.model, scene.data)

    if not control:  # hover thrust from one controller call, held: the vehicles stay in flight
        for scene in scenes:
            scene.place(np.arange(scene.W), np.zeros((scene.W, 2), dtype=int))
            scene.control(scene.qpos[:, :3].copy())
    if control:
        return 2 * worlds * steps * _timed(fly, seconds, 2, repeats)
    return 2 * worlds * _timed(step, seconds, 20, repeats)


def bench_quadrotor(args) -> list[dict]:
    """Quadrotor rows: vehicle-steps/s of flight (one scene of W worlds vs one MjData per world in a Python loop, and
    that loop's bare ``mj_step``) and decision epochs/s of the macro-action environment (random macro-actions,
    resets included)."""
    rows = []
    for worlds in args.quadrotor_worlds:
        scene = quadrotor_physics_rate(worlds, False, args.repeats, args.seconds)
        loop = quadrotor_physics_rate(worlds, True, args.repeats, args.seconds)
        raw = quadrotor_physics_rate(worlds, True, args.repeats, args.seconds, control=False)
        epochs = batched_rate("quadrotor", worlds, "cpu", 1, args.seconds)
        rows.append({"env": "quadrotor", "batch": worlds, "vehicle_steps_per_s": scene,
                     "per_world_mjdata_vehicle_steps_per_s": loop, "ratio": scene / loop,
                     "per_world_mj_step_only": raw, "decision_epochs_per_s": epochs})
    print_table(rows, ["env", "batch", "vehicle_steps_per_s", "per_world_mjdata_vehicle_steps_per_s", "ratio",
                       "per_world_mj_step_only", "decision_epochs_per_s"])
    return rows


EXTERNAL = {  # label -> (factory, kwargs)
    "mpe2 simple_spread": ("mpe2.simple_spread_v4:parallel_env", {"continuous_actions": False}),
    "dectl hallway view": ("envs:pettingzoo_env", {"name": "hallway"}),
    "dectl mast view": ("envs:pettingzoo_env", {"name": "mast"}),
}


def random_play_rate(env, args) -> float:
    """Env-steps/s of a batched env under uniformly random actions (auto-reset included); closes the env."""
    n_actions = torch.tensor(env.info.n_actions)
    state = {"td": env.reset()}

    def step():
        td = state["td"]
        td.set((GROUP, "action"), (torch.rand(td.batch_size[0], len(n_actions)) * n_actions).long())
        _, state["td"] = env.step_and_maybe_reset(td)

    rate = env.batch_size[0] * _timed(step, args.seconds, 50, args.repeats)
    env.close()
    return rate


def bench_external(args) -> list[dict]:
    """Raw PettingZoo loop vs the same env through env=pettingzoo (TorchRL's PettingZooWrapper)."""
    rows = []
    for label, (factory, kwargs) in EXTERNAL.items():
        try:
            raw_env = load_object(factory, "factory")(**kwargs)
        except Exception as err:  # noqa: BLE001 - an optional package missing: skip its row
            print(f"skipping {label}: {err}")
            continue
        raw = pettingzoo_rate(raw_env, args.repeats, args.seconds)
        for adapter, batch in (("dectl", 1), ("dectl", 8), ("torchrl", 1), ("torchrl", 8)):
            env = make_env({"name": "pettingzoo", "factory": factory, "kwargs": kwargs, "adapter": adapter},
                           num_envs=batch, seed=0)
            wrapped = random_play_rate(env, args)
            rows.append({"env": label, "adapter": adapter, "batch": batch, "raw_steps_per_s": raw,
                         "wrapped_steps_per_s": wrapped, "overhead": raw / wrapped})
    print_table(rows, ["env", "adapter", "batch", "raw_steps_per_s", "wrapped_steps_per_s", "overhead"])
    return rows


def slowed_view(ms: float = 5.0, **kwargs):
    """A DecTL domain's PettingZoo view that also burns ``ms`` of CPU per step: a stand-in for a slow simulator."""
    view = pettingzoo_env(**kwargs)
    step = view.step

    def busy_step(actions):
        end = time.perf_counter() + ms / 1000
        while time.perf_counter() < end:
            pass
        return step(actions)

    view.step = busy_step
    return view


def bench_workers(args) -> list[dict]:
    """env=pettingzoo env-steps/s with the copies in this process (workers=0) or on 1 and 2 Ray actors (a local Ray
    instance), at batch 16: what simulator workers buy on this machine once the Ray round trip is paid."""
    rows = []
    cases = {**EXTERNAL, "dectl mast view + 5 ms CPU per step": ("bench:slowed_view", {"ms": 5.0, "name": "mast"})}
    for label, (factory, kwargs) in cases.items():
        base = None
        for workers in (0, 1, 2):
            try:
                env = make_env({"name": "pettingzoo", "factory": factory, "kwargs": kwargs, "num_workers": workers},
                               num_envs=16, seed=0)
            except Exception as err:  # noqa: BLE001 - an optional package missing: skip its row
                print(f"skipping {label} with {workers} workers: {err}")
                break
            rate = random_play_rate(env, args)
            base = base or rate
            rows.append({"env": label, "batch": 16, "workers": workers, "steps_per_s": rate,
                         "speedup": rate / base})
    print_table(rows, ["env", "batch", "workers", "steps_per_s", "speedup"])
    return rows


def bench_memory(args) -> list[dict]:
    B = 65536
    env = make_env({"name": "mast"}, num_envs=B, device=args.device, seed=0)
    state_mb = sum(t.numel() * t.element_size() for t in env.state_tensors().values()) / 2**20
    td = env.reset()
    step_mb = sum(t.numel() * t.element_size() for t in td.values(True, True)) / 2**20
    pool = torch.randint(0, 5, (64, B, env.n_agents), device=args.device)
    rss = []
    for i in range(args.memory_steps):
        td.set((GROUP, "action"), pool[i % 64])
        _, td = env.step_and_maybe_reset(td)
        if i in (100, args.memory_steps - 1):
            rss.append(resident_mb())
    rows = [{"env": "mast", "batch": B, "state_mb": state_mb, "step_tensordict_mb": step_mb,
             "rss_after_100_mb": rss[0], f"rss_after_{args.memory_steps}_mb": rss[1],
             "rss_growth_mb": rss[1] - rss[0]}]
    print_table(rows, list(rows[0]))
    return rows


# The public Dec-HDRQN reference implementation on this machine class (one core, seed 0), SPEC-style return
ANCHOR = {4: {"frames_per_s": 160, "updates_per_s": 32, "seconds_to_target": 290, "plateau_return": 0.70},
          6: {"frames_per_s": 160, "updates_per_s": 32, "seconds_to_target": None, "plateau_return": 0.25}}
TARGETS = {4: 0.63, 6: 0.25}


def _sweep_job(algo: str, grid: int, seed: int, seeds: int, frames: int) -> tuple[float, dict]:
    """Wall-clock of one job of the C1 preset (``seeds`` sessions from ``seed``) and its job summary."""
    cfg = compose(["+experiment=c1_hysteresis", f"algo={algo}", f"env.grid={grid}", f"seed={seed}", f"seeds={seeds}",
                   f"budget.frames={frames}", "budget.checkpoint_every=1000000000", "budget.progress=false"])
    exp = validate(cfg)
    with tempfile.TemporaryDirectory() as run_dir:
        start = time.perf_counter()
        summary = run_experiment(exp, run_dir).summary
        wall = time.perf_counter() - start
        first = Path(run_dir) / "seed=0" / "metrics.csv" if seeds > 1 else Path(run_dir) / "metrics.csv"
        summary["updates"] = read_metrics(first)[-1]["updates"]
    summary["batch_size"] = exp.algo.batch_size
    return wall, summary


def session_bytes(algo: str, grid: int, seeds: int) -> float:
    """Memory of one session of a ``seeds``-session job: its CERT block, parameters, target, gradient, Adam."""
    exp = validate(compose(["+experiment=c1_hysteresis", f"algo={algo}", f"env.grid={grid}", f"seeds={seeds}"]))
    learner = exp.algorithm(exp.algo, exp.info, "cpu", 0, runs=exp.algorithm.runs_of(exp.algo, 0, seeds))
    return (learner.buffer.nbytes + 5 * learner.net.flat.numel() * 4) / seeds


def bench_sweep(args) -> list[dict]:
    """The C1 preset (grids × {dec_drqn, dec_hdrqn} × seeds) at ``--sweep-frames`` frames per run, one process at a
    time: each run alone (measured on ``--sweep-sample`` seeds per cell, scaled to all seeds) vs one seed-batched
    job per cell (measured)."""
    rows, total_single, total_batched = [], 0.0, 0.0
    n, frames = args.sweep_seeds, args.sweep_frames
    for grid in args.sweep_grids:
        for algo in ("dec_drqn", "dec_hdrqn"):
            singles = [_sweep_job(algo, grid, seed, 1, frames) for seed in range(args.sweep_sample)]
            single = statistics.mean(w for w, _ in singles)
            batched, summary = _sweep_job(algo, grid, 0, n, frames)
            total_single += single * n
            total_batched += batched
            rows.append({"algo": algo, "grid": grid, "runs": n, "frames": frames,
                         "one_at_a_time_s": single * n, "batched_s": batched, "speedup": single * n / batched,
                         "updates_per_s_alone": statistics.mean(s["updates"] / w for w, s in singles),
                         "updates_per_s_per_session": summary["updates"] / batched,
                         "updates_per_s_total": summary["updates"] / batched * n,
                         "traces_per_s_total": summary["updates"] / batched * n * summary["batch_size"],
                         "MB_per_session": session_bytes(algo, grid, n) / 2**20})
    paper = 1_000_000 / frames
    rows.append({"algo": "all", "grid": "+".join(map(str, args.sweep_grids)), "runs": n * 2 * len(args.sweep_grids),
                 "frames": frames, "one_at_a_time_s": total_single, "batched_s": total_batched,
                 "speedup": total_single / total_batched, "paper_budget_h_alone": total_single * paper / 3600,
                 "paper_budget_h_batched": total_batched * paper / 3600})
    keys = list(dict.fromkeys(k for r in rows for k in r))
    print_table([{k: r.get(k, "") for k in keys} for r in rows], keys)
    return rows


def synthetic_specialists(root: Path, tasks: list[dict], seeds: int, episodes: int) -> list[str]:
    """Specialist directories (one per task, a session per seed) holding random teacher stores of MAST's shape."""
    dirs = []
    for task in tasks:
        config = env_config(task)
        for seed in range(seeds):
            run = root / f"grid={task['grid']}" / f"seed={seed}"
            (run / ".hydra").mkdir(parents=True)
            env = {f: getattr(config, f) for f in config.__dataclass_fields__}
            (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"seed": seed, "seeds": 1, "env": env}))
            torch.save({"obs": torch.rand(episodes, config.horizon, 2, 4), "q": torch.randn(episodes, config.horizon,
                        2, 5), "length": torch.randint(5, config.horizon + 1, (episodes,)), "env": env,
                        "n_agents": 2, "n_actions": [5, 5], "obs_dim": 4}, run / STORE)
        dirs.append(str(root / f"grid={task['grid']}"))
    return dirs


def bench_distill(args) -> list[dict]:
    """Distillation updates of MAST-shaped students (4 tasks, random stores): updates/s and traces/s, one session
    and seed-batched."""
    tasks = [{"name": "mast", "grid": g} for g in (3, 4, 5, 6)]
    rows = []
    for sessions in args.distill_sessions:
        with tempfile.TemporaryDirectory() as root:
            dirs = synthetic_specialists(Path(root), tasks, sessions, episodes=200)
            exp = validate(compose(["algo=distill", "env=multitask", f"seeds={sessions}"]))
            config = dataclasses.replace(exp.algo, specialists=dirs)
            algo = Distill(config, exp.info, args.device, 0, runs=Distill.runs_of(config, 0, sessions))
            seconds = 1 / _timed(algo.update, args.seconds, 20, args.repeats)
        traces = exp.algo.batch_size
        rows.append({"sessions": sessions, "trace_length": exp.algo.trace_length, "batch_size": traces,
                     "ms_per_update": 1e3 * seconds, "updates_per_s": 1 / seconds,
                     "traces_per_s_per_session": traces / seconds, "traces_per_s_total": sessions * traces / seconds})
    print_table(rows, list(rows[0]))
    return rows


def bench_train(args) -> list[dict]:
    """Greedy discounted return Σγᵗrₜ (200 episodes per evaluation) over wall-clock time, median over seeds."""
    if args.sweep:
        return bench_sweep(args)
    if args.distill:
        return bench_distill(args)
    for item in args.algo:
        if "=" not in item:
            raise SystemExit(f"--algo takes KEY=VALUE pairs of dec_hdrqn's config, got {item!r}")
    label = " ".join(args.algo) or "defaults"
    rows = []
    for grid in args.grids:
        runs = []
        for seed in range(args.seeds):
            cfg = compose(["algo=dec_hdrqn", "env=mast_reference", f"env.grid={grid}", f"seed={seed}",
                           *(f"algo.{item}" for item in args.algo), "budget.frames=1000000000",
                           "budget.eval_every=2000", "budget.eval_episodes=200",
                           "budget.checkpoint_every=1000000000", f"budget.max_seconds={args.train_seconds}",
                           "budget.progress=false"])
            with tempfile.TemporaryDirectory() as run_dir:
                summary = run_experiment(validate(cfg), run_dir).summary
                metrics = read_metrics(Path(run_dir) / "metrics.csv")
            hit = next((r for r in metrics if r["eval_discounted_return"] >= TARGETS[grid]), None)
            runs.append({"frames_per_s": summary["frames_per_s"],
                         "updates_per_s": metrics[-1]["updates"] / summary["wall_time_s"],
                         "seconds_to_target": hit and hit["wall_time_s"], "frames_to_target": hit and hit["frames"],
                         "plateau_return": summary["final_discounted_return"]})
        row = {"env": "mast_reference", "grid": grid, "config": label, "target_return": TARGETS[grid],
               "seeds": args.seeds}
        for key in ("frames_per_s", "updates_per_s", "plateau_return"):
            row[key] = statistics.median(r[key] for r in runs)
        for key in ("seconds_to_target", "frames_to_target"):
            # median over seeds, a seed that never reached the target counting as infinitely slow
            reached = [r[key] for r in runs if r[key] is not None]
            median = statistics.median(reached + [math.inf] * (len(runs) - len(reached))) if reached else None
            row[key] = None if median == math.inf else median
        row["reached"] = f"{len(reached)}/{len(runs)}"
        anchor = ANCHOR[grid]
        row.update({f"anchor_{k}": v for k, v in anchor.items()})
        rows.append(row)
    print_table([{k: ("never" if v is None else v) for k, v in r.items()} for r in rows], list(rows[0]))
    return rows


def bench_advising(args) -> list[dict]:
    """Training steps/s of each teaching algorithm on Hallway with B sessions, and its cost over no_teaching."""
    rows = []
    for batch in args.batches:
        base = None
        for cls in TEACHING_ALGORITHMS:
            cfg = validate({"env": {"name": "hallway"}, "algo": {"name": cls.name, "sessions": batch, "budget": None},
                            "budget": {"eval_episodes": batch}, "logger": {"name": "csv"}})
            algo = cls(cfg.algo, cfg.info, torch.device(args.device), 0)
            env = make_env(cfg.env, num_envs=batch, device=args.device, seed=0)
            state = {"td": env.reset()}

            def step(algo=algo, env=env, state=state):
                out, state["td"] = env.step_and_maybe_reset(algo.act(state["td"], explore=True))
                algo.learn(out)

            rate = batch * _timed(step, args.seconds, 20, args.repeats)
            base = base or rate
            rows.append({"algo": cls.name, "B": batch, "steps_per_s": rate, "cost_vs_no_teaching": base / rate})
    print_table(rows, list(rows[0]))
    return rows


LAUNCHERS = {"basic": [], "joblib": ["hydra/launcher=joblib"],
             "ray": ["hydra/launcher=ray", "hydra.launcher.ray.init.num_cpus=2"]}


def bench_launchers(args) -> list[dict]:
    """Wall-clock of an ``--jobs``-job sweep (iql, budget=smoke, MAST, seeds 0..jobs-1) through each launcher, as a
    researcher runs it (a fresh ``run.py -m`` process, start-up included); overhead per job against the basic one."""
    rows, base = [], None
    for name, overrides in LAUNCHERS.items():
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, str(Path(__file__).with_name("run.py")), "-m", "algo=iql", "budget=smoke",
                   "env=mast", f"seed=range({args.jobs})", f"hydra.sweep.dir={tmp}/sweep", *overrides]
            start = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - start
            done = len(list(Path(tmp, "sweep").glob("*/summary.json")))
        if proc.returncode:
            print(f"{name}: failed ({proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode})")
            continue
        base = base or wall
        rows.append({"launcher": name, "jobs": args.jobs, "completed": done, "wall_s": wall,
                     "s_per_job": wall / args.jobs, "overhead_per_job_s": (wall - base) / args.jobs})
    print_table(rows, list(rows[0]))
    return rows


def bench_fsc(args) -> list[dict]:
    """Finite-state controller evaluation: exact evaluations/s, Monte Carlo joint steps/s at each batch size, and the
    wall-clock of one G-DICE iteration on NAMO (50 controllers × 1,000 rollouts) alone and seed-batched."""
    rows = []
    exact_cases = (("dectiger h=3, 7-node tree", DecTigerConfig(horizon=3), 7, False),
                   ("dectiger h=4, 3-node Mealy", DecTigerConfig(horizon=4), 3, True),
                   ("recycling γ=0.9, 3-node Moore", RecyclingConfig(), 3, False))
    for label, cfg, nodes, mealy in exact_cases:
        info = env_info(cfg)
        space = ControllerSpace(info.n_actions, info.obs_cardinality, nodes, mealy)
        fsc = FSCDistribution.uniform(space, 1).sample(args.controllers, [torch.Generator().manual_seed(0)])
        model = cfg.model()
        rate = _timed(lambda fsc=fsc, model=model: exact_value(model, fsc), args.seconds, 1, args.repeats)
        rows.append({"bench": "fsc exact", "case": label, "controllers": args.controllers,
                     "evaluations_per_s": rate * args.controllers})
    for name, horizon in (("dectiger", 25), ("namo", 25)):
        cfg = {"name": name, "horizon": horizon}
        info = env_info(cfg)
        space = ControllerSpace(info.n_actions, info.obs_cardinality, 5, True)
        for batch in args.batches:
            K = max(1, batch // 1000)
            env = make_env(cfg, num_envs=batch, device=args.device, seed=0)
            fsc = FSCDistribution.uniform(space, 1, device=env.device).sample(K, [torch.Generator(env.device)])
            policy_of = torch.arange(batch, device=env.device) // max(1, batch // K)
            policy_of = policy_of.clamp(max=K - 1)
            steps = {"n": 0}

            def rollout(env=env, fsc=fsc, policy_of=policy_of, info=info, steps=steps):
                discounted_returns(FSCPolicy(fsc, policy_of).act, env, info.gamma, 0)
                steps["n"] = int(env.t[0]) * env.batch_size[0]  # every slot steps until the last episode ends

            rate = _timed(rollout, args.seconds, 1, args.repeats)
            rows.append({"bench": "fsc monte carlo", "case": f"{name} (5-node Mealy, h={horizon})", "batch": batch,
                         "joint_steps_per_s": rate * steps["n"], "episodes_per_s": rate * batch})
    for seeds in args.fsc_seeds:
        evaluator = RolloutEvaluator({"name": "namo"}, 50, 1000, list(range(seeds)), 1.0, args.device)
        space = ControllerSpace((4, 4), 7, 5, True)
        fsc = FSCDistribution.uniform(space, seeds).sample(50, [torch.Generator().manual_seed(s) for s in range(seeds)])
        rate = _timed(lambda evaluator=evaluator, fsc=fsc: evaluator(fsc, 1), args.seconds, 1, args.repeats)
        rows.append({"bench": "gdice namo iteration", "case": "50 × 1000 rollouts, 5-node Mealy", "seeds": seeds,
                     "seconds_per_iteration": 1 / rate, "seconds_per_seed_iteration": 1 / rate / seeds})
    for bench in dict.fromkeys(r["bench"] for r in rows):
        part = [{k: v for k, v in r.items() if k != "bench"} for r in rows if r["bench"] == bench]
        print(f"\n{bench}")
        print_table(part, list(part[0]))
    return rows


def print_table(rows: list[dict], keys: list[str]) -> None:
    def cell(v):
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)
        if isinstance(v, float):
            return f"{v:,.0f}" if abs(v) >= 100 else f"{v:.2f}"
        return str(v)

    widths = [max(len(k), *(len(cell(r[k])) for r in rows)) for k in keys]
    print(" | ".join(k.rjust(w) for k, w in zip(keys, widths, strict=True)))
    print("-|-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join(cell(r[k]).rjust(w) for k, w in zip(keys, widths, strict=True)))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("envs", "driving", "external", "memory", "train", "advising", "launchers",
                                         "workers", "fsc"))
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON to this path")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batches", type=int, nargs="+", default=None,
                        help=f"batch sizes (default {list(BATCHES)}; advising: 1024)")
    parser.add_argument("--quadrotor-worlds", type=int, nargs="+", default=[1, 16, 64, 256],
                        help="envs: worlds of 2 quadrotors per batch")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=0.5, help="minimum seconds per timing")
    parser.add_argument("--memory-steps", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--grids", type=int, nargs="+", default=[4, 6], help="train: grid sizes")
    parser.add_argument("--seeds", type=int, default=3, help="train: seeds per grid (median reported)")
    parser.add_argument("--train-seconds", type=float, default=120.0, help="train: wall-clock per run")
    parser.add_argument("--algo", nargs="+", default=[], metavar="KEY=VALUE",
                        help="train: dec_hdrqn settings other than the defaults, e.g. batch_size=128 lr=0.002")
    parser.add_argument("--jobs", type=int, default=8, help="launchers: jobs of the sweep")
    parser.add_argument("--sweep", action="store_true", help="train: the C1 preset's sweep, alone vs seed-batched")
    parser.add_argument("--sweep-grids", type=int, nargs="+", default=[3, 4, 5, 6], help="train --sweep: grids")
    parser.add_argument("--sweep-seeds", type=int, default=10, help="train --sweep: seeds per cell")
    parser.add_argument("--sweep-frames", type=int, default=5_000, help="train --sweep: frames per run")
    parser.add_argument("--distill", action="store_true", help="train: distillation updates (algo=distill)")
    parser.add_argument("--distill-sessions", type=int, nargs="+", default=[1, 10],
                        help="train --distill: sessions (seeds) per job")
    parser.add_argument("--sweep-sample", type=int, default=2,
                        help="train --sweep: seeds per cell timed alone (scaled to --sweep-seeds)")
    parser.add_argument("--controllers", type=int, default=1000, help="fsc: controllers per exact evaluation")
    parser.add_argument("--fsc-seeds", type=int, nargs="+", default=[1, 10], help="fsc: seed-batched G-DICE runs")
    args = parser.parse_args(argv)
    args.batches = args.batches or ([1024] if args.what == "advising" else
                                    [10_000, 100_000, 1_000_000] if args.what == "fsc" else list(BATCHES))
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"# bench {args.what}: torch {torch.__version__}, {torch.get_num_threads()} threads, device {args.device}")
    benches = {"envs": bench_envs, "driving": bench_driving, "external": bench_external, "memory": bench_memory, "train": bench_train,
               "advising": bench_advising, "launchers": bench_launchers, "workers": bench_workers, "fsc": bench_fsc}
    rows = benches[args.what](args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
