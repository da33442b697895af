"""Cooperative multi-car driving on highway-env as a PettingZoo ``ParallelEnv`` (docs/SPEC.md §2.6).

``HighwayParallelEnv(scenario, n_vehicles, ...)`` drives ``n_vehicles`` controlled cars (agents ``car_0 …``) in one
highway-env scenario: ``intersection`` (intersection-v0) or ``highway`` / ``highway-fast`` (highway-v0 /
highway-fast-v0), with ``DiscreteMetaAction`` per car and a ``Kinematics`` observation per car (the V nearest
vehicles' normalised features, a fixed shape, flattened to float32 [V × F]).

What the adapter adds to highway-env:

* **Each car's own reward.** The intersection reports per-car rewards itself (``IntersectionEnv._agent_reward``);
  highway(-fast) scores the first controlled car only, so the adapter computes every car's reward from highway-env's
  own terms (collision, right lane, forward speed, on road; normalised as highway-env normalises). A car that has
  arrived (intersection) is rewarded once, on its arrival step, and earns nothing afterwards (highway-env keeps
  paying ``arrived_reward`` while it drives on).
* **Episode end**: any controlled car crashed, or every car arrived (intersection) — terminated; the scenario's
  ``duration`` — truncated.
* **Info**: per car the fixed-shape numeric fields ``speed`` (m/s), ``crashed``, ``arrived``, ``reward`` (its own)
  and ``success`` — every car arrived (intersection) or the duration reached without a controlled crash (highway).
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from dectl.loading import load_object
from dectl.schema import ConfigError

SCENARIOS = {"intersection": "intersection-v0", "highway": "highway-v0", "highway-fast": "highway-fast-v0"}
"""The scenarios this adapter drives -> highway-env ids."""
MULTI_VEHICLE = ("highway", "highway-fast", "exit", "intersection", "parking", "racetrack")
"""highway-env 1.12 scenarios that create several controlled vehicles."""
SINGLE_EGO = ("merge", "roundabout", "two-way", "u-turn", "lane-keeping")
"""highway-env 1.12 scenarios that create one ego vehicle whatever ``controlled_vehicles`` says."""


def check_scenario(scenario: str, n_vehicles: int, scenario_key: str = "scenario",
                   count_key: str = "n_vehicles") -> None:
    """Refuse a scenario this adapter cannot drive with ``n_vehicles`` cars, in one sentence (the keys name the
    options in the message)."""
    if n_vehicles < 1:
        raise ConfigError(f"{count_key}={n_vehicles} must be at least 1 (the cars DecTL controls).")
    if scenario in SINGLE_EGO and n_vehicles > 1:
        raise ConfigError(f"{scenario_key}={scenario!r}: highway-env's {scenario!r} creates one ego vehicle only, so "
                          f"it cannot drive {n_vehicles} cars; scenarios with several controlled vehicles: "
                          f"{', '.join(MULTI_VEHICLE)} (this adapter: {', '.join(SCENARIOS)}).")
    if scenario not in SCENARIOS:
        raise ConfigError(f"{scenario_key}: unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)}).")


NORMALISED_FEATURES = ("presence", "x", "y", "vx", "vy", "cos_h", "sin_h")
"""The Kinematics features highway-env normalises (or that lie in [−1, 1] by construction)."""
ADAPTER_KEYS = ("controlled_vehicles", "action", "observation", "offscreen_rendering")
"""highway-env config keys the adapter sets itself (not to be given as extra keys)."""


def _import_highway_env() -> None:
    import highway_env  # noqa: F401  (registers the scenarios with gymnasium)


@functools.cache
def scenario_defaults(scenario: str) -> dict[str, Any]:
    """highway-env's own default config of ``scenario`` (read from its class, no environment built)."""
    _import_highway_env()
    return load_object(gymnasium.spec(SCENARIOS[scenario]).entry_point, "scenario").default_config()


def check_extra(scenario: str, extra: dict[str, Any], key: str = "extra") -> None:
    """Refuse extra highway-env keys that the adapter sets itself or that ``scenario`` does not know."""
    known = scenario_defaults(scenario)
    for name in extra:
        if name in ADAPTER_KEYS:
            raise ConfigError(f"{key}.{name} is set by the adapter itself (n_agents, features, vehicles_observed, "
                              "render); give it through those options.")
        if name not in known:
            raise ConfigError(f"{key}.{name} is not a highway-env option of {scenario!r} (its options: "
                              f"{', '.join(sorted(k for k in known if k not in ADAPTER_KEYS))}).")


