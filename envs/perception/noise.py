"""Classifier output noise: the per-class Dirichlet parameters θ of synthetic classifier outputs (docs/SPEC.md §3.9).

When an object's true class is m, each frame's classifier output y ∈ Δ^{K−1} is drawn from Dirichlet(θ_m), θ_m =
s_m·μ_m: μ_m is the mean output and s_m its concentration (how confident the classifier is). The mean output puts
``accuracy`` on the true class and spreads the rest by the *confusion structure*: a share ``systematic`` on the next
class (m + 1 mod K: a classifier that systematically mistakes class m for m + 1) and the remainder evenly over every
wrong class; ``means`` gives any mean-output matrix instead. ``spread`` makes each object's concentration its own
draw, s_m·exp(spread·ε), ε ~ N(0, 1), per object (its lighting or viewpoint). DecTL's definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from dectl.schema import ConfigError, param

SUM_TOLERANCE = 1e-4
"""How far from 1 the entries of a probability vector may sum (float32 softmax outputs sum within ~1e-6·K)."""


@dataclass
class NoiseConfig:
    """The classifier's output noise (docs/SPEC.md §3.9): mean output and concentration per true class."""

    accuracy: float = param(0.6, "mean output mass on the true class", gt=0.0, lt=1.0)
    systematic: float = param(0.0, "share of the wrong mass on the next class (m+1 mod K): systematic confusion; "
                                   "the rest spreads evenly over the wrong classes", ge=0.0, le=1.0)
    concentration: Any = param(4.0, "Dirichlet concentration s_m = Σ_k θ_mk: one number for every class, or a list "
                                    "of one per class (higher: more confident outputs)")
    spread: float = param(0.0, "std of the log of each object's own concentration factor (0: every object of a "
                               "class has the same noise)", ge=0.0, le=3.0)
    means: Any = param(None, "a K×K mean-output matrix (row m: the mean output when the truth is m), replacing "
                             "accuracy and systematic")

    def check(self, prefix: str) -> None:
        values = self.concentration if isinstance(self.concentration, list | tuple) else [self.concentration]
        if not values or not all(isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in values):
            raise ConfigError(f"{prefix}.concentration must be a positive number or a list of positive numbers "
                              f"(got {self.concentration!r}).")
        if self.means is not None:
            check_probability_rows(self.means, f"{prefix}.means")


def check_probability_rows(rows, name: str, classes: int | None = None) -> None:
    """ConfigError unless ``rows`` is a list of equally long lists of positive numbers that each sum to 1."""
    shaped = isinstance(rows, list | tuple) and rows and all(isinstance(r, list | tuple) for r in rows)
    if not shaped or len({len(r) for r in rows}) != 1 or len(rows) != len(rows[0]):
        raise ConfigError(f"{name} must be a square matrix (K lists of K numbers).")
    if classes is not None and len(rows) != classes:
        raise ConfigError(f"{name} is {len(rows)}×{len(rows)} but there are {classes} classes.")
    for m, row in enumerate(rows):
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row) or \
                any(not math.isfinite(v) or v <= 0 for v in row):
            raise ConfigError(f"{name}[{m}] must hold positive numbers (got {list(row)}).")
        if abs(sum(row) - 1) > SUM_TOLERANCE:
            raise ConfigError(f"{name}[{m}] sums to {sum(row):.6g}, not 1 (tolerance {SUM_TOLERANCE:g}).")


def concentrations(noise: NoiseConfig, classes: int, prefix: str = "noise") -> torch.Tensor:
    """[K] the concentration s_m of each class (float64)."""
    values = noise.concentration if isinstance(noise.concentration, list | tuple) else [noise.concentration] * classes
    if len(values) != classes:
        raise ConfigError(f"{prefix}.concentration lists {len(values)} values but there are {classes} classes.")
    return torch.tensor([float(v) for v in values], dtype=torch.float64)


def mean_outputs(noise: NoiseConfig, classes: int, prefix: str = "noise") -> torch.Tensor:
    """[K, K] μ: row m is the mean classifier output when the truth is m (float64; rows on the simplex)."""
    K = classes
    if noise.means is not None:
        check_probability_rows(noise.means, f"{prefix}.means", K)
        mu = torch.tensor(noise.means, dtype=torch.float64)
        return mu / mu.sum(1, keepdim=True)
    eye = torch.eye(K, dtype=torch.float64)
    following = eye.roll(1, dims=1)  # row m: a one at m + 1 (mod K)
    wrong = (1 - eye) / (K - 1)
    mu = noise.accuracy * eye + (1 - noise.accuracy) * (noise.systematic * following + (1 - noise.systematic) * wrong)
    if (mu <= 0).any():
        raise ConfigError(f"{prefix}.systematic=1 leaves the classes other than the true and the next one no mass "
                          f"with {K} classes; every mean output must stay positive (use systematic < 1).")
    return mu


def noise_parameters(noise: NoiseConfig, classes: int, prefix: str = "noise") -> torch.Tensor:
    """[K, K] θ: row m is the Dirichlet parameter of the outputs when the truth is m (float64)."""
    return concentrations(noise, classes, prefix).unsqueeze(1) * mean_outputs(noise, classes, prefix)
