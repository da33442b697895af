"""The health-aware multi-quadrotor disaster relief mission (``env=relief``, docs/SPEC.md §2.11) — a Dec-POSMDP
with perception-based macro-observations, stepped per primitive time step. **DecTL's definition**: the thesis shows
the mission (Fig. 3-11) but its state, macro-actions, rewards and health dynamics are not public.

n quadrotors start at the base; m sites each need one of K supply classes (the site's latent class, uniform, drawn
afresh when a correct delivery serves it: a new request). Macro-actions of every vehicle: ``go_base`` (fly back and
recharge: health restored to nominal), ``go_site_j`` (fly to site j; one step when already there), ``survey`` (at a
site: its class seen through the perception model; at the base it reports nothing), ``deliver_c`` (drop supply c
at the site the vehicle is at: +``correct_reward`` when c is the site's class, −``wrong_penalty`` otherwise; at the
base it wastes its time). Health ∈ {nominal, degraded, critical}: every macro-action but ``go_base`` degrades it by
one level with probability ``degrade``; a macro-action started at health h loses the vehicle with probability
``failure[h]`` (−``failure_penalty``); a lost vehicle stops acting (it decides no more, its actions are ignored).
Durations are random, 1 + Binomial (``envs/durations.py``) with means ``flight_time`` (to another location),
``flight_time + recharge_time`` (``go_base`` from a site), ``survey_time``, ``deliver_time``; degradation, loss and
duration are drawn when a macro-action starts, its effect and the survey's report when it ends.

A vehicle's macro-observation after each macro-action is where it is, the survey's report (a class, or none), and
its health (hidden when ``health_observed`` is false: the health-unaware control): the discrete index
h·E + e, e = 0 at the base, 1 + j·(K + 1) at site j without a report, 1 + j·(K + 1) + 1 + c with report c (E = 1 +
m·(K + 1) events); the float observation is the one-hot of location, report and health. ``perception`` picks where
a survey's report comes from: a likelihood table P(report | class) [K, K] — ``true`` (the deployed pipeline's: the
classifier's true noise, ``survey_frames`` frames, filtered by the fitted HBNI model), ``hbni`` (the same pipeline
as the HBNI model predicts it: frames of its posterior predictive), ``ssbf`` (the noise-agnostic pipeline, SSBF on
the true noise) — each estimated once from ``likelihood_surveys`` simulated surveys per class
(``envs.quadrotor.detector.FrameDetector``); or ``filtered``: every survey runs the deployed pipeline itself
(classifier frames drawn and filtered by HBNI in the loop, as flown).

Stepping and decisions follow ``env=nuclear`` (``asynchronous``, ``decisions()``); the team reward of a step is the
sum of what completed at it, discounted per step; the episode ends when every vehicle is lost, or is cut at the
horizon. Step entries: ``failed`` (vehicles lost at the step), ``correct`` and ``wrong`` (deliveries completed);
``success`` marks a step with a correct delivery. ``physics=quadrotor`` draws every flight's duration and crash
from go-to macro-actions flown on the MuJoCo quadrotor (``envs/relief_physics.py``).
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import BatchedDecPOMDP
from envs.durations import Durations
from envs.perception.filters import SSBF
from envs.perception.hbni_filter import HBNIFilter, load_model
from envs.perception.noise import NoiseConfig, noise_parameters
from envs.quadrotor.detector import FrameDetector
from envs.relief_physics import flight_library

ROOT = Path(__file__).resolve().parents[1]
PERCEPTIONS = ("true", "hbni", "ssbf", "filtered")
HEALTH = ("nominal", "degraded", "critical")
GO_BASE = 0
_FAIL, _WEAR, _DURATION, _REPORT, _FLIGHT_DRAW = range(5)
"""The uniform draws of a step per vehicle, [B, 4, n] (5 with the physical layer: which recorded flight)."""
_FLIGHT, _HOME, _SURVEY, _DELIVER, _STAY = range(5)
"""Duration kinds: a flight to another location, the flight home with the recharge, a survey, a delivery, a
flight to where the vehicle already is (one step)."""
C12_HINT = ("fit one with python experiments/run.py +experiment=c12_hbni_filtering stream_noise=systematic seeds=1 "
            "(its run directory's model.pt), or use env.perception=ssbf, which fits nothing")


@dataclass
class ReliefConfig:
    """The health-aware disaster relief mission (docs/SPEC.md §2.11; DecTL's definition)."""

    name: str = param("relief", "environment name")
    agents: int = param(3, "number of quadrotors (n ≥ 1)")
    sites: int = param(2, "number of relief sites (m ≥ 1)")
    classes: int = param(3, "K: supply classes a site may need (the perception model's classes)", ge=2, le=16)
    supplies: Any = param(None, "the supply class each deliver macro-action drops (a list of classes; null: one per "
                                "class)")
    horizon: int = param(60, "primitive time steps before the episode is cut", ge=1)
    gamma: float = param(0.95, "discount per primitive time step", gt=0.0, le=1.0)
    correct_reward: float = param(10.0, "reward of a correct delivery", ge=0.0)
    wrong_penalty: float = param(2.0, "penalty of a wrong delivery", ge=0.0)
    failure_penalty: float = param(5.0, "penalty of losing a vehicle", ge=0.0)
    degrade: float = prob(0.15, "probability that a macro-action other than go_base degrades health by one level")
    failure: Any = param(help="probability that a macro-action loses the vehicle, by its health at the start "
                              "(nominal, degraded, critical)", factory=lambda: [0.0, 0.05, 0.3])
    flight_time: float = param(3.0, "mean steps of a flight between two locations", ge=1.0, le=20.0)
    recharge_time: float = param(2.0, "extra mean steps of go_base's recharge", ge=0.0, le=20.0)
    survey_time: float = param(2.0, "mean steps of a survey", ge=1.0, le=20.0)
    deliver_time: float = param(1.0, "mean steps of a delivery", ge=1.0, le=20.0)
    fixed_durations: bool = param(False, "every macro-action lasts round(mean) steps (a deterministic control)")
    health_observed: bool = param(True, "vehicles observe their health (false: the health-unaware control)")
    perception: str = param("true", "where a survey's report comes from: true, hbni, ssbf (likelihood tables) or "
                                    "filtered (the deployed HBNI pipeline in the loop)", choices=PERCEPTIONS)
    perception_model: str | None = param("data/hbni_systematic_k3.pt", "the fitted HBNI model (a model.pt of "
                                         "algo=hbni_filtering; relative paths from the repository root; default: "
                                         "DecTL's fit to the C12 systematic noise)")
    noise: NoiseConfig = param(help="the onboard classifier's true output noise (default: C12's systematic level)",
                               factory=lambda: NoiseConfig(accuracy=0.3, systematic=0.8, concentration=4.0))
    survey_frames: int = param(1, "classifier frames per survey", ge=1)
    likelihood_surveys: int = param(4000, "simulated surveys per class behind a likelihood table", ge=1)
    perception_seed: int = param(0, "seed of the likelihood tables' simulated surveys")
    physics: str = param("none", "none, or quadrotor: flights' durations and crashes drawn from go-to macro-actions "
                                 "flown on the MuJoCo quadrotor (envs/relief_physics.py)", choices=("none", "quadrotor"))
    physics_spacing: float = param(3.0, "physics: metres between neighbouring locations (base, site 0, site 1, …)",
                                   gt=0.3, le=20.0)
    physics_wind: float = param(0.5, "physics: std of each flight's constant horizontal wind (N)", ge=0.0, le=2.0)
    physics_flights: int = param(64, "physics: recorded flights per ordered pair of locations", ge=1)
    physics_seconds_per_step: float = param(1.0, "physics: simulated seconds per primitive time step", gt=0.0)
    physics_timeout: float = param(10.0, "physics: a flight not at its waypoint after this long is lost (s)", gt=0.0)

    def check(self, prefix: str) -> None:
        if self.agents < 1:
            raise ConfigError(f"{prefix}.agents={self.agents}: a relief team needs at least one quadrotor (n ≥ 1).")
        if self.sites < 1:
            raise ConfigError(f"{prefix}.sites={self.sites}: the mission needs at least one relief site (m ≥ 1).")
        failure = self.failure
        if not isinstance(failure, list | tuple) or len(failure) != len(HEALTH) or \
                not all(isinstance(p, int | float) and not isinstance(p, bool) for p in failure):
            raise ConfigError(f"{prefix}.failure must list {len(HEALTH)} probabilities, one per health level "
                              f"({', '.join(HEALTH)}) (got {failure!r}).")
        if any(not 0.0 <= p <= 1.0 for p in failure):
            raise ConfigError(f"{prefix}.failure holds {list(failure)}: every probability must lie in [0, 1].")
        supply_classes(self, prefix)
        check_ranges(self.noise, f"{prefix}.noise")
        noise_parameters(self.noise, self.classes, f"{prefix}.noise")
        if self.perception != "ssbf":
            model_draws(self.perception_model, self.classes, prefix, self.perception)


def supply_classes(config: ReliefConfig, prefix: str = "env") -> list[int]:
    """The class each deliver macro-action drops (ConfigError for a class outside 0…K − 1)."""
    K = config.classes
    if config.supplies is None:
        return list(range(K))
    values = config.supplies
    if not isinstance(values, list | tuple) or not values or \
            not all(isinstance(c, int) and not isinstance(c, bool) for c in values):
        raise ConfigError(f"{prefix}.supplies must be a non-empty list of supply classes (got {values!r}).")
    outside = [c for c in values if not 0 <= c < K]
    if outside:
        raise ConfigError(f"{prefix}.supplies lists class {outside[0]}, outside the sites' classes 0…{K - 1}.")
    return [int(c) for c in values]


def model_draws(path: str | None, classes: int, prefix: str = "env", perception: str = "true") -> torch.Tensor:
    """The fitted HBNI model's posterior draws θ [S, K, K] (ConfigError, pointing to the C12 preset, when there is
    none or it does not fit)."""
    if path is None:
        raise ConfigError(f"{prefix}.perception={perception} needs a fitted HBNI perception model and "
                          f"{prefix}.perception_model is unset: {C12_HINT}.")
    where = Path(path) if Path(path).is_absolute() else ROOT / path
    if not where.is_file():
        raise ConfigError(f"{prefix}.perception_model={path} is not a fitted perception model (no such file): "
                          f"{C12_HINT}.")
    return load_model(where, classes, f"{prefix}.perception_model")["theta"].to(torch.float64)


def pipeline(config: ReliefConfig, name: str) -> FrameDetector:
    """The survey pipeline ``name`` (``hbni`` or ``ssbf``): the classifier's true noise, ``survey_frames`` frames,
    that filter (the HBNI one with the fitted model's draws)."""
    theta = noise_parameters(config.noise, config.classes)
    if name == "ssbf":
        return FrameDetector("ssbf", theta, SSBF(config.classes, check=False), config.survey_frames, 0.0)
    draws = model_draws(config.perception_model, config.classes)
    classifier = HBNIFilter(config.classes, check=False).use(draws)
    return FrameDetector("hbni", theta, classifier, config.survey_frames, 0.0, model=draws)


@functools.lru_cache(maxsize=16)
def _table(classes: int, model: str | None, frames: int, surveys: int, seed: int, noise: tuple,
           perception: str) -> torch.Tensor:
    config = ReliefConfig(classes=classes, perception_model=model, survey_frames=frames, likelihood_surveys=surveys,
                          perception_seed=seed, noise=NoiseConfig(**{k: list(v) if isinstance(v, tuple) else v
                                                                     for k, v in noise}))
    g = torch.Generator().manual_seed(seed)
    detector = pipeline(config, "ssbf" if perception == "ssbf" else "hbni")
    return detector.likelihood(surveys, g, learned=perception == "hbni")[:, :-1].contiguous()


def likelihood_table(config: ReliefConfig, perception: str | None = None) -> torch.Tensor:
    """[K, K] P(report | class) of a likelihood perception model (float64; rows sum to 1), estimated once per
    process and config."""
    perception = perception or config.perception
    if perception == "filtered":
        raise ValueError("the filtered perception runs the pipeline in the loop: it has no table")
    noise = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in asdict(config.noise).items())
    return _table(config.classes, config.perception_model, config.survey_frames, config.likelihood_surveys,
                  config.perception_seed, noise, perception)