class HighwayParallelEnv(ParallelEnv):
    """n controlled cars of one highway-env scenario (module docstring)."""

    metadata = {"name": "dectl_highway_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, scenario: str = "intersection", n_vehicles: int = 2, *, vehicles_observed: int = 5,
                 features: tuple[str, ...] | list[str] | None = None, duration: float | None = None,
                 policy_frequency: int | None = None, simulation_frequency: int | None = None,
                 traffic: dict[str, Any] | None = None, extra: dict[str, Any] | None = None,
                 render_mode: str | None = None):
        check_scenario(scenario, n_vehicles)
        check_extra(scenario, extra or {})
        if render_mode is not None:  # pygame draws offscreen (highway-env's viewer stays blank under SDL's dummy driver)
            os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
            os.environ.setdefault("XDG_RUNTIME_DIR", tempfile.gettempdir())
        _import_highway_env()
        self.scenario, self.render_mode = scenario, render_mode
        self.env = gymnasium.make(SCENARIOS[scenario], render_mode=render_mode)
        u = self.env.unwrapped
        defaults = u.default_config()
        observation = {**defaults["observation"], "vehicles_count": int(vehicles_observed), "normalize": True,
                       "clip": True}
        if features:
            observation["features"] = list(features)
        config = {
            "controlled_vehicles": int(n_vehicles),
            "action": {"type": "MultiAgentAction", "action_config": dict(defaults["action"])},
            "observation": {"type": "MultiAgentObservation", "observation_config": observation},
            "offscreen_rendering": render_mode is not None,
            **(traffic or {}),
            **(extra or {}),
        }
        for key, value in (("duration", duration), ("policy_frequency", policy_frequency),
                           ("simulation_frequency", simulation_frequency)):
            if value is not None:
                config[key] = value
        u.configure(config)
        self.horizon = int(math.ceil(u.config["duration"] * u.config["policy_frequency"] - 1e-9))
        """Decisions per episode: the duration, counted in steps (highway-env's float clock can overshoot it)."""
        self._t = 0
        self.possible_agents = [f"car_{i}" for i in range(n_vehicles)]
        self.agents: list[str] = []
        self.env.reset(seed=0)  # builds the spaces
        obs_space = u.observation_space[0]
        size = int(np.prod(obs_space.shape))
        low = float(np.min(obs_space.low)) if np.isfinite(obs_space.low).all() else -1.0
        self._observation_spaces = {a: spaces.Box(min(low, -1.0), 1.0, (size,), np.float32)
                                    for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(int(u.action_space[0].n)) for a in self.possible_agents}
        self.action_names = [u.action_type.agents_action_types[0].actions[k]
                             for k in range(int(u.action_space[0].n))]
        self._arrived = np.zeros(n_vehicles, dtype=bool)

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo expects
    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[agent]

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    @property
    def vehicles(self) -> list:
        return list(self.env.unwrapped.controlled_vehicles)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, _ = self.env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        self._arrived[:] = False
        self._t = 0
        return self._observations(observations), self._infos(np.zeros(len(self.agents)), success=False)

    def step(self, actions: dict[str, int]):
        joint = tuple(int(actions.get(a, 0)) for a in self.possible_agents)
        observations, _, _, _, info = self.env.step(joint)
        self._t += 1
        rewards = (np.array(info["agents_rewards"], dtype=np.float64) if "agents_rewards" in info  # intersection
                   else self.vehicle_rewards(joint))
        crashed = np.array([v.crashed for v in self.vehicles])
        arrived_now = self._arrived_flags()
        rewards[self._arrived] = 0.0  # arrived before this step: no more reward
        self._arrived |= arrived_now
        all_arrived = self.scenario == "intersection" and bool(self._arrived.all())
        terminated = bool(crashed.any()) or all_arrived
        truncated = self._t >= self.horizon and not terminated
        success = all_arrived if self.scenario == "intersection" else truncated and not crashed.any()
        obs = self._observations(observations)
        infos = self._infos(rewards, success)
        out_rewards = {a: float(rewards[i]) for i, a in enumerate(self.agents)}
        terms = {a: terminated for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, out_rewards, terms, truncs, infos

    def render(self):
        return self.env.render() if self.render_mode == "rgb_array" else None

    def close(self):
        self.env.close()

    # ------------------------------------------------------------ internals
    def _observations(self, observations) -> dict[str, np.ndarray]:
        return {a: np.asarray(observations[i], dtype=np.float32).reshape(-1)
                for i, a in enumerate(self.possible_agents)}

    def _infos(self, rewards: np.ndarray, success: bool) -> dict[str, dict[str, float]]:
        return {a: {"speed": float(v.speed), "crashed": bool(v.crashed), "arrived": bool(self._arrived[i]),
                    "reward": float(rewards[i]), "success": bool(success)}
                for i, (a, v) in enumerate(zip(self.possible_agents, self.vehicles, strict=True))}

    def _arrived_flags(self) -> np.ndarray:
        u = self.env.unwrapped
        if self.scenario != "intersection":
            return np.zeros(len(self.possible_agents), dtype=bool)
        return np.array([bool(u.has_arrived(v)) for v in self.vehicles])

    def vehicle_rewards(self, joint: tuple[int, ...]) -> np.ndarray:
        """Each controlled car's own reward for the last step, from highway-env's reward terms."""
        u = self.env.unwrapped
        if self.scenario == "intersection":
            return np.array([float(u._agent_reward(joint, v)) for v in self.vehicles])
        return np.array([highway_vehicle_reward(u, v) for v in self.vehicles])

    def scene(self) -> dict[str, np.ndarray]:
        """Every vehicle on the road now: position [N, 2], heading [N], length/width [N], and which are the
        controlled cars (index 0…n−1, −1 for traffic)."""
        road = self.env.unwrapped.road
        controlled = {id(v): i for i, v in enumerate(self.vehicles)}
        vehicles = list(road.vehicles)
        return {
            "position": np.array([v.position for v in vehicles], dtype=np.float32).reshape(-1, 2),
            "heading": np.array([v.heading for v in vehicles], dtype=np.float32),
            "length": np.array([v.LENGTH for v in vehicles], dtype=np.float32),
            "width": np.array([v.WIDTH for v in vehicles], dtype=np.float32),
            "car": np.array([controlled.get(id(v), -1) for v in vehicles], dtype=np.int64),
            "crashed": np.array([bool(v.crashed) for v in vehicles]),
        }

    def lane_markings(self, points: int = 20) -> list[np.ndarray]:
        """Both edges of every lane, as polylines [points, 2] (drawn once per replay)."""
        lines = []
        for _, _, lanes in _lanes(self.env.unwrapped.road.network):
            for lane in lanes:
                s = np.linspace(0.0, float(lane.length), points)
                for side in (-0.5, 0.5):
                    lines.append(np.array([lane.position(x, side * lane.width_at(x)) for x in s], dtype=np.float32))
        return lines


def _lanes(network):
    for origin, targets in network.graph.items():
        for target, lanes in targets.items():
            yield origin, target, lanes


def highway_vehicle_reward(u, vehicle) -> float:
    """highway-env's ``HighwayEnv._reward`` for ``vehicle`` instead of the first controlled car."""
    from highway_env import utils
    from highway_env.vehicle.controller import ControlledVehicle

    config = u.config
    neighbours = u.road.network.all_side_lanes(vehicle.lane_index)
    lane = vehicle.target_lane_index[2] if isinstance(vehicle, ControlledVehicle) else vehicle.lane_index[2]
    forward_speed = vehicle.speed * np.cos(vehicle.heading)
    terms = {
        "collision_reward": float(vehicle.crashed),
        "right_lane_reward": lane / max(len(neighbours) - 1, 1),
        "high_speed_reward": float(np.clip(utils.lmap(forward_speed, config["reward_speed_range"], [0, 1]), 0, 1)),
        "on_road_reward": float(vehicle.on_road),
    }
    reward = sum(config.get(name, 0) * value for name, value in terms.items())
    if config["normalize_reward"]:
        reward = utils.lmap(reward, [config["collision_reward"],
                                     config["high_speed_reward"] + config["right_lane_reward"]], [0, 1])
    return float(reward * terms["on_road_reward"])
