"""Quadrotor target capture with macro-actions: a Dec-POSMDP on MuJoCo physics (docs/SPEC.md §2.7).

n quadrotors fly over a rows×cols lattice of waypoints (vehicle i at its own altitude layer) above a ground target
that moves on the lattice. Every decision epoch each vehicle picks a macro-action — fly to the neighbouring waypoint
north (row+1), south, west (col−1), east, or hover (a move off the lattice is a hover) — which ends at its milestone
(waypoint reached within ``tolerance``, or ``hover_time`` held) or at ``ma_timeout``; epochs are synchronous: the
epoch ends when every vehicle's macro-action has, early finishers hovering meanwhile. Each epoch's duration in
simulated seconds is the step's ``"duration"`` entry (a semi-Markov process; learners discount per epoch).

The target is captured when, at the end of an epoch, every vehicle hovers over its cell (within ``tolerance`` of that
cell's waypoint): reward 1, episode over. Otherwise the target moves to a uniformly drawn neighbour or stays, as in
MAST (walls). A crash — tilt beyond ``crash_tilt``, or contact with the ground or another vehicle — ends the episode
with reward −``crash_penalty`` (``"crashed"`` entry). Each vehicle observes its own cell and a detector's report of
the target's cell (``envs.quadrotor.detector``, ``detector``): missed with probability ``flicker``, else for the
``noisy`` detector a wrong cell with probability ``confusion``, for ``ssbf`` and ``hbni`` the cell a classification
filter makes of ``detector_frames`` simulated classifier frames of the target's cell; observations are normalised
(x, y) pairs with (−1, −1) for a miss, and their discrete index, in the layout of MAST.

Physics, control and the many-worlds batch are in ``envs.quadrotor.physics``; the vehicle and scene MJCF in
``envs.quadrotor.model``.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, fields

import mujoco
import numpy as np
import torch

from dectl.schema import ConfigError, check_ranges, param, prob
from envs.base import BatchedDecPOMDP
from envs.perception.filters import SSBF
from envs.perception.hbni import HBNIPrior, SamplerConfig
from envs.perception.hbni_filter import HBNIFilter, load_model
from envs.perception.noise import NoiseConfig, noise_parameters
from envs.perception.streams import sample_streams
from envs.quadrotor.control import GRAVITY, Gains
from envs.quadrotor.detector import DETECTORS, FrameDetector, NoisyDetector, likelihood_report
from envs.quadrotor.model import Airframe
from envs.quadrotor.physics import Layout, Worlds

NORTH, SOUTH, WEST, EAST, HOVER = range(5)
MOVES = ((1, 0), (-1, 0), (0, -1), (0, 1), (0, 0))  # (row, col) steps
MIN_ALTITUDE, MAX_ALTITUDE, MIN_LAYER_GAP = 0.5, 30.0, 0.5
QUADROTOR_MASS = Airframe().mass
MARGINAL_HOVER = 0.1
"""m: a stable hover holds within millimetres a second after the start-up kick; this far off, the loop is marginal"""


@dataclass
class QuadrotorConfig:
    """Quadrotor team capturing a moving ground target with macro-actions (docs/SPEC.md §2.7)."""

    name: str = param("quadrotor", "environment name")
    n_agents: int = param(2, "number of quadrotors", ge=1)
    rows: int = param(3, "lattice rows (north–south)")
    cols: int = param(3, "lattice columns (west–east)")
    spacing: float = param(1.5, "distance between neighbouring waypoints (m)", gt=0.0)
    altitude: float = param(1.5, "altitude of the lowest vehicle's waypoints (m)")
    layer_gap: float = param(0.8, "altitude between vehicles' layers (m): vehicle i flies at altitude + i·layer_gap")
    timestep: float = param(0.01, "physics timestep (s); the controller runs at this rate", gt=0.0, le=0.1)
    tolerance: float = param(0.15, "ε: a waypoint is reached within this distance (m)", gt=0.0)
    hover_time: float = param(1.0, "duration of the hover macro-action (s)", gt=0.0)
    ma_timeout: float = param(6.0, "a macro-action ends unfinished after this long (s)", gt=0.0)
    crash_tilt: float = param(1.2, "tilt beyond which a vehicle has crashed (rad)", gt=0.0, le=math.pi)
    crash_penalty: float = param(1.0, "reward −crash_penalty when a vehicle crashes", ge=0.0)
    flicker: float = prob(0.3, "probability that a vehicle's detector misses the target")
    confusion: float = prob(0.05, "noisy detector: probability that it reports a wrong cell when it sees the target")
    detector: str = param("noisy", "the target detector: noisy (flicker, confusion), or ssbf / hbni (simulated "
                                   "classifier frames of the target's cell filtered into the reported cell)")
    detector_frames: int = param(3, "ssbf/hbni: classifier frames per survey", ge=1)
    detector_noise: NoiseConfig = param(help="ssbf/hbni: the classifier's output noise over the cells (default "
                                             "systematic: cell m's outputs favour cell m + 1)",
                                        factory=lambda: NoiseConfig(accuracy=0.3, systematic=0.8, concentration=4.0))
    detector_train_objects: int = param(90, "hbni: labelled surveys (5 frames each) it is fitted on", ge=1)
    detector_seed: int = param(0, "hbni: seed of its labelled surveys and sampler (and of the likelihood tables)")
    detector_model: str | None = param(None, "hbni: a model.pt of algo=hbni_filtering (env.classes = cells) "
                                             "instead of fitting at start-up")
    detector_surveys: int = param(2000, "simulated surveys per cell behind a run's likelihood tables", ge=1)
    wind: float = param(0.0, "std of a constant horizontal wind force per vehicle and episode (N); 0 = calm", ge=0.0)
    position_gain: float = param(1.8, "controller: velocity command per metre of position error (1/s)", gt=0.0)
    velocity_gain: float = param(4.0, "controller: acceleration per m/s of velocity error (1/s)", gt=0.0)
    attitude_gain: float = param(250.0, "controller: angular acceleration per rad of attitude error (1/s²)", gt=0.0)
    rate_gain: float = param(28.0, "controller: angular acceleration per rad/s of body rate (1/s)", gt=0.0)
    max_speed: float = param(2.0, "controller: horizontal speed limit (m/s)", gt=0.0)
    max_climb: float = param(1.5, "controller: vertical speed limit (m/s)", gt=0.0)
    max_tilt: float = param(0.45, "controller: commanded tilt limit (rad)", gt=0.0, lt=1.5)
    one_hot: bool = param(False, "one-hot cell encodings instead of normalised (x, y)")
    horizon: int = param(25, "episode length before truncation (decision epochs)", ge=1)
    gamma: float = param(0.95, "discount factor per decision epoch", gt=0.0, le=1.0)

    def check(self, prefix: str) -> None:
        if self.rows < 2 or self.cols < 2:
            raise ConfigError(f"{prefix}.rows × {prefix}.cols = {self.rows} × {self.cols}: the waypoint lattice "
                              "must be at least 2 × 2.")
        if self.detector not in DETECTORS:
            raise ConfigError(f"{prefix}.detector={self.detector!r} is not a detector; choose one of "
                              f"{', '.join(DETECTORS)}.")
        if self.detector_model is not None and self.detector != "hbni":
            raise ConfigError(f"{prefix}.detector_model is an HBNI model but {prefix}.detector={self.detector}; "
                              f"set {prefix}.detector=hbni or drop the model.")
        check_ranges(self.detector_noise, f"{prefix}.detector_noise")
        cells = self.rows * self.cols
        noise_parameters(self.detector_noise, cells, f"{prefix}.detector_noise")
        if self.detector_model is not None:
            load_model(self.detector_model, cells, f"{prefix}.detector_model")
        top = self.altitude + (self.n_agents - 1) * self.layer_gap
        if self.altitude < MIN_ALTITUDE or top > MAX_ALTITUDE:
            raise ConfigError(f"{prefix}.altitude={self.altitude} m with {prefix}.layer_gap={self.layer_gap} m puts "
                              f"the vehicles between {self.altitude:g} and {top:g} m, outside the {MIN_ALTITUDE:g}–"
                              f"{MAX_ALTITUDE:g} m they can fly at.")
        if self.n_agents > 1 and self.layer_gap < MIN_LAYER_GAP:
            raise ConfigError(f"{prefix}.layer_gap={self.layer_gap} m is below the {MIN_LAYER_GAP} m that keeps "
                              "vehicles hovering over one cell apart.")
        if self.spacing <= 2 * self.tolerance:
            raise ConfigError(f"{prefix}.spacing={self.spacing} m must exceed twice {prefix}.tolerance "
                              f"({self.tolerance} m), or neighbouring waypoints cannot be told apart.")
        if self.hover_time >= self.ma_timeout:
            raise ConfigError(f"{prefix}.hover_time={self.hover_time} s must be shorter than {prefix}.ma_timeout "
                              f"({self.ma_timeout} s).")
        if self.crash_tilt <= self.max_tilt:
            raise ConfigError(f"{prefix}.crash_tilt={self.crash_tilt} rad must exceed the controller's commanded "
                              f"tilt limit {prefix}.max_tilt={self.max_tilt} rad, or every manoeuvre is a crash.")
        authority = QUADROTOR_MASS * GRAVITY * math.tan(self.max_tilt)
        if 3 * self.wind > authority:
            raise ConfigError(f"{prefix}.wind={self.wind} N: a wind of up to 3·wind would exceed the {authority:.2f} N "
                              f"of horizontal force the controller may command at {prefix}.max_tilt={self.max_tilt} "
                              "rad.")
        hover_error, reach_time = flight_check(self)
        if not hover_error < MARGINAL_HOVER:
            what = "diverged or tipped over" if math.isinf(hover_error) else f"was still {hover_error:.3g} m off"
            raise ConfigError(f"{prefix}.timestep={self.timestep} s: the controller cannot stabilise hover at this "
                              f"physics rate with these gains (the vehicle {what} a second after a 1 m/s, 2 rad/s "
                              "kick; try a smaller timestep).")
        if not hover_error < self.tolerance:
            raise ConfigError(f"{prefix}.tolerance={self.tolerance} m is tighter than the hover the controller holds "
                              f"at {prefix}.timestep={self.timestep} s with these gains (altitude error "
                              f"{hover_error:.3g} m a second after a kick).")
        if not reach_time < self.ma_timeout:
            raise ConfigError(f"{prefix}.spacing={self.spacing} m: a vehicle cannot reach the neighbouring waypoint "
                              f"within {prefix}.ma_timeout={self.ma_timeout} s at {prefix}.max_speed="
                              f"{self.max_speed} m/s.")

    def layout(self) -> Layout:
        return Layout(self.rows, self.cols, self.spacing,
                      tuple(self.altitude + i * self.layer_gap for i in range(self.n_agents)))

    def gains(self) -> Gains:
        return Gains(self.position_gain, self.velocity_gain, self.attitude_gain, self.rate_gain, self.max_speed,
                     self.max_climb, self.max_tilt)

    def worlds(self, count: int, **kwargs) -> Worlds:
        return Worlds(count, self.layout(), timestep=self.timestep, gains=self.gains(), tolerance=self.tolerance,
                      hover_time=self.hover_time, crash_tilt=self.crash_tilt, **kwargs)


def flight_check(config: QuadrotorConfig) -> tuple[float, float]:
    """Start-up check of the physics rate, gains and lattice: the worst altitude error (m) over the last second of
    3 s of hover after a kick (1 m/s up, 2 rad/s roll), and the time (s) one vehicle takes to reach the neighbouring waypoint
    east (inf: not within the timeout, or it crashed)."""
    flight = tuple((f.name, getattr(config, f.name)) for f in fields(config) if not f.name.startswith("detector"))
    return _flight_check(flight)


@functools.lru_cache(maxsize=32)
def _flight_check(flight: tuple) -> tuple[float, float]:
    single = QuadrotorConfig(**dict(flight))
    single.n_agents = 1
    worlds = single.worlds(1)
    with np.errstate(all="ignore"):
        hover_error = worlds.hover_check(3.0, kick=1.0, settle=2.0)
        worlds.place(np.zeros(1, dtype=int), np.zeros((1, 1), dtype=int))
        epoch = worlds.fly(worlds.waypoints(np.zeros(1, dtype=int), np.ones((1, 1), dtype=int)),
                           np.zeros((1, 1), bool), single.ma_timeout)
    reached = bool(epoch.reached.all()) and not bool(epoch.crashed.any())
    return hover_error, float(epoch.duration[0]) if reached else math.inf


FIT_FRAMES = 5
"""Frames of each labelled survey the HBNI detector is fitted on."""
FIT_SAMPLER = SamplerConfig(chains=4, burn_in=3000, draws=16, thin=30)
"""The HBNI detector's chains: with 9 classes the per-class 9-dimensional θ blocks mix slowly, and the C12 default
(1,000 burn-in sweeps, thinning 10) leaves R̂ of θ near 1.6 on the default noise; these sweeps bring it to 1.16
(docs/results/c12.md; 2 s, once per process)."""


def make_detector(config: QuadrotorConfig, cells: int):
    """The detector ``config.detector`` names (module docstring of ``envs.quadrotor.detector``)."""
    if config.detector == "noisy":
        return NoisyDetector(cells, config.flicker, config.confusion)
    theta = noise_parameters(config.detector_noise, cells, "env.detector_noise")
    if config.detector == "ssbf":
        return FrameDetector("ssbf", theta, SSBF(cells, check=False), config.detector_frames, config.flicker)
    draws, fit = _hbni_draws(config.detector_model, tuple(theta.flatten().tolist()), cells,
                             config.detector_train_objects, config.detector_seed)
    classifier = HBNIFilter(cells, check=False).use(draws)
    return FrameDetector("hbni", theta, classifier, config.detector_frames, config.flicker, model=draws, fit=fit)


@functools.lru_cache(maxsize=8)
def _hbni_draws(model: str | None, theta: tuple[float, ...], cells: int, objects: int,
                seed: int) -> tuple[torch.Tensor, str]:
    """The HBNI detector's posterior draws [S, cells, cells] and a sentence on where they come from: read from
    ``model``, or fitted (``FIT_SAMPLER``) on ``objects`` labelled surveys of the true noise θ (flattened: a cache
    key) — fitted once for the training and the evaluation environment of a run."""
    if model is not None:
        return load_model(model, cells, "env.detector_model")["theta"].to(torch.float64), f"read from {model}"
    g = torch.Generator().manual_seed(seed)
    true = torch.tensor(theta, dtype=torch.float64).view(cells, cells)
    prior = torch.full((cells,), 1 / cells, dtype=torch.float64)
    outputs, labels = sample_streams(true, prior, objects, FIT_FRAMES, g)
    fitted = HBNIFilter(cells, None, HBNIPrior(), FIT_SAMPLER, g).fit(outputs, labels)
    rhat = ", ".join(f"{k} {v:.3f}" for k, v in fitted.fitted.rhat.items())
    return fitted.draws, (f"fitted on {objects} labelled surveys × {FIT_FRAMES} frames ({FIT_SAMPLER.chains} chains, "
                          f"{FIT_SAMPLER.burn_in} burn-in sweeps; R̂ {rhat})")


class QuadrotorEnv(BatchedDecPOMDP):
    """Batched quadrotor capture: B worlds in one MuJoCo scene. State: vehicle cells [B, n] (the waypoint each
    vehicle holds or flies to; cell = row·cols + col), target cells [B], and the physics state of every world."""

    step_info = {"duration": torch.float32, "crashed": torch.bool}
    eval_metric_keys = ("eval_crashed", "eval_duration")
    supports_runs = False  # the physics draws wind and detector noise outside rand/randint's rows

    def __init__(self, config: QuadrotorConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        self.layout = config.layout()
        cells = self.cells = self.layout.cells
        self.physics = config.worlds(num_envs)
        self.detector = make_detector(config, cells)
        rc = torch.stack(torch.meshgrid(torch.arange(config.rows), torch.arange(config.cols), indexing="ij"), -1)
        rc = rc.reshape(cells, 2)
        dest = rc.view(cells, 1, 2) + torch.tensor(MOVES)
        inside = ((dest >= 0) & (dest < torch.tensor([config.rows, config.cols]))).all(-1)
        self._next_cell = torch.where(inside, dest[..., 0] * config.cols + dest[..., 1],
                                      torch.arange(cells).view(cells, 1)).reshape(-1).to(device)
        if config.one_hot:
            own, target = torch.eye(cells), torch.eye(cells + 1)[:, :cells]
        else:
            own = torch.stack([rc[:, 1] / (config.cols - 1), rc[:, 0] / (config.rows - 1)], -1).float()
            target = torch.cat([own, torch.full((1, 2), -1.0)])
        self._own_features, self._target_features = own.to(device), target.to(device)
        self.cell = torch.zeros(num_envs, config.n_agents, dtype=torch.long, device=device)
        self.target = torch.zeros(num_envs, dtype=torch.long, device=device)
        self._duration = torch.zeros(num_envs, device=device)
        self._crashed = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self.last_epoch = None
        self._replay: list[dict[str, np.ndarray]] = []
        self._renderer = None
        super().__init__(
            n_agents=config.n_agents, n_actions=(5,) * config.n_agents,
            obs_dim=2 * cells if config.one_hot else 4,
            obs_cardinality=cells * (cells + 1), horizon=config.horizon, gamma=config.gamma,
            num_envs=num_envs, device=device, seed=seed,
        )

    # ------------------------------------------------------------- episodes
    def _init_state(self, idx):
        n, cells = self.n_agents, self.cells
        if idx is None:
            idx = torch.arange(self.batch_size[0], device=self.device)
        todo = idx
        while todo.numel():  # redraw starts that are already a capture
            self.cell[todo] = self.randint(cells, todo.numel(), n)
            self.target[todo] = self.randint(cells, todo.numel())
            todo = todo[(self.cell[todo] == self.target[todo].unsqueeze(-1)).all(-1)]
        worlds = idx.cpu().numpy()
        self.physics.place(worlds, self.cell[idx].cpu().numpy())
        v = (worlds[:, None] * n + np.arange(n)).reshape(-1)
        if self.config.wind:
            angle = self.rand(len(v)).double().cpu().numpy() * 2 * math.pi
            strength = self.config.wind * torch.randn(len(v), generator=self.rng, device=self.device).abs()
            self.physics.wind[v, 0] = strength.double().cpu().numpy() * np.cos(angle)
            self.physics.wind[v, 1] = strength.double().cpu().numpy() * np.sin(angle)
        self.physics.set_targets(self.target.cpu().numpy())

    def _transition(self, action):
        cfg, B, n = self.config, self.batch_size[0], self.n_agents
        new = self._next_cell[self.cell * 5 + action]
        hover = (new == self.cell).cpu().numpy()
        worlds = np.arange(B)
        waypoint = self.physics.waypoints(worlds, new.cpu().numpy())
        epoch = self.last_epoch = self.physics.fly(waypoint, hover, cfg.ma_timeout)
        if self.physics.trace_worlds:
            self._record(waypoint)
        self.cell = new
        positions = self.physics.qpos[:, :3].reshape(B, n, 3)
        over = torch.as_tensor(((positions - waypoint) ** 2).sum(-1) < cfg.tolerance**2, device=self.device)
        crashed = torch.as_tensor(epoch.crashed.any(1), device=self.device)
        captured = (new == self.target.unsqueeze(-1)).all(-1) & over.all(-1) & ~crashed
        move = self.randint(5, B)
        self.target = torch.where(captured, self.target, self._next_cell[self.target * 5 + move])
        self.physics.set_targets(self.target.cpu().numpy())
        self._duration = torch.as_tensor(epoch.duration, dtype=torch.float32, device=self.device)
        self._crashed = crashed
        reward = captured.float() - cfg.crash_penalty * crashed.float()
        return reward, captured | crashed, captured

    def step_values(self, reset: bool) -> dict[str, torch.Tensor]:
        if reset:
            return {"duration": torch.zeros_like(self._duration), "crashed": torch.zeros_like(self._crashed)}
        return {"duration": self._duration, "crashed": self._crashed}

    def _observe(self, idx=None):
        cell, target = (self.cell, self.target) if idx is None else (self.cell[idx], self.target[idx])
        k, n = cell.shape
        reported = self.detector.observe(target.unsqueeze(-1).expand(k, n), self.rand, self.rng)
        obs = torch.cat([self._own_features[cell], self._target_features[reported]], -1)
        return obs, cell + self.cells * reported

    def run_files(self) -> dict[str, str]:
        """The detector's likelihood tables (``detector_likelihood.csv``, a ``report.md`` section), from
        ``detector_surveys`` surveys per cell drawn from ``detector_seed`` + 1 (not the episodes' generator)."""
        g = torch.Generator().manual_seed(self.config.detector_seed + 1)
        return likelihood_report(self.detector, self.config.detector_surveys, g)

    # ------------------------------------------------------------ state, views
    def state_tensors(self):
        return {"t": self.t, "cell": self.cell, "target": self.target}

    def episode_state(self) -> dict:
        return {**super().episode_state(), "physics": self.physics.state()}

    def load_episode_state(self, state: dict) -> None:
        super().load_episode_state(state)
        self.physics.load_state(state["physics"])

    def start_replay(self, worlds: int) -> None:
        """Record the first ``worlds`` worlds at every physics step from now on (see :meth:`replay`)."""
        self.physics.trace_worlds, self.physics.trace, self._replay = worlds, [], []

    def _record(self, waypoint: np.ndarray) -> None:
        k, n = self.physics.trace_worlds, self.n_agents
        qpos = np.stack(self.physics.trace).reshape(-1, k, n, 7)
        self.physics.trace = []
        offset = self.physics.offset[: k * n].reshape(k, n, 3)
        target = np.zeros((k, 3))
        target[:, :2] = self.layout.cell_xy()[self.target[:k].cpu().numpy()]
        self._replay.append({"position": qpos[..., :3] - offset, "quaternion": qpos[..., 3:],
                             "waypoint": waypoint[:k] - offset, "target": target})

    def replay(self) -> list[dict[str, np.ndarray]]:
        """The decision epochs recorded since the last call: per epoch, vehicle positions [S, k, n, 3] and
        quaternions [S, k, n, 4] (w, x, y, z) at each of its S physics steps, the waypoints flown to [k, n, 3] and
        the target's position [k, 3] during the epoch, in each world's own coordinates."""
        out, self._replay = self._replay, []
        return out

    def lattice(self) -> np.ndarray:
        """[cells, 3] ground positions of the waypoint markers."""
        return np.concatenate([self.layout.cell_xy(), np.zeros((self.cells, 1))], 1)

    def render_frame(self, world: int = 0, width: int = 320, height: int = 240) -> np.ndarray | None:
        """An RGB frame [height, width, 3] of ``world`` from an oblique camera, or None where offscreen rendering
        is not available (it needs ``MUJOCO_GL=egl`` or ``osmesa`` set before MuJoCo is imported)."""
        if self._renderer is None:
            self._renderer = False
            if os.environ.get("MUJOCO_GL") in ("egl", "osmesa"):
                try:
                    self._renderer = mujoco.Renderer(self.physics.model, height, width)
                except Exception:  # noqa: BLE001 - no usable GL backend: frames are optional
                    self._renderer = False
        if not self._renderer:
            return None
        camera = mujoco.MjvCamera()
        centre = self.layout.cell_xy().mean(0)
        camera.lookat[:] = [centre[0] + self.physics.offset[world * self.n_agents, 0], centre[1], 1.0]
        camera.distance = 1.4 * self.layout.spacing * max(self.config.rows, self.config.cols) + 1.0
        camera.elevation, camera.azimuth = -35.0, 90.0
        mujoco.mj_forward(self.physics.model, self.physics.data)  # positions of the current state
        self._renderer.update_scene(self.physics.data, camera)
        return self._renderer.render()

    def positions(self) -> dict[str, torch.Tensor]:
        """Vehicle and target lattice (col, row) coordinates, [B, n, 2] and [B, 1, 2] (the grid replay's view)."""
        cols = self.config.cols
        return {"agents": torch.stack([self.cell % cols, self.cell // cols], -1),
                "targets": torch.stack([self.target % cols, self.target // cols], -1).unsqueeze(1)}