class ReliefEnv(BatchedDecPOMDP):
    """B episodes of the relief mission (module docstring). State per vehicle [B, n]: ``location`` (0 the base,
    1 + j site j), ``health``, ``lost``, the running ``macro_action``, its ``remaining`` steps, whether it will
    ``break`` (lose the vehicle) and ``wear`` (degrade its health) when it ends, the last ``report`` (−1 none);
    per site [B, m] its ``need`` (class)."""

    asynchronous = True
    step_info = {"failed": torch.float32, "correct": torch.float32, "wrong": torch.float32}

    def __init__(self, config: ReliefConfig, num_envs: int = 1, device="cpu", seed=None):
        self.config, self.name = config, config.name
        dev = torch.device(device)
        B, n, m, K = num_envs, config.agents, config.sites, config.classes
        self.supplies = torch.tensor(supply_classes(config), dtype=torch.long, device=dev)
        self.action_names = ("go_base", *(f"go_site_{j}" for j in range(m)), "survey",
                             *(f"deliver_{int(c)}" for c in self.supplies))
        self.survey = 1 + m
        self.events = 1 + m * (K + 1)
        means = torch.tensor([config.flight_time, config.flight_time + config.recharge_time, config.survey_time,
                              config.deliver_time, 1.0], dtype=torch.float64)
        self.durations = Durations(means, config.fixed_durations, dev)
        self.failure = torch.tensor([float(p) for p in config.failure], device=dev)
        self.flights = None
        if config.physics == "quadrotor":
            steps, crashed, self.library_seconds = flight_library(
                m + 1, config.physics_spacing, config.physics_wind, config.physics_flights,
                config.physics_seconds_per_step, config.physics_timeout, config.perception_seed)
            self.flights = (steps.to(dev), crashed.to(dev))
        if config.perception == "filtered":
            self.detector, self.cdf = pipeline(config, "hbni"), None
        else:
            self.detector, self.cdf = None, likelihood_table(config).cumsum(-1).float().to(dev)
        z = lambda dtype=torch.long: torch.zeros(B, n, dtype=dtype, device=dev)  # noqa: E731
        self.location, self.health, self.macro_action, self.remaining = z(), z(), z(), z()
        self.report = z() - 1
        self.lost, self.breaks, self.wears = z(torch.bool), z(torch.bool), z(torch.bool)
        self.decide = z(torch.bool)
        self.need = torch.zeros(B, m, dtype=torch.long, device=dev)
        self._info = {key: torch.zeros(B, dtype=dtype, device=dev) for key, dtype in self.step_info.items()}
        cardinality = self.events * (len(HEALTH) if config.health_observed else 1)
        super().__init__(n_agents=n, n_actions=(len(self.action_names),) * n, obs_dim=m + 1 + K + 1 + len(HEALTH),
                         obs_cardinality=cardinality, horizon=config.horizon, gamma=config.gamma, num_envs=num_envs,
                         device=dev, seed=seed)

    def state_tensors(self):
        return {"t": self.t, "location": self.location, "health": self.health, "lost": self.lost,
                "macro_action": self.macro_action, "remaining": self.remaining, "breaks": self.breaks,
                "wears": self.wears, "report": self.report, "decide": self.decide, "need": self.need}

    def decisions(self) -> torch.Tensor:
        return self.decide.clone()

    def step_values(self, reset: bool) -> dict[str, torch.Tensor]:
        if reset:
            return {key: torch.zeros_like(v) for key, v in self._info.items()}
        return dict(self._info)

    def positions(self) -> dict[str, torch.Tensor]:
        """Map coordinates [B, ·, 2] of the vehicles (at their last location), the sites and the base (the rerun
        replay): the base at the origin, the sites on a circle of radius 4 around it."""
        m = self.config.sites
        angle = torch.arange(m, device=self.device) * (2 * torch.pi / max(m, 1)) + torch.pi / 4
        places = torch.cat([torch.zeros(1, 2, device=self.device),
                            4 * torch.stack([angle.cos(), angle.sin()], -1)])  # [1 + m, 2]
        B = self.batch_size[0]
        return {"agents": places[self.location], "goals": places[1:].expand(B, m, 2),
                "targets": places[:1].expand(B, 1, 2)}

    def _draw_needs(self, rows, k: int) -> torch.Tensor:
        u = self.rand(k, self.config.sites, rows=rows)
        return (u * self.config.classes).long().clamp(max=self.config.classes - 1)

    def _init_state(self, idx):
        rows = slice(None) if idx is None else idx
        k = self.batch_size[0] if idx is None else idx.numel()
        self.need[rows] = self._draw_needs(idx, k)
        for state in (self.location, self.health, self.macro_action, self.remaining):
            state[rows] = 0
        self.report[rows] = -1
        for flag in (self.lost, self.breaks, self.wears):
            flag[rows] = False
        self.decide[rows] = True

    def _reports(self, classes: torch.Tensor, u: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """The reports [k] of surveys of sites of class ``classes`` [k] made in episodes ``rows`` [k] (sorted; ``u``
        [k] uniforms for a table's draw). The filtered pipeline draws each seed block's frames from that block's
        generator, in row order, so seed batching stays exact."""
        if self.cdf is not None:
            return (u.unsqueeze(-1) >= self.cdf[classes]).sum(-1).clamp(max=self.config.classes - 1)
        block = rows // (self.batch_size[0] // self.runs)
        out = torch.empty_like(classes)
        for s, g in enumerate(self.rngs):
            mine = block == s
            if mine.any():
                out[mine] = self.detector.classify(self.detector.surveys(classes[mine], g)).to(classes.device)
        return out

    def _transition(self, action):
        cfg = self.config
        B, n, m = self.batch_size[0], self.n_agents, cfg.sites
        u = self.rand(B, 4 if self.flights is None else 5, n).transpose(0, 1).contiguous()
        start = self.decide
        chosen = action.to(torch.long)
        at_site = self.location > 0
        goes = (chosen >= 1) & (chosen <= m)
        kind = torch.full_like(chosen, _DELIVER)
        kind = torch.where(chosen == self.survey, _SURVEY, kind)
        kind = torch.where(goes, torch.where(chosen == self.location, _STAY, _FLIGHT), kind)
        kind = torch.where(chosen == GO_BASE, torch.where(at_site, _HOME, _STAY), kind)
        self.macro_action = ma = torch.where(start, chosen, self.macro_action)
        steps, breaks = self.durations.draw(kind, u[_DURATION]), u[_FAIL] < self.failure[self.health]
        if self.flights is not None:
            steps, breaks = self._flown(kind, chosen, u[_FLIGHT_DRAW], steps, breaks)
        self.remaining = torch.where(start, steps, self.remaining) - 1
        self.breaks = torch.where(start, breaks, self.breaks)
        self.wears = torch.where(start, (u[_WEAR] < cfg.degrade) & (chosen != GO_BASE), self.wears)
        ends = (self.remaining == 0) & ~self.lost
        lost_now = ends & self.breaks
        works = ends & ~self.breaks
        self.lost = self.lost | lost_now
        site = (self.location - 1).clamp(min=0)
        need = self.need.gather(1, site)  # [B, n] the class of the site each vehicle is at
        delivering = works & (ma > self.survey) & at_site
        supply = self.supplies[(ma - self.survey - 1).clamp(min=0)]
        right = delivering & (supply == need)
        same_site = site.unsqueeze(2) == site.unsqueeze(1)  # [B, n, n]: vehicles i, j at one site
        earlier = torch.ones(n, n, dtype=torch.bool, device=self.device).tril(-1)
        served_before = (same_site & earlier & right.unsqueeze(1)).any(-1)  # a lower-numbered vehicle served it
        correct = right & ~served_before  # a site's request is served once; the others find it served: nothing
        wrong = delivering & (supply != need)
        surveyed = works & (ma == self.survey) & at_site
        report = torch.full_like(self.report, -1)
        if surveyed.any():
            rows = torch.arange(B, device=self.device).unsqueeze(-1).expand(B, n)
            report[surveyed] = self._reports(need[surveyed], u[_REPORT][surveyed], rows[surveyed])
        self.report = torch.where(ends, report, self.report)
        self.location = torch.where(works & (ma <= m), ma, self.location)  # go_base → 0, go_site_j → 1 + j
        self.health = torch.where(works & (ma == GO_BASE), 0, torch.where(works & self.wears,
                                                                           (self.health + 1).clamp(max=2),
                                                                           self.health))
        served = torch.zeros(B, m, device=self.device).scatter_add_(1, site, correct.float()) > 0
        fresh = self._draw_needs(None, B)
        self.need = torch.where(served, fresh, self.need)
        self.decide = works
        reward = cfg.correct_reward * correct.sum(-1) - cfg.wrong_penalty * wrong.sum(-1) \
            - cfg.failure_penalty * lost_now.sum(-1)
        self._info = {"failed": lost_now.sum(-1).float(), "correct": correct.sum(-1).float(), "wrong": wrong.sum(-1).float()}
        return reward.float(), self.lost.all(-1), correct.any(-1)

    def _flown(self, kind, chosen, u, steps, breaks):
        """Flights' steps and losses from the recorded physics flights of their pair (``envs/relief_physics.py``);
        ``go_base`` adds round(``recharge_time``) steps; other macro-actions keep ``steps`` and ``breaks``."""
        library, crashed = self.flights
        pick = (u * library.shape[-1]).long().clamp(max=library.shape[-1] - 1)
        goal = torch.where(chosen == GO_BASE, 0, chosen)
        flying = (kind == _FLIGHT) | (kind == _HOME)
        goal = torch.where(flying, goal, self.location)
        flown = library[self.location, goal, pick] + (kind == _HOME) * int(self.config.recharge_time + 0.5)
        return torch.where(flying, flown, steps), breaks | (flying & crashed[self.location, goal, pick])

    def observation_index(self):
        K = self.config.classes
        site = (self.location - 1).clamp(min=0)
        event = torch.where(self.location == 0, 0, 1 + site * (K + 1) + 1 + self.report)
        if self.config.health_observed:
            return self.health * self.events + event
        return event

    def observation(self):
        cfg = self.config
        one_hot = torch.nn.functional.one_hot
        parts = [one_hot(self.location, cfg.sites + 1), one_hot(self.report + 1, cfg.classes + 1),
                 one_hot(self.health, len(HEALTH)) * cfg.health_observed]
        return torch.cat(parts, -1).float()

    def _observe(self, idx=None):
        obs, index = self.observation(), self.observation_index()
        return (obs, index) if idx is None else (obs[idx], index[idx])
