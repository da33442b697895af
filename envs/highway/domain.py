"""``env=highway`` and ``env=intersection``: cooperative multi-car driving as typed DecTL domains (docs/SPEC.md §2.6).

Each is a schema (:class:`HighwayConfig`, :class:`IntersectionConfig`) over :class:`~envs.highway.parallel_env.
HighwayParallelEnv`, batched by the thin PettingZoo adapter (:class:`~envs.external.PettingZooBatch`) into DecTL's
layout and stepped in ``env.num_workers`` local processes (:mod:`envs.workers`; 0 = in the learner's process). The
adapter, not TorchRL's ``ParallelEnv`` over ``PettingZooWrapper``: ``bench.py envs`` measures both, and the thin one
also carries the driving entries below and the road scene for replays.

Every step carries ``crashed`` (a controlled car crashed) and ``speed`` (the cars' mean speed, m/s); evaluation
reports ``eval_crashed`` (fraction of episodes with a crash) and ``eval_speed`` beside return and ``eval_success``
(intersection: every car arrived; highway: the duration reached without a crash).

Resume: the learner, its replay buffer and every random generator of the learner are restored exactly; the
simulator's in-flight episodes are not (highway-env's state lives in the worker processes): a resumed run starts
new episodes at a reset seeded by the run's seed and the checkpoint's frame count, so two resumes of one checkpoint
are identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dectl.schema import ConfigError, param
from envs.external import CopyGroup, PettingZooBatch, PettingZooConfig
from envs.highway.parallel_env import NORMALISED_FEATURES, check_extra, check_scenario, scenario_defaults


@dataclass
class DrivingConfig:
    """What every driving domain shares."""

    name: str = param("highway", "environment name")
    scenario: str = param("highway-fast", "highway-env scenario")
    n_agents: int = param(2, "controlled cars (agents car_0 …)")
    vehicles_observed: int = param(5, "V: vehicles in each car's Kinematics observation (itself first)", ge=1)
    features: list[str] = param(help="Kinematics features per observed vehicle",
                                factory=lambda: ["presence", "x", "y", "vx", "vy"])
    duration: float | None = param(None, "episode duration (simulated seconds; null: the scenario's own)", gt=0.0)
    policy_frequency: int = param(1, "decisions per simulated second", ge=1)
    simulation_frequency: int | None = param(None, "physics steps per simulated second (null: the scenario's own)",
                                             ge=1)
    gamma: float = param(0.95, "discount factor", gt=0.0, le=1.0)
    num_workers: int = param(2, "worker processes stepping the copies (0: the learner's process)", ge=0)
    render: bool = param(False, "render rgb_array frames (rerun replays, evaluation videos)")
    extra: dict[str, Any] = param(help="further highway-env config keys, passed on as they are", factory=dict)

    def check(self, prefix: str) -> None:
        check_scenario(self.scenario, self.n_agents, f"{prefix}.scenario", f"{prefix}.n_agents")
        unknown = [f for f in self.features if f not in NORMALISED_FEATURES]
        if unknown or not self.features:
            raise ConfigError(f"{prefix}.features: {unknown[0] if unknown else 'none given'!r} is not a normalised "
                              f"Kinematics feature (choose from {', '.join(NORMALISED_FEATURES)}).")
        simulation = self.simulation_frequency or scenario_defaults(self.scenario)["simulation_frequency"]
        if simulation < self.policy_frequency:
            raise ConfigError(f"{prefix}.simulation_frequency={simulation} must be at least "
                              f"{prefix}.policy_frequency={self.policy_frequency}.")
        check_extra(self.scenario, self.extra, f"{prefix}.extra")

    @property
    def horizon(self) -> int:
        """Decisions in one episode (the episode is truncated at ``duration``)."""
        duration = self.duration or scenario_defaults(self.scenario)["duration"]
        return int(math.ceil(duration * self.policy_frequency - 1e-9))

    def traffic(self) -> dict[str, Any]:
        return {}

    def kwargs(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "n_vehicles": self.n_agents, "vehicles_observed": self.vehicles_observed,
                "features": list(self.features), "duration": self.duration, "policy_frequency": self.policy_frequency,
                "simulation_frequency": self.simulation_frequency, "traffic": self.traffic(),
                "extra": dict(self.extra), "render_mode": "rgb_array" if self.render else None}

    def external(self) -> PettingZooConfig:
        """The adapter's config for this domain."""
        return PettingZooConfig(name=self.name, factory="envs.highway.parallel_env:HighwayParallelEnv",
                                kwargs=self.kwargs(), horizon=self.horizon, gamma=self.gamma, probe_steps=0,
                                num_workers=self.num_workers, worker_backend="process")


