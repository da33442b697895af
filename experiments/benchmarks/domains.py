"""Throughput and memory of DecTL's own domains: the batched grid domains against their PettingZoo views, the
quadrotor physics, highway-env driving in process and on workers, and MAST's memory at a large batch."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import torch

from dectl.outputs import resident_mb
from dectl.schema import ConfigError
from envs import env_config, env_names, make_env, pettingzoo_env
from envs.base import GROUP
from envs.highway.parallel_env import HighwayParallelEnv
from envs.quadrotor.env import QuadrotorConfig
from experiments.benchmarks.timing import Timing, batched_rate, pettingzoo_rate, print_table, random_play_rate


def default_domains() -> list[str]:
    """DecTL's own batched domains that run at their defaults (a task family or a user's file need options), but
    the quadrotor, whose physics has a benchmark of its own."""
    names = []
    for name in env_names(native=True):
        try:
            env_config({"name": name})
        except ConfigError:
            continue
        if name != "quadrotor":
            names.append(name)
    return names


def bench_envs(args) -> list[dict]:
    """Env-steps/s of every batched domain at each batch size, beside its PettingZoo view."""
    timing, rows = Timing.of(args), []
    for name in default_domains():
        pz = pettingzoo_rate(pettingzoo_env(name), timing)
        for batch in args.batches:
            rate = batched_rate(name, batch, args.device, timing)
            rows.append({"env": name, "batch": batch, "steps_per_s": rate, "pettingzoo_steps_per_s": pz,
                         "ratio": rate / pz})
    print_table(rows, ["env", "batch", "steps_per_s", "pettingzoo_steps_per_s", "ratio"])
    return rows


def quadrotor_physics_rate(worlds: int, per_world: bool, timing: Timing, control: bool = True) -> float:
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
        return 2 * worlds * timing.rate(step, 20)
    return 2 * worlds * steps * timing.rate(fly, 2)


def bench_quadrotor(args) -> list[dict]:
    """Vehicle-steps/s of flight (one scene of W worlds vs one MjData per world in a Python loop, and that loop's
    bare ``mj_step``) and decision epochs/s of the macro-action environment (random macro-actions, resets
    included)."""
    timing, rows = Timing.of(args), []
    for worlds in args.worlds:
        scene = quadrotor_physics_rate(worlds, False, timing)
        loop = quadrotor_physics_rate(worlds, True, timing)
        raw = quadrotor_physics_rate(worlds, True, timing, control=False)
        epochs = batched_rate("quadrotor", worlds, "cpu", dataclasses.replace(timing, repeats=1))
        rows.append({"env": "quadrotor", "batch": worlds, "vehicle_steps_per_s": scene,
                     "per_world_mjdata_vehicle_steps_per_s": loop, "ratio": scene / loop,
                     "per_world_mj_step_only": raw, "decision_epochs_per_s": epochs})
    print_table(rows, ["env", "batch", "vehicle_steps_per_s", "per_world_mjdata_vehicle_steps_per_s", "ratio",
                       "per_world_mj_step_only", "decision_epochs_per_s"])
    return rows


DRIVING_CASES = {"intersection": {"name": "intersection"}, "highway-fast": {"name": "highway"}}
DRIVING_BATCHES = (("dectl in process", 1, 0), ("dectl in process", 4, 0), ("dectl 1 worker", 4, 1),
                   ("dectl 2 workers", 4, 2), ("dectl 2 workers", 2, 2))  # (label, copies, worker processes)


def bench_driving(args) -> list[dict]:
    """highway-env with 2 cars: raw highway-env (its multi-agent config, tuple actions) vs the PettingZoo view and
    DecTL's batched domain in the same process (the adapter's overhead; target ≤ 10%), then a batch of 4 copies in
    this process and on 1 and 2 worker processes (target ≥ 1.7× with 2 workers), and 2 copies on 2 workers beside
    TorchRL's ParallelEnv over PettingZooWrapper (2 worker processes)."""
    timing, rows = Timing.of(args), []
    for label in args.scenarios:
        cfg = DRIVING_CASES[label]
        domain = env_config({**cfg, "num_workers": 0})
        view = HighwayParallelEnv(**domain.kwargs())
        raw, rng = view.env, np.random.default_rng(0)
        k = int(view.action_space("car_0").n)
        raw.reset(seed=0)

        def raw_step(raw=raw, k=k, rng=rng):
            _, _, term, trunc, _ = raw.step(tuple(int(a) for a in rng.integers(0, k, 2)))
            if term or trunc:
                raw.reset()

        base = timing.rate(raw_step, 20)
        rate = {"pettingzoo view": pettingzoo_rate(view, timing)}
        view.close()
        for how, batch, workers in DRIVING_BATCHES:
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


def bench_memory(args) -> list[dict]:
    """MAST's episode state and one step's TensorDict at B = ``--batch`` episodes, and resident memory after 100 and
    after ``--steps`` steps (growth would be a leak)."""
    B = args.batch
    env = make_env({"name": "mast"}, num_envs=B, device=args.device, seed=0)
    state_mb = sum(t.numel() * t.element_size() for t in env.state_tensors().values()) / 2**20
    td = env.reset()
    step_mb = sum(t.numel() * t.element_size() for t in td.values(True, True)) / 2**20
    pool = torch.randint(0, 5, (64, B, env.n_agents), device=args.device)
    rss = []
    for i in range(args.steps):
        td.set((GROUP, "action"), pool[i % 64])
        _, td = env.step_and_maybe_reset(td)
        if i in (100, args.steps - 1):
            rss.append(resident_mb())
    rows = [{"env": "mast", "batch": B, "state_mb": state_mb, "step_tensordict_mb": step_mb,
             "rss_after_100_mb": rss[0], f"rss_after_{args.steps}_mb": rss[1],
             "rss_growth_mb": rss[1] - rss[0]}]
    print_table(rows, list(rows[0]))
    return rows
