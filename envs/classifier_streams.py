"""Sequential classification from a stream of classifier outputs (``env=classifier_streams``, docs/SPEC.md §3.9) —
DecTL's domain for the macro-observation experiments.

Each episode is one object of a latent class z (drawn from ``prior``); at every step each agent (an observer with
its own classifier) sees one classifier output y ∈ Δ^{K−1} of the object, drawn from Dirichlet(ρ·θ_z)
(``envs.perception.noise``: the ``train`` noise, or the ``test`` noise when ``shift`` is on — a domain shift such as
a change of lighting), and declares a class. Team reward: the share of agents whose declaration is the truth, at
every step; the episode lasts ``frames`` steps (N); success: every agent right at the last step. Observations are
the K outputs (no discrete index). The filters of ``algo=hbni_filtering`` read whole streams instead
(``streams``/``labelled``): the train noise gives its labelled streams, the episodes' noise its test streams.
``recorded`` replaces both by real classifier outputs with labels (a ``.npz`` of ``outputs`` [B, N, K] and
``labels`` [B]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from dectl.schema import ConfigError, build, check_ranges, param
from envs.base import BatchedDecPOMDP
from envs.perception.noise import NoiseConfig, noise_parameters
from envs.perception.streams import load_recorded, object_scales, sample_dirichlet, sample_streams


@dataclass
class ClassifierStreamsConfig:
    """Classifier output streams of objects of K classes (docs/SPEC.md §3.9; DecTL's domain)."""

    name: str = param("classifier_streams", "environment name")
    classes: int = param(3, "K: number of object classes", ge=2, le=64)
    frames: int = param(50, "N: classifier frames per object (the episode's length)", ge=1)
    n_agents: int = param(1, "observers of each object, each with its own classifier", ge=1)
    prior: Any = param(None, "class prior π (a list of K probabilities; null: uniform)")
    train: NoiseConfig = param(help="the classifier's noise on the labelled (training) streams", factory=NoiseConfig)
    shift: bool = param(False, "domain shift: test streams (and episodes) draw from env.test instead of env.train")
    test: NoiseConfig = param(help="the classifier's noise after the shift (used when shift=true)",
                              factory=NoiseConfig)
    recorded: str | None = param(None, "a .npz of recorded classifier outputs [B, N, K] and labels [B] instead of "
                                       "synthetic noise")
    gamma: float = param(1.0, "discount factor per frame", gt=0.0, le=1.0)

    def check(self, prefix: str) -> None:
        for part in ("train", "test"):
            check_ranges(getattr(self, part), f"{prefix}.{part}")
        class_prior(self, prefix)
        train_theta(self, prefix)
        if self.shift:
            test_theta(self, prefix)

    def recorded_streams(self) -> tuple[torch.Tensor, torch.Tensor]:
        return load_recorded(self.recorded, self.classes)


def class_prior(config: ClassifierStreamsConfig, prefix: str = "env") -> torch.Tensor:
    """[K] π (ConfigError unless K positive numbers summing to 1)."""
    K = config.classes
    if config.prior is None:
        return torch.full((K,), 1 / K, dtype=torch.float64)
    values = config.prior
    if not isinstance(values, list | tuple) or len(values) != K or \
            not all(isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in values):
        raise ConfigError(f"{prefix}.prior must be a list of {K} positive probabilities (got {values!r}).")
    if abs(sum(values) - 1) > 1e-4:
        raise ConfigError(f"{prefix}.prior sums to {sum(values):.6g}, not 1 (tolerance 0.0001).")
    return torch.tensor([float(v) for v in values], dtype=torch.float64)


def train_theta(config: ClassifierStreamsConfig, prefix: str = "env") -> torch.Tensor:
    return noise_parameters(config.train, config.classes, f"{prefix}.train")


def test_theta(config: ClassifierStreamsConfig, prefix: str = "env") -> torch.Tensor:
    """[K, K] θ of the test streams and the episodes."""
    return noise_parameters(config.test, config.classes, f"{prefix}.test") if config.shift else \
        train_theta(config, prefix)


def test_noise(config: ClassifierStreamsConfig) -> NoiseConfig:
    return config.test if config.shift else config.train


def stream_config(values) -> ClassifierStreamsConfig:
    return values if isinstance(values, ClassifierStreamsConfig) else build(ClassifierStreamsConfig, values, "env")


def labelled(config: ClassifierStreamsConfig, objects: int, frames: int, generator: torch.Generator):
    """(outputs [B, N, K], labels [B]): labelled streams of the train noise."""
    return sample_streams(train_theta(config), class_prior(config), objects, frames, generator, config.train.spread)


def streams(config: ClassifierStreamsConfig, objects: int, generator: torch.Generator):
    """(outputs [B, N, K], labels [B], noise scales ρ [B]): test streams of ``frames`` frames (the shifted noise
    when ``shift``)."""
    return sample_streams(test_theta(config), class_prior(config), objects, config.frames, generator,
                          test_noise(config).spread, with_scales=True)


class ClassifierStreamsEnv(BatchedDecPOMDP):
    """State: each episode's class [B] and noise scale [B], and the frame each agent sees [B, n, K]."""

    supports_runs = False  # frames are Gamma draws from the first generator, outside rand/randint's rows

    def __init__(self, config: ClassifierStreamsConfig, num_envs: int = 1, device="cpu", seed: int | None = None):
        self.config = config
        self.name = config.name
        K, n = config.classes, config.n_agents
        self.prior = class_prior(config).to(device)
        self.recorded = config.recorded_streams() if config.recorded else None
        self.theta = test_theta(config).to(device)
        self.spread = test_noise(config).spread
        self.label = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.item = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.scale = torch.ones(num_envs, dtype=torch.float64, device=device)
        self.frame = torch.full((num_envs, n, K), 1 / K, device=device)
        super().__init__(n_agents=n, n_actions=(K,) * n, obs_dim=K, obs_cardinality=None, horizon=config.frames,
                         gamma=config.gamma, num_envs=num_envs, device=device, seed=seed)

    def _rows(self, idx):
        return torch.arange(self.batch_size[0], device=self.device) if idx is None else idx

    def _init_state(self, idx):
        rows = self._rows(idx)
        if self.recorded is not None:
            self.item[rows] = torch.randint(0, self.recorded[0].shape[0], (len(rows),), generator=self.rng,
                                            device=self.device)
            self.label[rows] = self.recorded[1].to(self.device)[self.item[rows]]
        else:
            self.label[rows] = torch.multinomial(self.prior, len(rows), replacement=True, generator=self.rng)
            self.scale[rows] = object_scales(len(rows), self.spread, self.rng, self.device)
        self._draw(rows, self.t[rows])

    def _draw(self, rows: torch.Tensor, step: torch.Tensor) -> None:
        """The frames of step ``step`` [k] of episodes ``rows``."""
        n, K = self.n_agents, self.config.classes
        if self.recorded is not None:  # agent i sees recorded frame (step + i) of the object, cyclically
            outputs = self.recorded[0].to(self.device)
            t = (step.view(-1, 1) + torch.arange(n, device=self.device)) % outputs.shape[1]
            self.frame[rows] = outputs[self.item[rows].view(-1, 1), t].float()
            return
        alpha = (self.scale[rows].view(-1, 1) * self.theta[self.label[rows]]).unsqueeze(1).expand(-1, n, K)
        self.frame[rows] = sample_dirichlet(alpha.contiguous(), self.rng).float()

    def _transition(self, action):
        right = (action == self.label.unsqueeze(-1)).float()
        reward = right.mean(-1)
        last = self.t + 1 >= self.horizon
        self._draw(self._rows(None), self.t + 1)
        return reward, torch.zeros_like(last), last & (right == 1).all(-1)

    def _observe(self, idx=None):
        frame = self.frame if idx is None else self.frame[idx]
        return frame.clone(), torch.zeros(frame.shape[:2], dtype=torch.long, device=self.device)

    def state_tensors(self):
        return {"t": self.t, "label": self.label, "item": self.item, "scale": self.scale, "frame": self.frame}