@dataclass
class HighwayConfig(DrivingConfig):
    """Cars on a straight multi-lane highway among traffic (highway-env's highway / highway-fast)."""

    name: str = param("highway", "environment name")
    scenario: str = param("highway-fast", "highway-fast (coarser physics, 3 lanes by default) or highway")
    lanes: int | None = param(None, "lanes (null: the scenario's own: 3 highway-fast, 4 highway)", ge=1)
    vehicles: int | None = param(None, "other vehicles on the road (null: the scenario's own: 20, 50)", ge=0)
    density: float = param(1.0, "traffic density (highway-env vehicles_density)", gt=0.0)

    def check(self, prefix: str) -> None:
        super().check(prefix)
        if self.scenario not in ("highway", "highway-fast"):
            raise ConfigError(f"{prefix}.scenario={self.scenario!r}: env=highway drives highway or highway-fast "
                              "(env=intersection drives the intersection).")

    def traffic(self) -> dict[str, Any]:
        traffic = {"lanes_count": self.lanes, "vehicles_count": self.vehicles, "vehicles_density": self.density}
        return {k: v for k, v in traffic.items() if v is not None}


@dataclass
class IntersectionConfig(DrivingConfig):
    """Cars crossing a four-way intersection among traffic (highway-env's intersection-v0)."""

    name: str = param("intersection", "environment name")
    scenario: str = param("intersection", "intersection")
    features: list[str] = param(help="Kinematics features per observed vehicle",
                                factory=lambda: ["presence", "x", "y", "vx", "vy", "cos_h", "sin_h"])
    initial_vehicles: int = param(10, "other vehicles at the start", ge=0)
    spawn_probability: float = param(0.6, "probability of a new vehicle per step", ge=0.0, le=1.0)

    def check(self, prefix: str) -> None:
        super().check(prefix)
        if self.scenario != "intersection":
            raise ConfigError(f"{prefix}.scenario={self.scenario!r}: env=intersection drives the intersection "
                              "(env=highway drives highway and highway-fast).")

    def traffic(self) -> dict[str, Any]:
        return {"initial_vehicle_count": self.initial_vehicles, "spawn_probability": self.spawn_probability}


class DrivingGroup(CopyGroup):
    """Copies of a driving scenario in one process, with the road scene and frames for replays."""

    def scene(self, rows: list[int]) -> list[dict[str, np.ndarray]]:
        return [self.raw[k].scene() for k in rows]

    def lane_markings(self) -> list[np.ndarray]:
        return self.raw[0].lane_markings()

    def render(self, row: int) -> np.ndarray | None:
        return self.raw[row].render()


class DrivingBatch(PettingZooBatch):
    """B episodes of a driving domain (module docstring)."""

    group_class = DrivingGroup
    info_keys = {"crashed": "any", "speed": "mean"}
    eval_metric_keys = ("eval_crashed", "eval_speed")

    def __init__(self, config: DrivingConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.driving = config
        super().__init__(config.external(), num_envs=num_envs, device=device, seed=seed)

    def road_scene(self, rows: list[int]) -> list[dict[str, np.ndarray]]:
        """The road scene (:meth:`HighwayParallelEnv.scene`) of episodes ``rows`` (ascending) of the batch."""
        args = [[[b - part.start for b in rows if part.start <= b < part.stop]] for part in self.slices]
        return [s for part in self._call("scene", args) for s in part]

    def start_replay(self, episodes: int) -> None:
        """Keep the last scene of each of the first ``episodes`` episodes that ends (``final_scenes``: row -> scene),
        taken before its slot restarts: a replay shows how an episode ended."""
        self._replay, self.final_scenes = episodes, {}

    def _init_state(self, idx):
        if getattr(self, "_replay", 0) and idx is not None:
            rows = [b for b in idx.tolist() if b < self._replay]
            if rows:
                self.final_scenes.update(zip(rows, self.road_scene(rows), strict=True))
        super()._init_state(idx)

    def lane_markings(self) -> list[np.ndarray]:
        return self._call_one(0, "lane_markings", [])  # the same road in every copy

    def render_frame(self, episode: int = 0) -> np.ndarray | None:
        """An RGB frame of ``episode`` (None without ``env.render``)."""
        if not self.driving.render:
            return None
        w = next(i for i, part in enumerate(self.slices) if part.start <= episode < part.stop)
        return self._call_one(w, "render", [episode - self.slices[w].start])
